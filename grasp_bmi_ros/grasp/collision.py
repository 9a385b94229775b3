"""Collision-free grasp postures: the robot's links against the object and the obstacles.

What is checked: every collision element (box, sphere, cylinder, capsule; a mesh by its
convex hull) of every link against the object, and every element of a link that moves
against every obstacle (a plane, every link on the side its normal points to, or a box),
each at least ``clearance`` away. Exceptions: the element that makes a contact touches
the object at its contact point (it may not penetrate it); the elements of the touch
links (``robot.touch_links``) may touch the object and reach ``touch_depth`` into it, for
collision boxes that overhang a fingertip sphere, as Allegro's distal boxes do (MoveIt's
touch_links: an allowance the user states about their model); links welded to the base
cannot move, so the obstacles they touch (the table the robot stands on) are the scene's
business. Collisions between the robot's own links: ``self_collision``.

In the BMI (maximal coordinates of ``kinematics``), each modelled (element, target) pair
is one half-space a . y >= h that the element must stay in, beyond its margin (the
clearance, or -touch_depth for a touch link and the object): every
support point v = p + R(q) v_l of the element (box corners, sphere centre, capsule end
centres, the corners of the octagons circumscribing a cylinder's ends, a mesh's hull
vertices or, past 48 of them, those of a 26-DOP holding the hull; quadratic in the
coordinates, no new variables) keeps a . v >= h + r + margin, r the element's radius
(0 but for spheres and capsules). The element lies in conv(support points) + r ball, so
this is sound, if conservative. For a plane obstacle the half-space is the plane. For the
object and box obstacles, convex bodies B, it is a separating half-space a . y >= h_B(a),
h_B the support function of B, so the body lies on the other side: a is chosen from the
posture that overlapped and then fixed, like the linearisation of a sequential convex
program. It is the direction (a facet normal of a box or hull; for a sphere, ellipsoid
or cylinder the best of the gauge's outward direction at the element's centre and 500
spread ones) that the element's support points are least far from leaving, so the
least move clears it; a box obstacle takes only facets with the object outside. A
non-convex object is replaced by its convex hull, which is sound. (A free separating
plane per pair, with the link pose lifted into variables to keep a . v bilinear,
converged on none of our table scenes.) The element of the link before a face-contact
link gets, against a convex object, the face plane instead (``BehindFace``): it moves
with the grasp, which no fixed half-space does.

Pairs are modelled lazily (constraint generation): only those the exact check found
closer than the clearance in an earlier solve. Algorithm 1 on a posture is fragile, and
even inactive rows change its path: on the Fig. 21 can, the corners of all 20 links
against a table far below kept t_k at 3e-6, above the rank tolerance, and one inactive
half-space z >= h on one finger link converged for h = 0.2 m but not for 0.005 m or
0.405 m. Modelling the face planes of all finger links before the first solve left
robot_cylinder.yaml unconverged on the seeds tried, so they are lazy too; the planner
re-solves from the colliding posture instead (``GraspPlanner.plan``).

The exact check (``CollisionCheck``) computes signed distances with FCL (python-fcl:
GJK/EPA on the primitives; the object is its real sphere, ellipsoid, cylinder or convex
polyhedron) at forward-kinematics poses from yourdfpy, and plane distances in closed form.
"""

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from ..bmi import dot
from ..errors import InputError, key_field
from .collision_elements import frozen
from .geometry import Cylinder, Ellipsoid, Polyhedron, Pose, Sphere, vector
from .robot_model import Joint
from .self_collision import (SPREAD_DIRECTIONS, SelfSeparation, placed, self_collision_pairs,
                             signed_distance)

# Solver and FK round-off: a distance this far below its bound still passes (metres; the
# same tolerance as the posture check's contact points).
DISTANCE_TOLERANCE = 1e-4
# How deep the contact element may sink into the object at its contact point (metres).
CONTACT_DEPTH_TOLERANCE = 1e-4
# The objects whose every tangent plane supports them (``BehindFace``).
CONVEX_SHAPES = (Sphere, Ellipsoid, Cylinder, Polyhedron)
OBSTACLE_FIELDS = {"plane": ("point", "normal"), "box": ("size", "position", "orientation")}


