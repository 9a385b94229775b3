#!/usr/bin/env python3
"""Make the two-finger scenario's object: a T-piece on the table, as two cameras see it.

The T (a 6 x 3 x 1 cm foot, a 2 x 3 x 5 cm stem; 3 cm thick along its own y) stands on
the table z = 0 of arm7_parallel_gripper's base frame at POSITION, turned YAW about z.
Writes, next to this script, ``t_piece.stl`` (the true surface, in the base frame) and
``t_piece_cloud.pcd``: the points two cameras above the table on either side see (rays
cast from each, the first hit kept: never the bottom on the table, nor what the stem
hides), with NOISE of Gaussian noise, in the base frame. Run it from anywhere:

    .venv/bin/python config/meshes/make_t_piece.py
"""

from pathlib import Path

import numpy as np

POSITION = (0.45, 0.1, 0.0)
YAW = np.radians(30.0)
NOISE = 0.0005
# Each camera looks at the object's middle from here (base frame) [m].
CAMERAS = ((0.45, 0.5, 0.45), (0.75, -0.3, 0.45))
RAYS = 5000  # per camera, aimed over the object's bounding sphere
SEED = 0
HERE = Path(__file__).resolve().parent


def t_piece():
    """Return the true T-piece (a trimesh, base frame)."""
    import trimesh
    from shapely.geometry import Polygon

    # The profile in the T's (x, z) plane, extruded 3 cm along its y.
    profile = Polygon([(-0.03, 0.0), (0.03, 0.0), (0.03, 0.01), (0.01, 0.01), (0.01, 0.06),
                       (-0.01, 0.06), (-0.01, 0.01), (-0.03, 0.01)])
    mesh = trimesh.creation.extrude_polygon(profile, 0.03)
    # Profile (u, v, w) -> T frame (u, 0.015 - w, v): a rotation, y across the stem.
    mesh.apply_transform([[1, 0, 0, 0], [0, 0, -1, 0.015], [0, 1, 0, 0], [0, 0, 0, 1]])
    c, s = np.cos(YAW), np.sin(YAW)
    mesh.apply_transform([[c, -s, 0, POSITION[0]], [s, c, 0, POSITION[1]],
                          [0, 0, 1, POSITION[2]], [0, 0, 0, 1]])
    return mesh


def camera_points(mesh, rng):
    """Return the first hits of rays cast from each camera at the object, noise-free."""
    from trimesh.ray.ray_triangle import RayMeshIntersector

    center = mesh.bounding_sphere.primitive.center
    radius = mesh.bounding_sphere.primitive.radius
    intersector = RayMeshIntersector(mesh)
    hits = []
    for camera in np.asarray(CAMERAS):
        # Aim points uniform in the bounding sphere: rays spread over the object's image.
        aims = rng.normal(size=(RAYS, 3))
        aims *= (radius * rng.random(RAYS) ** (1 / 3) / np.linalg.norm(aims, axis=1))[:, None]
        directions = center + aims - camera
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        points, _, _ = intersector.intersects_location(
            np.repeat(camera[None], RAYS, axis=0), directions, multiple_hits=False)
        hits.append(points)
    return np.concatenate(hits)


def write_pcd(path, points):
    """Write x, y, z float32 points as a binary PCD file."""
    points = np.asarray(points, dtype="<f4")
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
              f"COUNT 1 1 1\nWIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
              f"POINTS {len(points)}\nDATA binary\n")
    path.write_bytes(header.encode("ascii") + points.tobytes())


def main():
    """Write t_piece.stl and t_piece_cloud.pcd."""
    rng = np.random.default_rng(SEED)
    mesh = t_piece()
    points = camera_points(mesh, rng)
    points = points + rng.normal(0.0, NOISE, points.shape)
    mesh.export(HERE / "t_piece.stl")
    write_pcd(HERE / "t_piece_cloud.pcd", points)
    print(f"{len(points)} points, bounds {mesh.bounds.tolist()}")


if __name__ == "__main__":
    main()
