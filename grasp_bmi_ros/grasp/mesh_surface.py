"""A triangle mesh grasped on its real surface (``type: mesh``, ``surface: real``).

Contacts may lie only where the mesh itself is convex and flat enough to hold them: on hull
facets that mesh triangles cover (coplanar within SURFACE_BAND of the size and
SURFACE_ANGLE), in each facet's largest covered convex polygon (see surface_facets for why
eq. 15-17 keep contacts there). Concave regions are never contact regions, nor are hull
facets that span holes or concavities.

Large meshes: eq. 16 needs one row per vertex of the polytope, and a 10k-vertex hull costs
minutes. The polytope is therefore Q = conv(vertices of at most MAX_CONTACT_FACETS
covered hull facets), chosen for area and spread of normals. Each chosen facet is a facet of
Q too (its plane supports the hull, so it supports Q inside it, and Q contains the facet),
so contacts still land on the real surface; the unchosen part of the surface is simply not a
contact region.
"""

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.spatial import QhullError, cKDTree

from ..errors import InputError
from .geometry import Polyhedron, _hull_planes, _read_only
from .surface_facets import (MAX_CONTACT_FACETS, MIN_AREA, FacetedSurface, build_surface,
                             checked_array, covered_polygon, facet_frame, lift, shrink_factor,
                             spread_choice)

# A triangle covers a hull facet when its vertices are within SURFACE_BAND * size of the
# facet's plane and its normal within SURFACE_ANGLE rad of the facet's; the verification
# allows five times as much (SURFACE_TOLERANCE, SURFACE_ANGLE_TOLERANCE).
SURFACE_BAND = 2e-4
SURFACE_ANGLE = 2e-3
SURFACE_TOLERANCE = 1e-3
SURFACE_ANGLE_TOLERANCE = 1e-2
# Inputs larger than these are refused rather than tying the planner up for minutes.
MAX_FILE_BYTES = 100_000_000
MAX_FACES = 1_000_000


@dataclass(frozen=True, eq=False)
class MeshSurface(FacetedSurface):
    """The admissible facets of a mesh, and the mesh (``mesh_vertices``, ``mesh_faces``)."""

    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray

    def _mapped_fields(self, factor, offset):
        return {"mesh_vertices": _read_only(self.mesh_vertices * factor + offset)}

    @cached_property
    def _trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.mesh_vertices, self.mesh_faces, process=False)

    def surface_deviation(self, points_local, normals_local):
        """Distance of each point to the mesh, and the angle (rad) of its normal to the face.

        The face is the one trimesh's proximity query finds nearest; its orientation is
        not trusted (meshes are often wound inconsistently), so the angle is to +-normal.
        """
        import trimesh

        points = np.reshape(np.asarray(points_local, dtype=float), (-1, 3))
        _, distance, triangle = trimesh.proximity.closest_point(self._trimesh, points)
        face_normals = self._trimesh.face_normals[triangle]
        cosine = np.abs(np.sum(face_normals * np.reshape(normals_local, (-1, 3)), axis=1))
        return np.asarray(distance), np.arccos(np.clip(cosine, 0.0, 1.0))

    def surface_tolerances(self):
        """(distance, angle) allowed between a contact and the mesh by the verification."""
        return SURFACE_TOLERANCE * self.size, SURFACE_ANGLE_TOLERANCE


def mesh_surface(vertices, faces, facet_shrink=0.8, field="object.vertices"):
    """Build the MeshSurface of vertices (n, 3) and triangles (m, 3); errors name ``field``."""
    shrink = shrink_factor(facet_shrink)
    vertices = checked_array(vertices, field, 4)
    faces = _faces(faces, len(vertices), field.replace("vertices", "faces"))
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    doubled = np.linalg.norm(cross, axis=1)
    keep = doubled > 1e-12 * np.max(np.abs(vertices)) ** 2
    if not np.any(keep):
        raise InputError(field, "every face is degenerate (zero area)")
    faces, cross, doubled = faces[keep], cross[keep], doubled[keep]
    used = vertices[np.unique(faces)]
    _require_solid(used, field)
    try:
        normals, offsets, corners = _hull_planes(used)
    except QhullError:
        raise InputError(field, "the mesh is flat (coplanar or colinear vertices)") from None
    center = _hull_centroid(used)
    size = float(np.linalg.norm(used - center, axis=1).max())
    triangles = vertices[faces]
    owner = _owning_facet(triangles, cross / doubled[:, None], normals, offsets, size)
    chosen = _choose_facets(owner, doubled / 2, normals, size)
    by_plane = cKDTree(normals[chosen])

    def cover(normal, offset, polygon):
        distance, k = by_plane.query(normal)
        j = chosen[k]
        if distance > 1e-5 or abs(offsets[j] - offset) > SURFACE_BAND * size:
            return None  # a facet of Q only, spanning air between the chosen ones
        origin, basis = facet_frame(normal, offset)
        flat = covered_polygon((polygon - origin) @ basis.T,
                               (triangles[owner == j] - origin) @ basis.T)
        if flat is None or _area(flat) < MIN_AREA * size**2:
            return None
        return lift(origin, basis, flat)

    points = np.unique(np.concatenate([corners[j] for j in chosen]), axis=0)
    return build_surface(MeshSurface, points, cover, shrink, center, size, field,
                         hull_facets=len(normals), mesh_vertices=_read_only(vertices),
                         mesh_faces=_read_only_int(faces))