# A cylinder lies in the hull of the regular octagons circumscribing its end disks
# (radius r / cos(pi / 8) at z = +-l / 2; here r = l = 1), flush with its flat ends. The
# capsule of its end centres, r beyond either end, made neighbours one link apart
# inseparable: arm7's link5 and link7 capsules overlap whatever joint6 does (5 + 4 cm
# past ends 6 cm apart), so a grasp whose first posture had them touch was lost.
_RIM_ANGLES = np.arange(8) * np.pi / 4
_CYLINDER_RIMS = np.array([[np.cos(a) / np.cos(np.pi / 8), np.sin(a) / np.cos(np.pi / 8), z]
                           for z in (-0.5, 0.5) for a in _RIM_ANGLES])


@dataclass(frozen=True, eq=False)
class Element:
    """One collision element of ``link``: ``kind`` with ``size`` at ``origin`` (link frame).

    size: box (x, y, z); sphere (r,); cylinder and capsule (r, length) along their z;
    mesh: () with ``vertices``, its convex hull's vertices in the element frame,
    ``outer``, the few vertices of a polytope holding the hull (the BMI's support
    points), and ``convex``, the hull as an FCL geometry.
    """

    link: str
    kind: str
    size: tuple
    origin: np.ndarray
    vertices: np.ndarray | None = None
    outer: np.ndarray | None = None
    convex: object | None = None  # fcl.Convex

    def support(self):
        """(points in the link frame, radius r): the element lies in conv(points) + r ball."""
        if self.kind == "box":
            half = np.asarray(self.size) / 2.0
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1)
                              for z in (-1, 1)]) * half
            radius = 0.0
        elif self.kind == "sphere":
            local, radius = np.zeros((1, 3)), self.size[0]
        elif self.kind == "cylinder":
            local, radius = _CYLINDER_RIMS * [self.size[0], self.size[0], self.size[1]], 0.0
        elif self.kind == "capsule":
            local = np.array([[0.0, 0.0, -0.5], [0.0, 0.0, 0.5]]) * self.size[1]
            radius = self.size[0]
        else:
            local, radius = self.outer, 0.0
        return local @ self.origin[:3, :3].T + self.origin[:3, 3], radius

    def plane_distance(self, pose, normal, offset):
        """Exact least n . y - d over the element at the 4x4 link ``pose`` (base frame)."""
        transform = pose @ self.origin
        rotation, centre = transform[:3, :3], transform[:3, 3]
        height = float(normal @ centre) - offset
        if self.kind == "box":
            return height - float(np.abs(rotation.T @ normal) @ np.asarray(self.size)) / 2.0
        if self.kind == "sphere":
            return height - self.size[0]
        if self.kind in ("cylinder", "capsule"):
            radius, length = self.size
            along = float(abs(normal @ rotation[:, 2]))
            across = math.sqrt(max(0.0, 1.0 - along * along)) if self.kind == "cylinder" \
                else 1.0
            return height - along * length / 2.0 - radius * across
        return float(np.min(self.vertices @ rotation.T @ normal)) + height

    def fcl_geometry(self):
        """Return the element as an FCL collision geometry (in its own frame)."""
        import fcl
        if self.kind == "box":
            return fcl.Box(*self.size)
        if self.kind == "sphere":
            return fcl.Sphere(self.size[0])
        if self.kind == "cylinder":
            return fcl.Cylinder(*self.size)
        if self.kind == "capsule":
            return fcl.Capsule(*self.size)
        return self.convex


def _fcl_convex(vertices, simplices=None):
    """Return the FCL convex body of ``vertices``' hull (its triangles, if known)."""
    import fcl
    simplices = ConvexHull(vertices).simplices if simplices is None else simplices
    faces = np.hstack([np.full((len(simplices), 1), 3), simplices]).ravel()
    return fcl.Convex(np.asarray(vertices, dtype=float), len(simplices), faces)


