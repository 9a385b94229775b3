"""Pictures of grasps: the object, contacts, friction cones and forces (matplotlib, Agg)."""

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from .grasp.collision import PlaneObstacle  # noqa: E402
from .grasp.force_closure import wrench_scale  # noqa: E402
from .grasp.geometry import Cylinder, Ellipsoid, Polyhedron, Sphere  # noqa: E402
from .grasp.surface_facets import FacetedSurface  # noqa: E402


# Enough of a cloud's points to show its shape, few enough to be drawn quickly.
MAX_POINTS = 3000
# A robot's mesh with more triangles than this is drawn by its convex hull, to stay quick.
MAX_MESH_FACES = 2000
_LIGHT = np.array([0.3, -0.4, 0.87]) / np.linalg.norm([0.3, -0.4, 0.87])
# robot.touch_links' boxes: where they overlap the object, the picture says it is allowed.
TOUCH_COLOUR = "tab:purple"
_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_BOX_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
              [1, 3, 7, 5]]


def plot_grasp(problem, result, path, views=((22, -60), (22, 30))):
    """Write a PNG of the grasp seen from two views, as the paper's figures are.

    With a robot the left view shows the whole arm and the right one the hand close up.
    """
    figure = plt.figure(figsize=(6 * len(views), 6))
    robot = problem.robot.model if problem.robot is not None else None
    # Cone and force lines as long as the object is thick, not as it is long: on a pencil
    # lines of half its length would hide it and tangle.
    shape = problem.object.shape
    line = 0.5 * min(shape.size, 6.0 * float(np.sqrt(wrench_scale(shape).reach.min())))
    for k, (elevation, azimuth) in enumerate(views):
        axes = figure.add_subplot(1, len(views), k + 1, projection="3d")
        # Painted in order (zorder), not by depth: mplot3d sorts whole collections by one
        # depth each, which puts a table over the object standing on it.
        axes.computed_zorder = False
        draw_object(axes, problem.object)
        draw_contacts(axes, result, line)
        half = problem.object.shape.size * 1.4
        centre = problem.object.pose.to_world(problem.object.shape.center)
        if robot is not None and result.link_poses:
            if k == 0:
                centre, half = _whole_robot_view(result.link_poses, centre)
            else:
                half = max(half, 0.12)
            # Clipped to the view: mplot3d draws what lies outside the axes over the labels.
            draw_robot(axes, robot, result.link_poses, (centre, half),
                       problem.robot.touch_links)
            draw_planes(axes, problem.obstacles, centre, half)
        if k > 0 and robot is not None and len(result.contacts) == 2:
            # A pinch: seen at 45 degrees to the line between the pads, so that both pads,
            # the gap between them and the object's side all show.
            line = np.subtract(result.contacts[1].position, result.contacts[0].position)
            azimuth = np.degrees(np.arctan2(line[1], line[0])) + 45.0
        axes.view_init(elevation, azimuth)
        _equal_axes(axes, centre, half)
        axes.set_xlabel("x [m]")
        axes.set_ylabel("y [m]")
        axes.set_zlabel("z [m]")
    figure.suptitle(_title(problem, result))
    handles = _legend(problem, result)
    if handles:
        figure.legend(handles=handles, loc="lower center", ncol=min(len(handles), 4),
                      fontsize=9, frameon=False)
    figure.tight_layout(rect=(0, 0.08, 1, 1))
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _whole_robot_view(link_poses, object_centre):
    """(centre, half side) of a cube holding every link frame and the object, with room."""
    points = np.array([pose["position"] for pose in link_poses.values()] + [object_centre])
    low, high = points.min(axis=0), points.max(axis=0)
    return (low + high) / 2.0, 0.6 * float(np.max(high - low)) + 0.05


def _legend(problem, result):
    """Say what each colour is, for what this picture draws."""
    if not result.contacts:
        return []
    handles = [Patch(facecolor="tab:gray", alpha=0.4, label="object"),
               Line2D([], [], color="tab:red", marker="o", linestyle="", label="contact point"),
               Line2D([], [], color="tab:blue", linewidth=0.8,
                      label="friction cone (edges)" if problem.cone == "linearized"
                      else "friction cone"),
               Line2D([], [], color="tab:green", linewidth=2,
                      label="finger's push on the object (-force)")]
    if hasattr(problem.object.shape, "facets") and problem.object.type != "polyhedron":
        handles.insert(1, Patch(facecolor="tab:blue", alpha=0.4, label="contact regions"))
    if hasattr(problem.object.shape, "points"):
        handles.insert(1, Line2D([], [], color="0.4", marker=".", linestyle="",
                                 label="measured points"))
    if problem.robot is not None and result.link_poses:
        handles.append(Patch(facecolor="tab:orange", alpha=0.5, label="robot collision geometry"))
        if problem.robot.touch_links:
            handles.append(Patch(facecolor=TOUCH_COLOUR, alpha=0.5, label=(
                f"touch links: up to {1e3 * problem.robot.touch_depth:g} mm into the object")))
        if any(isinstance(o, PlaneObstacle) for o in problem.obstacles):
            handles.append(Patch(facecolor="tab:green", alpha=0.3, label="plane obstacle"))
    return handles


