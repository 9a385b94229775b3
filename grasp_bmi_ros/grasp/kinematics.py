"""Robot kinematics in maximal coordinates as BMI constraints (Section 3.2, eq. 18a-21).

Every link has a unit quaternion q (w, x, y, z) and a position p in the robot base frame,
and every revolute joint the half-angle pair u = (c, s) = (cos theta/2, sin theta/2).
A link quaternion is kept at degree one so that R(q) p (eq. 18a) stays quadratic: where
eq. 18b would make it bilinear (a moving parent), the link gets quaternion variables
tied to the parent by eq. 18b; otherwise (the base, the first joint, fixed joints) it
stays an expression. Positions are always expressions, sums of R(q) p over the chain.
A prismatic joint's offset d enters eq. 18a as R(q_parent) d axis. A mimic joint has no
variables of its own: its (c, s) or d is a linear expression in its leader's.

The product graph then splits into one small block per joint, {q_parent, u}: sequential
SDP stays cheap. The redundant constraints added below are valid for every real posture
and only multiply variables within a block.
"""

from dataclasses import dataclass

import numpy as np

from ..bmi import cross, dot, evaluate
from ..bmi.linearization import assign, variable_indices
from ..errors import InputError
from .quaternion import hamilton_product, rotation_matrix
from .robot_model import Face

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
_CONTACT_FIELD = "robot.contact_faces"


def conjugate(q):
    """q* of a (w, x, y, z) quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=object)


def degree(expressions):
    """Highest degree among polynomials and numbers (numbers have degree 0)."""
    return max((getattr(e, "degree", 0) for e in np.ravel(expressions)), default=0)


def solver_window(lower, upper):
    """Return the joint range the program encodes: [lower, upper] cut to 2 pi at most.

    A wider range (or a continuous joint, lower = upper = None) reaches every rotation
    within any 2 pi of it, so nothing reachable is lost; in exchange the half-angle arc
    is at most a half circle and never holds both u and -u, which would make the sign
    of every quaternion below the joint free and the relaxation's mean sit at zero.
    """
    if lower is None:
        return -np.pi, np.pi
    if upper - lower <= 2.0 * np.pi:
        return lower, upper
    middle = min(max(0.0, lower + np.pi), upper - np.pi)
    return middle - np.pi, middle + np.pi


@dataclass(frozen=True)
class HalfAngleArc:
    """The half-angles theta/2 of a joint range: the arc of half-width h about mid."""

    mid: float
    half_width: float

    @classmethod
    def of_range(cls, lower, upper):
        return cls((lower + upper) / 4.0, (upper - lower) / 4.0)

    def frame(self, u):
        """(r, t): u in the frame whose first axis points at the middle of the arc."""
        cm, sm = np.cos(self.mid), np.sin(self.mid)
        return cm * u[0] + sm * u[1], -sm * u[0] + cm * u[1]

    def angle(self, c, s):
        """Theta of a point (c, s) of the arc: 2 atan2(s, c), taken about the middle."""
        r, t = self.frame((c, s))
        return 2.0 * (self.mid + np.arctan2(t, r))


def add_half_angle_range(program, u, arc):
    """Eq. 19a-19b for u = (c, s) on the arc, plus redundant products of its bounds.

    On the unit circle (19a), r = cos(theta/2 - mid) >= cos h holds exactly on the arc
    (19b): one linear inequality encodes any range of at most a half circle. Its bounding
    box in (r, t), cos h <= r <= 1, |t| <= sin h, is valid too, and the pairwise
    products of those bounds (reformulation-linearisation) tighten the lifted moments.
    """
    program.add_equality_constraint([dot(u, u) - 1.0])  # eq. 19a
    r, t = arc.frame(u)
    cos_h, sin_h = np.cos(arc.half_width), np.sin(arc.half_width)
    program.add_inequality_constraint([r - cos_h])  # eq. 19b
    bounds = [r - cos_h, 1.0 - r, sin_h - t, sin_h + t]
    program.add_inequality_constraint(bounds[1:])
    program.add_inequality_constraint([bounds[i] * bounds[j]
                                       for i in range(4) for j in range(i + 1, 4)])
    return bounds


@dataclass
class RobotVariables:
    """Maximal coordinates of the modelled links, in the robot base frame.

    ``quaternions``/``positions`` map a link to (4,)/(3,) arrays of polynomials (numbers
    for the base), ``half_angles`` a revolute or continuous joint to its (c, s),
    ``displacements`` a prismatic joint to its offset, ``arcs`` a revolute joint to the
    half-angle arc the program encodes and ``limits`` every movable joint to the range
    that a recovered posture must respect.
    """

    robot: object
    limits: dict
    quaternions: dict
    positions: dict
    half_angles: dict
    displacements: dict
    arcs: dict

    def rotation(self, link):
        """R(q_link): the link's orientation in the base frame, quadratic in q."""
        return rotation_matrix(self.quaternions[link])

    def point(self, link, point):
        """Base-frame position of a point given in the link frame (eq. 20a), quadratic."""
        return self.positions[link] + self.rotation(link) @ np.asarray(point, dtype=float)

    def direction(self, link, vector):
        """Base-frame direction of a vector given in the link frame, quadratic."""
        return self.rotation(link) @ np.asarray(vector, dtype=float)