def _mesh_hull(path, scale, where):
    """Return (hull vertices, their ``outer_polytope``, FCL hull) of the mesh ``path``, scaled."""
    stat = path.stat()
    try:
        return _loaded_hull(str(path), stat.st_mtime_ns, stat.st_size, tuple(scale))
    # trimesh raises whatever its parser meets (ValueError, NotImplementedError for an
    # unknown format, IndexError for a malformed OBJ, OSError, ...): all mean a bad file.
    except Exception as error:
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else "unreadable"
        raise InputError("robot.urdf", f"{where}: collision mesh {str(path)!r}: "
                                       f"{first_line}") from None


@lru_cache(maxsize=64)
def _loaded_hull(path, mtime, size, scale):
    # Cached by file and version: a plan, and every plan of the node, rebuilds its model,
    # and qhull over a detailed mesh takes most of a second.
    import trimesh
    vertices = trimesh.load(path, force="mesh").vertices * np.asarray(scale)
    try:
        hull = ConvexHull(vertices)
    except QhullError:
        # A flat mesh (a plate, a pad): joggled, qhull still finds its extreme points,
        # and the triangles over them span it.
        hull = ConvexHull(vertices, qhull_options="QJ")
    position = np.zeros(len(vertices), dtype=int)
    position[hull.vertices] = np.arange(len(hull.vertices))
    kept = vertices[hull.vertices]
    return frozen(kept), frozen(outer_polytope(kept)), _fcl_convex(kept,
                                                                   position[hull.simplices])


# The 26 directions of a cube's faces, edges and corners: the normals of ``outer_polytope``.
_DOP_DIRECTIONS = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)]) - 1.0
_DOP_DIRECTIONS /= np.linalg.norm(_DOP_DIRECTIONS, axis=1, keepdims=True)
# A hull with more vertices than this is replaced, in the BMI, by its 26-DOP.
MAX_SUPPORT_POINTS = 48


def outer_polytope(vertices):
    """Return the vertices of a polytope of few vertices that holds conv(``vertices``).

    The hull itself when it has at most MAX_SUPPORT_POINTS vertices, else its 26-DOP:
    the intersection of its supporting half-spaces along 26 fixed directions, which
    contains it. Each support point is one BMI row per modelled pair, and a detailed mesh
    has thousands of hull vertices; the 26-DOP keeps the rows sound (it holds the mesh)
    and few.
    """
    if len(vertices) <= MAX_SUPPORT_POINTS:
        return vertices
    # 1 um wider on every side: a flat mesh's 26-DOP then still has an interior.
    offsets = np.max(vertices @ _DOP_DIRECTIONS.T, axis=0) + 1e-6
    halfspaces = np.column_stack([_DOP_DIRECTIONS, -offsets])
    # The hull's centroid is strictly inside: qhull needs an interior point.
    corners = HalfspaceIntersection(halfspaces, np.mean(vertices, axis=0)).intersections
    return np.unique(np.round(corners, 12), axis=0)


def _element(record, robot):
    """Return the ``Element`` of a ``RobotModel`` collision record (its sizes checked)."""
    where = f"link {record.link!r} collision {record.index}"
    origin = np.array(record.origin)
    if record.type == "box":
        return Element(record.link, "box", tuple(record.size), origin)
    if record.type == "sphere":
        return Element(record.link, "sphere", (record.radius,), origin)
    if record.type in ("cylinder", "capsule"):
        return Element(record.link, record.type, (record.radius, record.length), origin)
    if record.type == "mesh":
        return Element(record.link, "mesh", (), origin,
                       *_mesh_hull(robot.mesh_path(record), record.mesh_scale, where))
    if record.type == "empty":
        raise InputError("robot.urdf", f"{where}: no geometry")
    raise InputError("robot.urdf", f"{where}: unknown geometry <{record.type}>")


def collision_elements(robot):
    """Every collision element of the robot's tree links, from its model's records."""
    return [_element(record, robot) for link in robot.link_names
            for record in robot.collision_elements(link)]


@dataclass(frozen=True, eq=False)
class PlaneObstacle:
    """Every link stays on the side of the plane through ``point`` that ``normal`` faces."""

    point: np.ndarray
    normal: np.ndarray  # unit

    @property
    def offset(self):
        return float(self.normal @ self.point)

    def to_dict(self):
        return {"type": "plane", "point": self.point.tolist(), "normal": self.normal.tolist()}