def _title(problem, result):
    """Say what the picture shows; without contacts, that there is no grasp, and why."""
    cones = f"{result.cone} cones (mu = {problem.friction_coefficient:g})"
    if problem.contact_model == "soft":
        cones += f", soft fingers (gamma = {problem.torsional_friction:g} m)"
    if not result.contacts:
        why = textwrap.shorten(result.message, 150, placeholder="...")
        return (f"{problem.object.type}, {problem.contacts} contacts, {cones}: no grasp "
                f"({result.status})\n" + "\n".join(textwrap.wrap(why, 90)))
    q1 = f", Q1 = {result.q1:.4g}" if result.q1 is not None else ""
    return f"{problem.object.type}, {len(result.contacts)} contacts, {cones}: {result.status}{q1}"


def draw_object(axes, spec):
    shape, pose = spec.shape, spec.pose
    if isinstance(shape, (Polyhedron, FacetedSurface)):
        faces = [pose.to_world(facet.polygon) for facet in shape.facets]
        if hasattr(shape, "mesh_faces"):  # a mesh: draw it, not only the facets grasped on
            faces = list(pose.to_world(shape.mesh_vertices[shape.mesh_faces].reshape(-1, 3))
                         .reshape(-1, 3, 3))
        axes.add_collection3d(Poly3DCollection(faces, alpha=0.25, facecolor="tab:gray",
                                               edgecolor="k", linewidths=0.5))
        regions = [pose.to_world(facet.shrunk_polygon) for facet in shape.facets]
        axes.add_collection3d(Poly3DCollection(regions, alpha=0.25, facecolor="tab:blue"))
        if hasattr(shape, "points"):  # a cloud: what was measured, beside what was made of it
            points = pose.to_world(shape.points[::max(1, len(shape.points) // MAX_POINTS)])
            axes.scatter(*points.T, s=0.5, color="0.4", alpha=0.3, depthshade=False)
        return
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
    if isinstance(shape, Sphere):
        local = shape.radius * np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v),
                                         np.cos(v)], axis=-1)
    elif isinstance(shape, Ellipsoid):
        local = np.asarray(shape.semi_axes) * np.stack(
            [np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    elif isinstance(shape, Cylinder):
        height = np.linspace(-shape.height / 2, shape.height / 2, 20)
        u, h = np.meshgrid(np.linspace(0, 2 * np.pi, 40), height)
        local = np.stack([shape.radius * np.cos(u), shape.radius * np.sin(u), h], axis=-1)
    else:
        raise TypeError(f"cannot draw {type(shape).__name__}")
    world = pose.to_world(local.reshape(-1, 3) + shape.center).reshape(local.shape)
    axes.plot_surface(world[..., 0], world[..., 1], world[..., 2], color="tab:gray",
                      alpha=0.25, linewidth=0)


def draw_robot(axes, robot, link_poses, view=None, touch_links=()):
    """Draw the kinematic chain as a skeleton, and every collision element of a link, as posed.

    Every element: a finger's pad may be any of its boxes (a parallel gripper's is its
    last). Boxes are drawn with their edges; spheres, cylinders, capsules and meshes as
    shaded surfaces (a mesh of more than MAX_MESH_FACES triangles by a hull of about
    MAX_MESH_FACES / 4 of its vertices); the boxes of ``touch_links``, which may reach
    into the object, in TOUCH_COLOUR.
    ``view`` (centre, half side) clips the drawing to that cube.
    """
    for joint in robot.joints:
        if joint.parent in link_poses and joint.child in link_poses:
            ends = np.array([link_poses[joint.parent]["position"],
                             link_poses[joint.child]["position"]])
            ends = ends if view is None else _clipped_segment(ends, *view)
            if ends is not None:
                axes.plot(*ends.T, color="tab:brown", linewidth=2)
    for link, pose in link_poses.items():
        transform = np.eye(4)
        transform[:3, :3] = Rotation.from_quat(pose["orientation"]).as_matrix()
        transform[:3, 3] = pose["position"]
        for element in robot.collisions.get(link, ()):
            surface = _element_surface(robot, element)
            if surface is None:
                continue
            local, faces = surface
            placed = transform @ element.origin
            world = local @ placed[:3, :3].T + placed[:3, 3]
            if view is not None:
                centre, half = view
                world = np.clip(world, centre - half, centre + half)
                if np.any(np.ptp(world, axis=0) == 0):
                    continue  # wholly outside the view: clamped flat onto its side
            polygons = world[faces]
            if element.type == "box":
                colour = TOUCH_COLOUR if link in touch_links else "tab:orange"
                style = {"facecolor": colour, "edgecolor": "k", "linewidths": 0.3}
            else:
                style = {"facecolors": _shaded(polygons), "edgecolors": "none"}
            axes.add_collection3d(Poly3DCollection(polygons, alpha=0.35, **style))


def _shaded(triangles):
    """Orange, darker where a triangle faces away from a light above: round things look round."""
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-15)
    light = np.abs(normals @ _LIGHT)
    return np.clip(np.outer(0.45 + 0.55 * light, matplotlib.colors.to_rgb("tab:orange")),
                   0.0, 1.0)


def _element_surface(robot, element):
    """Return (vertices, faces) of a collision element in its own frame, or None (empty)."""
    if element.type == "box":
        return _CORNERS * element.size, np.array(_BOX_FACES)
    import trimesh  # 1.6 s to import: only pictures of robots need it

    if element.type == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=element.radius)
    elif element.type == "cylinder":
        mesh = trimesh.creation.cylinder(radius=element.radius, height=element.length,
                                         sections=24)
    elif element.type == "capsule":
        # trimesh's height is the distance between the caps' centres: URDF's length.
        mesh = trimesh.creation.capsule(height=element.length, radius=element.radius,
                                        count=[24, 12])
    elif element.type == "mesh":
        mesh = trimesh.load(robot.mesh_path(element), force="mesh")
        mesh.apply_scale(element.mesh_scale)
        if len(mesh.faces) > MAX_MESH_FACES:
            # mplot3d draws tens of thousands of triangles slowly: the hull of a spread
            # of the vertices shows the shape.
            step = len(mesh.vertices) // (MAX_MESH_FACES // 4) + 1
            mesh = trimesh.convex.convex_hull(mesh.vertices[::step])
    else:
        return None
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _clipped_segment(ends, centre, half):
    """Return the part of segment ``ends`` (2, 3) inside the cube of ``half`` about ``centre``.

    None if it misses the cube (Liang-Barsky, one slab per axis).
    """
    start, step = ends[0] - centre, ends[1] - ends[0]
    low, high = 0.0, 1.0
    for axis in range(3):
        if abs(step[axis]) < 1e-15:
            if abs(start[axis]) > half:
                return None
            continue
        a, b = sorted(((-half - start[axis]) / step[axis], (half - start[axis]) / step[axis]))
        low, high = max(low, a), min(high, b)
        if low > high:
            return None
    return np.array([ends[0] + low * step, ends[0] + high * step])