def chain_links(robot, links, field="robot.link"):
    """Return the links on the paths from the base to ``links`` (all when None)."""
    if links is None:
        return set(robot.link_names)
    parent = {joint.child: joint.parent for joint in robot.joints}
    needed = set()
    for link in links:
        if link not in robot.link_names:
            raise InputError(field, f"unknown link {link!r}; links: {robot.link_names}")
        while link not in needed:
            needed.add(link)
            if link == robot.base_link:
                break
            link = parent[link]
    return needed


def add_robot_kinematics(program, robot, limits=None, links=None):
    """Eq. 18a-19b for the joints between the base and ``links`` (default: every link).

    ``limits`` maps movable joints to (lower, upper), as ``robot.joint_limits(overrides)``
    returns; joints off the modelled chains are not in the program at all.
    """
    limits = robot.joint_limits() if limits is None else limits
    needed = chain_links(robot, links)
    rv = RobotVariables(robot, dict(limits), {robot.base_link: _IDENTITY.copy()},
                        {robot.base_link: np.zeros(3)}, {}, {}, {})
    for joint in robot.joints:
        if joint.child in needed:
            _add_joint(program, rv, joint)
    return rv


def _add_joint(program, rv, joint):
    q_parent, p_parent = rv.quaternions[joint.parent], rv.positions[joint.parent]
    r_parent = rotation_matrix(q_parent)
    q_origin = hamilton_product(q_parent, joint.origin_quat)
    position = p_parent + r_parent @ joint.origin_xyz  # eq. 18a
    if joint.type == "fixed":
        rv.quaternions[joint.child], rv.positions[joint.child] = q_origin, position
    elif joint.type == "prismatic":
        rv.quaternions[joint.child] = q_origin
        rv.positions[joint.child] = position + _add_prismatic(program, rv, joint, r_parent)
    else:
        rv.quaternions[joint.child] = _add_revolute(program, rv, joint, q_origin, r_parent)
        rv.positions[joint.child] = position


def _half_angles(program, rv, joint):
    """Return the (c, s) of an actuated revolute joint, made (eq. 19a-19b) on first use."""
    if joint.name not in rv.half_angles:
        lower, upper = solver_window(*rv.limits[joint.name])
        arc = HalfAngleArc.of_range(lower, upper)
        u = program.new_variables(2, f"{joint.name}.u")
        rv.half_angles[joint.name], rv.arcs[joint.name] = u, arc
        add_half_angle_range(program, u, arc)
    return rv.half_angles[joint.name]