@dataclass(frozen=True, eq=False)
class BoxObstacle:
    """A solid box of edge lengths ``size`` placed by ``pose`` in the base frame."""

    size: np.ndarray
    pose: Pose

    def vertices(self):
        half = self.size / 2.0
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return self.pose.to_world(corners * half)

    def to_dict(self):
        return {"type": "box", "size": self.size.tolist(),
                "position": self.pose.position.tolist(),
                "orientation": self.pose.orientation.tolist()}


def parse_obstacles(data: list) -> tuple[PlaneObstacle | BoxObstacle, ...]:
    """Validate the problem's ``obstacles`` list into PlaneObstacle / BoxObstacle records."""
    if not isinstance(data, list):
        raise InputError("obstacles", "must be a list of {type: plane | box, ...}")
    obstacles = []
    for k, entry in enumerate(data):
        name = f"obstacles[{k}]"
        if not isinstance(entry, dict):
            raise InputError(name, "must be a mapping")
        kind = entry.get("type")
        if kind not in OBSTACLE_FIELDS:
            raise InputError(f"{name}.type", f"must be plane or box, got {kind!r}")
        for key in entry:
            if key != "type" and key not in OBSTACLE_FIELDS[kind]:
                raise InputError(f"{name}.{key_field(key)}", f"unknown key for type {kind}")
        if kind == "plane":
            for key in ("point", "normal"):
                if key not in entry:
                    raise InputError(f"{name}.{key}", "is required for type plane")
            normal = vector(entry["normal"], 3, f"{name}.normal")
            if not np.linalg.norm(normal) > 1e-9:
                raise InputError(f"{name}.normal", "must be non-zero")
            obstacles.append(PlaneObstacle(vector(entry["point"], 3, f"{name}.point"),
                                           normal / np.linalg.norm(normal)))
            continue
        if "size" not in entry:
            raise InputError(f"{name}.size", "is required for type box")
        size = vector(entry["size"], 3, f"{name}.size")
        if not np.all(size > 0):
            raise InputError(f"{name}.size", f"must be positive, got {entry['size']!r}")
        orientation = vector(entry.get("orientation", [0, 0, 0, 1]), 4, f"{name}.orientation")
        if abs(np.linalg.norm(orientation) - 1.0) > 1e-6:
            raise InputError(f"{name}.orientation", "must be a unit quaternion (x, y, z, w)")
        obstacles.append(BoxObstacle(size, Pose(vector(entry.get("position", [0, 0, 0]), 3,
                                                       f"{name}.position"), orientation)))
    return tuple(obstacles)