def _faces(value, count, field):
    try:
        faces = np.array(value)
    except (TypeError, ValueError):
        raise InputError(field, "must be an (m, 3) array of vertex indices") from None
    if faces.size == 0:
        raise InputError(field, "the mesh has no faces")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise InputError(field, f"must be an (m, 3) array of integer vertex indices, "
                         f"got shape {faces.shape} of {faces.dtype}")
    if len(faces) > MAX_FACES:
        raise InputError(field, f"{len(faces)} faces is over the limit of {MAX_FACES}")
    if faces.min() < 0 or faces.max() >= count:
        raise InputError(field, f"indices must be in [0, {count - 1}]")
    return faces.astype(np.int64)


def _read_only_int(array):
    array = np.array(array, dtype=np.int64)
    array.flags.writeable = False
    return array


def _require_solid(points, field):
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if len(points) < 4 or spread[-1] <= 1e-9 * spread[0]:
        raise InputError(field, "need at least 4 affinely independent points "
                         "(these are coincident, colinear or coplanar)")


def _hull_centroid(points):
    """Volume centroid of conv(points): tetrahedra from an inner point to each triangle."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    apex = points[hull.vertices].mean(axis=0)
    a, b, c = (points[hull.simplices[:, k]] for k in range(3))
    volumes = np.abs(np.einsum("ij,ij->i", a - apex, np.cross(b - apex, c - apex)))
    return volumes @ ((a + b + c + apex) / 4) / volumes.sum()


def _owning_facet(triangles, unit_normals, normals, offsets, size):
    """Index of the hull facet each triangle lies on (coplanar within tolerance), or -1.

    Each triangle is matched to the facet of nearest normal, either orientation (winding
    is not trusted); a triangle matching none lies inside the hull or on a curve.
    """
    tree = cKDTree(normals)
    distance, index = tree.query(np.vstack([unit_normals, -unit_normals]))
    half = len(unit_normals)
    flip = distance[half:] < distance[:half]
    distance = np.where(flip, distance[half:], distance[:half])
    index = np.where(flip, index[half:], index[:half])
    heights = np.einsum("tkj,tj->tk", triangles, normals[index]) - offsets[index, None]
    on = (distance <= 2 * np.sin(SURFACE_ANGLE / 2)) & \
        np.all(np.abs(heights) <= SURFACE_BAND * size, axis=1)
    return np.where(on, index, -1)


def _choose_facets(owner, areas, normals, size):
    """Return the covered hull facets to use: all, or MAX_CONTACT_FACETS well spread."""
    on = owner >= 0
    covered = np.bincount(owner[on], weights=areas[on], minlength=len(normals))
    candidates = np.flatnonzero(covered >= MIN_AREA * size**2)
    if len(candidates) == 0:
        return candidates
    return candidates[spread_choice(normals[candidates], covered[candidates],
                                    MAX_CONTACT_FACETS)]


def _area(polygon):
    x, y = np.asarray(polygon).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def read_mesh(path, field="object.mesh_file"):
    """(vertices, faces) of any mesh file trimesh reads, with clear errors naming ``field``."""
    path = Path(path)
    _check_file(path, field)
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as error:  # trimesh raises many unrelated types for unreadable files
        raise InputError(field, f"cannot read {path}: {error}") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.empty((0, 3))), dtype=float)
    faces = np.asarray(getattr(mesh, "faces", np.empty((0, 3), dtype=int)))
    if len(vertices) == 0:
        raise InputError(field, f"{path} holds no vertices")
    if len(faces) == 0:
        raise InputError(field, f"{path} holds no faces (the mesh has no surface)")
    return vertices, faces


def _check_file(path, field):
    if path.is_dir():
        raise InputError(field, f"{path} is a directory, not a file")
    if not path.is_file():
        raise InputError(field, f"no such file: {path}")
    size = path.stat().st_size
    if size == 0:
        raise InputError(field, f"{path} is empty")
    if size > MAX_FILE_BYTES:
        raise InputError(field, f"{path} is {size} bytes, over the limit of {MAX_FILE_BYTES}")


def load_mesh_surface(path, facet_shrink=0.8):
    """Read a mesh file into a MeshSurface; errors name object.mesh_file."""
    vertices, faces = read_mesh(path)
    try:
        return mesh_surface(vertices, faces, facet_shrink, "object.mesh_file")
    except InputError as error:
        if error.field == "object.facet_shrink":
            raise
        raise InputError("object.mesh_file", f"{path}: {error.reason}") from None


def load_mesh_hull(path, facet_shrink=0.8):
    """Read a mesh file into the Polyhedron of its convex hull (``surface: hull``)."""
    vertices, _ = read_mesh(path)
    try:
        return Polyhedron(vertices, facet_shrink)
    except InputError as error:
        if error.field != "object.vertices":
            raise
        raise InputError("object.mesh_file", f"{path}: {error.reason}") from None