def _displacement(program, rv, joint):
    """Return the offset d of an actuated prismatic joint, made on first use."""
    if joint.name not in rv.displacements:
        lower, upper = rv.limits[joint.name]
        (d,) = program.new_variables(1, f"{joint.name}.d")
        rv.displacements[joint.name] = d
        program.add_inequality_constraint([d - lower, upper - d, (d - lower) * (upper - d)])
    return rv.displacements[joint.name]


def _motion(program, rv, joint):
    """(c, s) of a revolute joint or d of a prismatic one, a mimic's linear in its leader's.

    A prismatic mimic's d is m d_leader + o. A revolute mimic with m = +-1 turns by
    +-theta + o, so its half-angle pair is the leader's (c, +-s) rotated by o / 2:
    linear too. Other mimics are no linear map of the leader's variables.
    """
    if joint.mimic is None:
        own = _displacement if joint.type == "prismatic" else _half_angles
        return own(program, rv, joint)
    leader = linear_mimic_leader(rv.robot, joint)
    m, offset = joint.multiplier, joint.offset
    if joint.type == "prismatic":
        return m * _displacement(program, rv, leader) + offset
    c, s = _half_angles(program, rv, leader)
    s = s if m > 0 else -s
    co, so = np.cos(offset / 2.0), np.sin(offset / 2.0)
    return np.array([co * c - so * s, so * c + co * s], dtype=object)


def parent_point_in_child(program, rv, joint, point):
    """Return a point fixed in ``joint``'s parent link in its child link's frame: quadratic.

    With the joint frame O and the axis frame A (Fig. 6), child = O A Rz(theta) A', so
    the point is A Rz(theta)' A' O^-1 v, with cos theta = c^2 - s^2 and sin theta = 2 c s
    of the half-angle pair; a prismatic joint gives O^-1 v - d axis. Only the joint's
    own variables enter, whatever the rest of the chain does.
    """
    rotation = rotation_matrix(joint.origin_quat).astype(float)
    local = rotation.T @ (np.asarray(point, dtype=float) - joint.origin_xyz)
    if joint.type == "fixed":
        return local.astype(object)
    motion = _motion(program, rv, joint)
    if joint.type == "prismatic":
        return local - motion * joint.axis
    c, s = motion
    cos, sin = c * c - s * s, 2.0 * c * s
    axis_frame = rotation_matrix(joint.axis_frame_quat).astype(float)
    w = axis_frame.T @ local
    turned = np.array([cos * w[0] + sin * w[1], -sin * w[0] + cos * w[1], w[2]],
                      dtype=object)
    return axis_frame @ turned


def linear_mimic_leader(robot, joint):
    """Return the leader of a mimic joint that ``_motion`` can model, or raise InputError."""
    leader = next(j for j in robot.joints if j.name == joint.mimic)
    if joint.type == "prismatic" and leader.type == "prismatic":
        return leader
    if "prismatic" not in (joint.type, leader.type) \
            and abs(abs(joint.multiplier) - 1.0) <= 1e-12:
        return leader
    raise InputError("robot.urdf", f"joint {joint.name!r} ({joint.type}) mimics "
                     f"{leader.name!r} ({leader.type}) with multiplier {joint.multiplier:g}: "
                     "only prismatic mimics of prismatic joints and revolute mimics with "
                     "multiplier +-1 are linear in maximal coordinates")


def check_mimics(robot, links):
    """Raise InputError for a mimic joint on the chains to ``links`` that is not linear."""
    needed = chain_links(robot, links)
    for joint in robot.mimic_joints:
        if joint.child in needed:
            linear_mimic_leader(robot, joint)