@dataclass(frozen=True, eq=False)
class Body:
    """A convex body in the base frame: ``name``, its FCL geometry and its support function."""

    name: str
    kind: str  # sphere | ellipsoid | cylinder | vertices
    pose: Pose
    size: tuple = ()
    vertices: np.ndarray | None = None

    @property
    def centre(self):
        """Return a point inside the body: its pose's origin, or its vertices' mean."""
        if self.kind == "vertices":
            return np.mean(self.vertices, axis=0)
        return self.pose.position

    def support_value(self, a):
        """h_B(a) = max over the body of a . y, for a unit direction a."""
        centre, rotation = self.pose.position, self.pose.rotation
        if self.kind == "vertices":
            return float(np.max(self.vertices @ a))
        if self.kind == "sphere":
            return float(a @ centre) + self.size[0]
        if self.kind == "ellipsoid":
            return float(a @ centre + np.linalg.norm(np.asarray(self.size) * (rotation.T @ a)))
        radius, height = self.size
        axis = rotation[:, 2]
        return float(a @ centre + height / 2.0 * abs(a @ axis)
                     + radius * np.linalg.norm(a - (a @ axis) * axis))

    def separating_direction(self, point, points=None, side=None):
        """Return a unit a whose half-space a . y >= h_B(a) should hold ``point`` (base frame).

        For a polytope, a is a facet normal: the facet whose outside ``points`` (the
        element's support points, default ``point``) are least far from leaving, among
        the facets that have ``side`` outside when it is given. An obstacle gets the
        object's centre as ``side``: the fingers reach the object, so they pass it on the
        object's side. Without that, a finger 27 mm deep in a 50 mm table top was sent
        through its bottom face, and the relaxation with those rows was infeasible.
        In closed form, not by FCL: its EPA can loop on a point deep inside a body.
        """
        if self.kind == "vertices":
            equations = ConvexHull(self.vertices).equations
            points = np.atleast_2d(point if points is None else points)
            margins = np.min(points @ equations[:, :3].T + equations[:, 3], axis=0)
            if side is not None and np.any(equations[:, :3] @ side + equations[:, 3] > 0):
                margins[equations[:, :3] @ side + equations[:, 3] <= 0] = -np.inf
            return equations[int(np.argmax(margins)), :3]
        if points is not None:
            # The direction, of the centre's and of a spread of others, that the points
            # are least far from leaving: the least move of the element that separates.
            candidates = np.vstack([self.separating_direction(point), SPREAD_DIRECTIONS])
            margins = [np.min(points @ a) - self.support_value(a) for a in candidates]
            return candidates[int(np.argmax(margins))]
        rotation = self.pose.rotation
        local = rotation.T @ (point - self.pose.position)
        if self.kind == "sphere":
            away = local
        elif self.kind == "ellipsoid":
            away = local / np.asarray(self.size) ** 2  # the gradient of the gauge
        else:
            radius, height = self.size
            radial = np.array([local[0], local[1], 0.0])
            axial = abs(local[2]) - height / 2.0 > np.linalg.norm(radial) - radius
            away = np.array([0.0, 0.0, np.sign(local[2])]) if axial else radial
        if not np.linalg.norm(away) > 1e-12:
            away = np.array([0.0, 0.0, 1.0])
        away = rotation @ away
        return away / np.linalg.norm(away)

    def fcl_object(self):
        import fcl
        if self.kind == "sphere":
            geometry = fcl.Sphere(self.size[0])
        elif self.kind == "ellipsoid":
            geometry = fcl.Ellipsoid(*self.size)
        elif self.kind == "cylinder":
            geometry = fcl.Cylinder(*self.size)
        else:
            geometry = _fcl_convex(self.pose.to_local(self.vertices))
        return fcl.CollisionObject(geometry, fcl.Transform(self.pose.rotation,
                                                           self.pose.position))


def object_body(shape, pose):
    """Return the object as a Body: its own geometry, or the convex hull of its vertices."""
    if isinstance(shape, Sphere):
        return Body("object", "sphere", pose, (shape.radius,))
    if isinstance(shape, Ellipsoid):
        return Body("object", "ellipsoid", pose, tuple(shape.semi_axes))
    if isinstance(shape, Cylinder):
        return Body("object", "cylinder", pose, (shape.radius, shape.height))
    vertices = getattr(shape, "vertices", None)
    if vertices is None:
        raise InputError("object.type", f"collision checking does not know the shape "
                                        f"{type(shape).__name__}")
    return Body("object", "vertices", pose, vertices=pose.to_world(np.asarray(vertices)))


@dataclass(frozen=True, eq=False)
class BehindFace:
    """The face plane of a contact: a link next to the contact link stays behind it.

    A contact face touches the object at x with its outward normal n = -c, c the
    object's outward normal there, so the face's plane is the object's tangent plane at
    x. A convex object lies wholly in front of it (n . (y - x) >= 0), so an element of
    the contact link's parent link whose support points keep n . (v - x) <=
    -(r + margin) is clear of the object (``CollisionModel.margin``), wherever the
    grasp is. Written in the contact link's frame, where the face is fixed, the
    parent's points depend only on the joint between the two: the rows are quadratic in
    that joint's half-angle pair (``kinematics.parent_point_in_child``), and need no
    pose of the parent link.

    Unlike a fixed half-space this one moves with the grasp. On the Fig. 21 can the
    colliding finger_k_link_2 boxes had their contact faces on a corner of the
    admissible face; no posture near it keeps them in any fixed half-space (the
    linearised rows are infeasible there), and Algorithm 1, started afresh or from that
    posture, converged on none of the seeds tried.
    """

    link: str  # the contact link, whose face it is
    joint: Joint  # from the element's link to ``link``
    normal: np.ndarray  # the face's outward normal, contact link frame
    point: np.ndarray  # a point of the face plane, contact link frame

    def rows(self, program, robot_vars, element, margin):
        """Return one row >= 0 per support point of ``element`` (on the joint's parent)."""
        from .kinematics import parent_point_in_child
        points, radius = element.support()
        return [-dot(self.normal, parent_point_in_child(program, robot_vars, self.joint, v)
                     - self.point) - radius - margin for v in points]