def draw_planes(axes, obstacles, centre, half):
    """Draw each plane obstacle (a table, a wall) as a square of ``half`` about ``centre``.

    Returns the squares' corners, (4, 3) each.
    """
    squares = []
    for plane in obstacles:
        if not isinstance(plane, PlaneObstacle):
            continue
        foot = centre - (plane.normal @ centre - plane.offset) * plane.normal
        u = np.cross(plane.normal, [1.0, 0.0, 0.0] if abs(plane.normal[0]) < 0.9 else
                     [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(plane.normal, u)
        square = [foot + half * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        axes.add_collection3d(Poly3DCollection([square], alpha=0.15, facecolor="tab:green",
                                               zorder=0))  # under everything
        squares.append(np.array(square))
    return squares


def draw_contacts(axes, result, length):
    """Contacts (red), cone edges or a ring for nonlinear cones (blue), forces (green).

    ``length``: of the cone edges and the force arrows.
    """
    mu = result.friction_coefficient
    for contact in result.contacts:
        p, n, f = (np.asarray(contact.position), np.asarray(contact.normal),
                   np.asarray(contact.force))
        axes.scatter(*p, color="tab:red", s=40, depthshade=False, zorder=5)  # never hidden
        # The cone opens inward, around -n: forces push into the object along c_i's side.
        edges = (np.asarray(contact.cone_edges) if contact.cone_edges is not None
                 else _ring(n, mu, 16))
        for e in edges:
            tip = p - length * e
            axes.plot(*np.column_stack([p, tip]), color="tab:blue", linewidth=0.8)
        force = f / max(np.linalg.norm(f), 1e-12)
        axes.quiver(*p, *(-length * force), color="tab:green", linewidth=2)


def _ring(normal, mu, count):
    """Return unit generators of the nonlinear cone about ``normal``, for drawing."""
    tangent = np.cross(normal, [1.0, 0.0, 0.0])
    if np.linalg.norm(tangent) < 1e-6:
        tangent = np.cross(normal, [0.0, 1.0, 0.0])
    tangent /= np.linalg.norm(tangent)
    bitangent = np.cross(normal, tangent)
    angles = 2 * np.pi * np.arange(count) / count
    rays = normal + mu * (np.outer(np.cos(angles), tangent) + np.outer(np.sin(angles), bitangent))
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def _equal_axes(axes, centre, half):
    centre = np.asarray(centre, dtype=float)
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_zlim(centre[2] - half, centre[2] + half)
    axes.set_box_aspect((1, 1, 1))
    for axis in (axes.xaxis, axes.yaxis, axes.zaxis):
        axis.set_major_locator(MaxNLocator(5))  # tick labels of 10 cm views do not overlap