def _add_revolute(program, rv, joint, q_origin, r_parent):
    u = _motion(program, rv, joint)
    z_axis = joint.axis_frame_quat
    z_theta = np.array([u[0], 0.0, 0.0, u[1]], dtype=object)
    # The child frame is origin * R_a * Rz(theta) * R_a^T (Fig. 6 with a skewed axis).
    q_expr = hamilton_product(hamilton_product(hamilton_product(q_origin, z_axis),
                                               z_theta), conjugate(z_axis))
    if degree(q_origin) == 0:
        return q_expr
    q = program.new_variables(4, f"{joint.child}.q")
    program.add_equality_constraint(q - q_expr)  # eq. 18b
    program.add_equality_constraint([dot(q, q) - 1.0])  # eq. 18c
    # Redundant: the joint axis is the same line seen from parent and child.
    program.add_equality_constraint(rotation_matrix(q) @ joint.axis
                                    - r_parent @ (_rotate(joint.origin_quat, joint.axis)))
    return q


def _add_prismatic(program, rv, joint, r_parent):
    """Return the offset d * (axis in the base frame), bilinear in (axis, d).

    p_child = p_parent + R(q_parent) (p_origin + d axis) and q_child = q_origin: eq. 18
    with a translation instead of the rotation z_theta.
    """
    d = _motion(program, rv, joint)
    axis = r_parent @ _rotate(joint.origin_quat, joint.axis)
    if degree(axis) == 0:
        return axis * d
    world_axis = program.new_variables(3, f"{joint.name}.axis")
    program.add_equality_constraint(world_axis - axis)
    program.add_equality_constraint([dot(world_axis, world_axis) - 1.0])  # redundant
    return world_axis * d


def _rotate(q, vector):
    return rotation_matrix(q).astype(float) @ np.asarray(vector, dtype=float)


def rest_value(lower, upper):
    """Return the value of a joint off the modelled chains: 0, or its nearest limit."""
    return 0.0 if lower is None else min(max(0.0, lower), upper)


def joint_positions(x, robot_vars):
    """{movable joint: value} at the program point x; theta = 2 atan2(s, c) about the arc middle.

    Joints off the modelled chains take ``rest_value``. Values are clipped into their
    limits, which they can only exceed by the solver's tolerance.
    """
    if x is None:
        raise ValueError("the BMI result holds no solution")
    values = {}
    for name, (lower, upper) in robot_vars.limits.items():
        if name in robot_vars.half_angles:
            c, s = evaluate(robot_vars.half_angles[name], x)
            value = robot_vars.arcs[name].angle(c, s)
        elif name in robot_vars.displacements:
            value = float(evaluate([robot_vars.displacements[name]], x)[0])
        else:
            value = rest_value(lower, upper)
        values[name] = value if lower is None else min(max(value, lower), upper)
    return values


def assign_joints(point, robot_vars, joint_values):
    """Set the half-angle pairs and displacements of ``point`` to a posture's values."""
    for name, u in robot_vars.half_angles.items():
        half = joint_values[name] / 2.0
        assign(point, u, [np.cos(half), np.sin(half)])
    for name, d in robot_vars.displacements.items():
        assign(point, [d], [joint_values[name]])
    return variable_indices(*robot_vars.half_angles.values(),
                            list(robot_vars.displacements.values()))


@dataclass
class FaceContact:
    """The finger face of ``link`` touching the object (eq. 20-21).

    ``vertices`` are the face corners in the base frame (eq. 20a, quadratic
    expressions); ``coordinates`` are the contact point's two coordinates in the face
    plane and ``plane_axes`` the two in-plane unit axes in the base frame (variables).
    """

    link: str
    face: Face
    vertices: np.ndarray
    coordinates: np.ndarray
    plane_axes: np.ndarray


def resolve_face(robot, link, face, field=_CONTACT_FIELD):
    """Return a ``Face`` as is, or the named face ("+x", ..., "-z") of the link's box."""
    if isinstance(face, Face):
        return face
    return robot.box_face(link, face, field)