@dataclass(frozen=True, eq=False)
class CollisionModel:
    """What the posture BMI keeps apart: elements, the object and obstacles, modelled pairs.

    ``targets`` maps "object" and "obstacles[k]" to a ``Body`` or ``PlaneObstacle``;
    ``exempt`` holds the indices of the contact elements (free to touch the object);
    ``pairs`` maps the modelled (element index, target name) pairs to their half-space,
    (unit a, h): a . y >= h + r + margin on the element's support points, or a
    ``BehindFace``, or for (index, "self[j]") a ``SelfSeparation`` from element j;
    ``faces`` maps the parent link of a face contact's link to the ``BehindFace`` that
    keeps it off a convex object. ``self_pairs`` are the element pairs (i, j) checked
    for self-collision, ``disabled`` the link pairs (a, b, reason) that are not
    (``self_collision``). The elements of ``touch_links`` keep -``touch_depth`` from the
    object instead of ``clearance`` (``margin``); ``fingertip_links`` are the contact
    links and their parents, whose failures name the allowance.
    """

    elements: tuple
    targets: dict
    clearance: float
    exempt: frozenset
    static_links: frozenset
    pairs: dict = field(default_factory=dict)
    faces: dict = field(default_factory=dict)
    self_pairs: tuple = ()
    disabled: tuple = ()
    touch_links: frozenset = frozenset()
    touch_depth: float = 0.0
    fingertip_links: frozenset = frozenset()

    def touches(self, index, name):
        """Whether (element ``index``, target ``name``) is a touch link's pair with the object."""
        return name == "object" and self.elements[index].link in self.touch_links

    def margin(self, index, name):
        """Return the least distance of the pair: -touch_depth for a touch pair, else clearance."""
        return -self.touch_depth if self.touches(index, name) else self.clearance

    @classmethod
    def of_problem(cls, problem):
        """Return the model of a robot problem: its robot, object, obstacles, clearance."""
        robot = problem.robot.model
        elements = tuple(collision_elements(robot))
        targets = {"object": object_body(problem.object.shape, problem.object.pose)}
        for k, obstacle in enumerate(problem.obstacles):
            name = f"obstacles[{k}]"
            targets[name] = obstacle if isinstance(obstacle, PlaneObstacle) \
                else Body(name, "vertices", obstacle.pose, vertices=obstacle.vertices())
        exempt = frozenset(index for link, spec in problem.robot.contact_faces
                           for index in contact_elements(elements, link, spec))
        faces = {}
        if isinstance(problem.object.shape, CONVEX_SHAPES):
            faces = behind_faces(robot, problem.robot.contact_faces)
        self_pairs, disabled = (), ()
        if problem.robot.self_collision:
            self_pairs, disabled = self_collision_pairs(robot, elements,
                                                        problem.robot.allowed_collisions)
        contact_links = {link for link, _ in problem.robot.contact_faces}
        fingertips = contact_links | {joint.parent for joint in robot.joints
                                      if joint.child in contact_links}
        return cls(elements, targets, problem.clearance, exempt,
                   frozenset(static_links(robot)), faces=faces,
                   self_pairs=tuple(self_pairs), disabled=tuple(disabled),
                   touch_links=problem.robot.touch_links,
                   touch_depth=problem.robot.touch_depth, fingertip_links=frozenset(fingertips))

    def with_pairs(self, pairs):
        """Return this model with the half-spaces of ``pairs`` ({pair: (a, h)}) added."""
        return replace(self, pairs={**pairs, **self.pairs})

    @property
    def links(self):
        """Links whose poses the BMI needs: those of the modelled fixed half-spaces.

        Modelling every link's pose from the start would grow the relaxation for rows
        that may never be needed, and it measurably hurts convergence.
        """
        links = set()
        for (index, _), half_space in self.pairs.items():
            if isinstance(half_space, SelfSeparation):
                links.add(self.elements[half_space.second].link)
            if not isinstance(half_space, BehindFace):
                links.add(self.elements[index].link)
        return sorted(links - self.static_links)

    def add_to(self, program, robot_vars):
        """One half-space constraint per support point of every modelled pair."""
        for (index, name), half_space in sorted(self.pairs.items(), key=lambda item: item[0]):
            element = self.elements[index]
            if isinstance(half_space, SelfSeparation):
                program.add_inequality_constraint(half_space.rows(self.elements, robot_vars))
                continue
            margin = self.margin(index, name)
            if isinstance(half_space, BehindFace):
                program.add_inequality_constraint(
                    half_space.rows(program, robot_vars, element, margin))
                continue
            normal, offset = half_space
            points, radius = element.support()
            program.add_inequality_constraint(
                [dot(normal, robot_vars.point(element.link, v)) - offset - radius - margin
                 for v in points])


def behind_faces(robot, contact_faces):
    """Return {parent link: BehindFace} for the planar-face contacts' links.

    A contact link on a fixed joint has no joint to bend: its parent gets no face plane,
    and neither does a parent that two contact links share.
    """
    from .finger_contacts import FaceGeometry, finger_geometry
    joints = {joint.child: joint for joint in robot.joints}
    faces, shared = {}, set()
    for link, spec in contact_faces:
        geometry = finger_geometry(robot, link, spec)
        joint = joints.get(link)
        if not isinstance(geometry, FaceGeometry) or joint is None or joint.type == "fixed":
            continue
        face = geometry.face
        if joint.parent in faces:
            shared.add(joint.parent)
        faces[joint.parent] = BehindFace(link, joint, np.asarray(face.normal, dtype=float),
                                         np.mean(face.vertices, axis=0))
    return {parent: face for parent, face in faces.items() if parent not in shared}


def static_links(robot):
    """Links welded to the base: no movable joint between them and the base."""
    fixed = {robot.base_link}
    for joint in robot.joints:
        if joint.type == "fixed" and joint.parent in fixed:
            fixed.add(joint.child)
    return fixed


def contact_elements(elements, link, spec):
    """Return the indices of the elements that carry the contact of ``spec`` (ContactSpec).

    The element ``spec.collision`` names, else the first box for a face, else the link's
    first element; a declared pad lies on the link's own (mesh) geometry, so every
    element of the link may touch.
    """
    own = [index for index, element in enumerate(elements) if element.link == link]
    if spec.pad is not None:
        return own
    if spec.collision is not None:
        position = spec.collision
    elif spec.face is not None:
        boxes = [k for k, index in enumerate(own) if elements[index].kind == "box"]
        position = boxes[0] if boxes else len(own)
    else:
        position = 0
    if not 0 <= position < len(own):
        raise InputError("robot.contact_faces", f"no collision element of {link!r} holds its "
                                                "contact")
    return [own[position]]


def _touch_hint(model, element, name):
    """Name robot.touch_links where a fingertip's link meets the object.

    A collision box that overhangs a fingertip sphere (Allegro's) meets the object at
    contacts well off the finger's axis; only its owner can say whether the real link
    is smaller.
    """
    if name != "object" or element.link not in model.fingertip_links:
        return ""
    return "; a link at a fingertip: robot.touch_links lets it touch"


@dataclass
class CollisionReport:
    """Outcome of ``CollisionCheck.check``: failures (empty when it passes) and the margin.

    ``min_clearance``/``min_clearance_link`` are the least distance of a checked pair
    (negative: penetration) and its link; ``overlapping`` maps the (element index,
    target name) pairs closer than their margin to a half-space (a, h) that would keep
    them apart, and the overlapping self pairs (i, "self[j]") to a ``SelfSeparation``.
    ``min_self_clearance``/``min_self_clearance_pair`` are the least distance of a
    self-collision pair and its two links (None when no pair is checked), and
    ``min_touch_distance``/``min_touch_link`` those of the touch links' pairs with the
    object (None without touch links), which ``min_clearance`` leaves out.
    """

    failures: list
    min_clearance: float | None
    min_clearance_link: str | None
    overlapping: dict
    min_self_clearance: float | None = None
    min_self_clearance_pair: tuple[str, str] | None = None
    min_touch_distance: float | None = None
    min_touch_link: str | None = None