@dataclass(frozen=True)
class FacePolygon:
    """A planar convex face: point = centre + a @ axes is on it iff A a <= b.

    ``corners`` are the vertices' 2-D coordinates a; A a <= b is their convex hull
    (eq. 20b) written in the plane of the face.
    """

    centre: np.ndarray
    axes: np.ndarray
    corners: np.ndarray
    A: np.ndarray
    b: np.ndarray

    def distance(self, a):
        """Euclidean distance in the plane from coordinates ``a`` to the face."""
        if np.all(self.A @ a <= self.b):
            return 0.0
        ends = np.roll(self.corners, -1, axis=0)
        edges = ends - self.corners
        along = np.clip(np.sum((a - self.corners) * edges, axis=1)
                        / np.sum(edges * edges, axis=1), 0.0, 1.0)
        return float(np.min(np.linalg.norm(self.corners + along[:, None] * edges - a,
                                           axis=1)))


def face_polygon(face, field=_CONTACT_FIELD):
    """Return the ``FacePolygon`` of a planar convex face wound about its normal."""
    vertices = np.asarray(face.vertices, dtype=float)
    normal = np.asarray(face.normal, dtype=float)
    centre = vertices.mean(axis=0)
    if len(vertices) < 3 or abs(np.linalg.norm(normal) - 1.0) > 1e-9 \
            or np.max(np.abs((vertices - centre) @ normal)) > 1e-9:
        raise InputError(field, "a face needs 3 or more vertices in one plane and a unit "
                                "normal")
    edges = np.roll(vertices, -1, axis=0) - vertices
    if not np.min(np.cross(edges, np.roll(edges, -1, axis=0)) @ normal) > 0:
        raise InputError(field, "a face must be a convex polygon wound counter-clockwise "
                                "about its normal")
    axes = np.array([edges[0], np.cross(normal, edges[0])]) / np.linalg.norm(edges[0])
    corners = (vertices - centre) @ axes.T
    edges = np.roll(corners, -1, axis=0) - corners
    # Inside when the point is left of every edge: cross(edge, a - corner) >= 0.
    A = np.column_stack([edges[:, 1], -edges[:, 0]])
    return FacePolygon(centre, axes, corners, A, np.sum(A * corners, axis=1))


def add_face_contact(program, robot_vars, link, face, point_expr, normal_expr,
                     name=None):
    """Make the face of ``link`` touch the object at x with object normal c (eq. 20-21).

    Both expressions are in the robot base frame. Eq. 20 asks x to be a convex
    combination of the face vertices in the base frame; written as
    x = p + R(q) centre + a_1 E_1 + a_2 E_2 with E_k = R(q) e_k the base-frame in-plane
    axes and (a_1, a_2) in the face polygon, it needs 8 variables instead of 4 per vertex.
    Eq. 21 is R(q) n + c = 0.
    """
    if link not in robot_vars.positions:
        raise InputError(_CONTACT_FIELD, f"link {link!r} is not in the kinematic program")
    face = resolve_face(robot_vars.robot, link, face)
    polygon = face_polygon(face)
    name = name or f"{link}.face"
    coordinates = program.new_variables(2, f"{name}.a")
    plane_axes = program.new_variables(6, f"{name}.E").reshape(2, 3)
    for k in range(2):
        program.add_equality_constraint(plane_axes[k]
                                        - robot_vars.direction(link, polygon.axes[k]))
    point = robot_vars.point(link, polygon.centre) + coordinates[0] * plane_axes[0] \
        + coordinates[1] * plane_axes[1]
    program.add_equality_constraint(np.asarray(point_expr, dtype=object) - point)  # 20
    program.add_inequality_constraint(polygon.b - polygon.A @ coordinates)  # eq. 20b
    normal = robot_vars.direction(link, face.normal)
    program.add_equality_constraint(normal + np.asarray(normal_expr, dtype=object))  # 21
    # Redundant: the in-plane axes stay orthonormal and span the face normal.
    E1, E2 = plane_axes
    program.add_equality_constraint([dot(E1, E1) - 1.0, dot(E2, E2) - 1.0, dot(E1, E2)])
    program.add_equality_constraint(cross(E1, E2) + np.asarray(normal_expr, dtype=object))
    vertices = np.array([robot_vars.point(link, v) for v in face.vertices], dtype=object)
    return FaceContact(link, face, vertices, coordinates, plane_axes)