class CollisionCheck:
    """Exact distances of every element to the object and the obstacles at FK poses.

    ``last_report`` is the report of the last ``check``.
    """

    def __init__(self, model):
        self.model = model
        self._bodies = {name: target.fcl_object() for name, target in model.targets.items()
                        if isinstance(target, Body)}
        self.last_report = None

    def check(self, poses):
        """Check the link ``poses`` ({link: 4x4 in the base frame}, from yourdfpy)."""
        model = self.model
        failures, overlapping, objects = [], {}, {}
        least = touch_least = (np.inf, None)
        for index, element in enumerate(model.elements):
            pose = poses[element.link]
            placed_element = objects[index] = placed(element, pose)
            for name, target in model.targets.items():
                # A link welded to the base cannot avoid anything: only the object counts.
                if element.link in model.static_links and name != "object":
                    continue
                if isinstance(target, PlaneObstacle):
                    distance = element.plane_distance(pose, target.normal, target.offset)
                else:
                    distance = signed_distance(placed_element, self._bodies[name])
                if name == "object" and index in model.exempt:
                    if distance < -CONTACT_DEPTH_TOLERANCE:
                        failures.append(f"{element.link} sinks {-distance:.3g} m into the "
                                        "object at its contact")
                    continue
                touch = model.touches(index, name)
                if touch:
                    touch_least = min(touch_least, (distance, element.link), key=lambda t: t[0])
                else:
                    least = min(least, (distance, element.link), key=lambda t: t[0])
                if distance < model.margin(index, name) - DISTANCE_TOLERANCE:
                    overlapping[(index, name)] = self._half_space(element, pose, target,
                                                                  name)
                    failures.append(
                        f"{element.link} reaches {-distance:.3g} m into the object "
                        f"(robot.touch_depth {model.touch_depth:g})" if touch else
                        f"{element.link} is {distance:.3g} m from {name} "
                        f"(clearance {model.clearance:g}{_touch_hint(model, element, name)})")
        self_least = self._check_self(poses, objects, failures, overlapping)
        # None also when every element of the touch links carries a contact (exempt).
        touched = (None, None) if touch_least[1] is None \
            else (float(touch_least[0]), touch_least[1])
        # None when every object pair is exempt or a touch pair and nothing else is checked.
        self.last_report = CollisionReport(failures, None if least[1] is None
                                           else float(least[0]), least[1], overlapping,
                                           *self_least, *touched)
        return self.last_report

    def _check_self(self, poses, objects, failures, overlapping):
        """Check the self-collision pairs (``objects``: the placed elements).

        Return (least distance, its link pair).
        """
        model = self.model
        if not model.self_pairs:
            return None, None
        least = (np.inf, None)
        for i, j in model.self_pairs:
            distance = signed_distance(objects[i], objects[j])
            links = (model.elements[i].link, model.elements[j].link)
            least = min(least, (distance, links), key=lambda t: t[0])
            if distance < -DISTANCE_TOLERANCE:
                overlapping[(i, f"self[{j}]")] = SelfSeparation.at(
                    model.elements, i, j, poses, model.static_links)
                failures.append(f"{links[0]} is {distance:.3g} m from {links[1]} "
                                "(self-collision)")
        return float(least[0]), least[1]

    def _half_space(self, element, pose, target, name):
        """Return (a, h) of the pair's half-space, chosen at this posture (see the module)."""
        if isinstance(target, PlaneObstacle):
            return target.normal, target.offset
        if name == "object" and element.link in self.model.faces:
            return self.model.faces[element.link]
        centre = (pose @ element.origin)[:3, 3]
        points, _ = element.support()
        points = points @ pose[:3, :3].T + pose[:3, 3]
        side = None if name == "object" else self.model.targets["object"].centre
        normal = target.separating_direction(centre, points, side)
        return normal, target.support_value(normal)