class PostureCheck:
    """Forward kinematics through yourdfpy: the independent check of every posture.

    The URDF is loaded once; ``RobotModel.forward_kinematics_yourdfpy`` loads it on every
    call (13 ms, more than an IK solve). A posture passes when every joint is within its
    limits and every point and contact face is where the program put it, to
    ``tolerance`` (metres, and radians for normals).
    """

    def __init__(self, robot, limits=None, tolerance=1e-4):
        self.robot = robot
        self.limits = robot.joint_limits() if limits is None else limits
        self.tolerance = tolerance
        self._urdf = robot.yourdfpy_urdf()
        self._cfg, self._poses = {}, {}

    def poses(self, joint_values, links=None):
        """{link: 4x4 pose in the base frame} computed by yourdfpy."""
        # update_cfg is most of an FK check (0.3 ms for 15 joints): it gets only the joints
        # whose values changed since the last posture, and the poses are kept until then.
        changed = {name: value for name, value in dict(joint_values).items()
                   if self._cfg.get(name) != value}
        if changed:
            self._urdf.update_cfg(changed)
            self._cfg.update(changed)
            self._poses = {}
        for link in links or self.robot.link_names:
            if link not in self._poses:
                self._poses[link] = self._urdf.get_transform(frame_to=link,
                                                             frame_from=self.robot.base_link)
        return {link: self._poses[link].copy() for link in links or self.robot.link_names}

    def failures(self, joint_values, points=(), contacts=()):
        """Return what is wrong with a posture: empty when it passes.

        ``points``: (link, point in the link frame, base-frame target) triples.
        ``contacts``: (link, geometry, base-frame contact point x, object normal c)
        tuples, the geometry a ``Face`` (x on the face, its normal -c: eq. 20-21) or a
        finger geometry of ``finger_contacts`` (its own ``failures``).
        """
        problems = []
        for name, (lower, upper) in self.limits.items():
            value = joint_values[name]
            if not np.isfinite(value) or (lower is not None and not lower <= value <= upper):
                problems.append(f"{name} = {value} is outside [{lower}, {upper}]")
        links = {entry[0] for entry in (*points, *contacts)}
        poses = self.poses(joint_values, sorted(links)) if links else {}
        for link, point, target in points:
            reached = poses[link][:3, :3] @ point + poses[link][:3, 3]
            error = np.linalg.norm(reached - target)
            if not error <= self.tolerance:
                problems.append(f"{link} point is {error:.3g} m from its target")
        for link, geometry, x, c in contacts:
            x, c = np.asarray(x, dtype=float), np.asarray(c, dtype=float)
            if isinstance(geometry, Face):
                problems.extend(face_failures(poses[link], link, geometry, x, c,
                                              self.tolerance))
            else:
                problems.extend(geometry.failures(poses[link], link, x, c, self.tolerance))
        return problems


def face_failures(pose, link, face, x, c, tolerance):
    """Return what is wrong with ``face`` of ``link`` at ``pose`` touching x, normal c."""
    polygon = face_polygon(face)
    local = pose[:3, :3].T @ (x - pose[:3, 3]) - polygon.centre
    miss = np.hypot(polygon.distance(polygon.axes @ local), local @ face.normal)
    problems = []
    if not miss <= tolerance:
        problems.append(f"{link} face misses its contact point by {miss:.3g} m")
    problems.extend(normal_failures(link, "face", pose[:3, :3] @ face.normal, c, tolerance))
    return problems


def normal_failures(link, what, normal, c, tolerance):
    """Return a failure unless the outward ``normal`` (base frame) is -c (eq. 21)."""
    cosine = -normal @ c / (np.linalg.norm(normal) * np.linalg.norm(c))
    angle = np.arccos(np.clip(cosine, -1.0, 1.0))
    if not angle <= tolerance:
        return [f"{link} {what} normal is {angle:.3g} rad from -c"]
    return []
