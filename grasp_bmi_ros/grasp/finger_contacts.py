"""Where a finger touches the object: a face, a sphere or a cylinder's side (eq. 20-21).

Every kind keeps the kinematic constraints bilinear in maximal coordinates:

- a face (of a collision box, or a pad declared in the link frame) is eq. 20-21, the
  paper's finger face, shrunk by ``margin`` like the paper's shrunk facets (eq. 17) so
  that the contact stays off its edges and corners;
- a sphere of radius r about the link point o touches x with object normal c when
  x = p + R(q) o - r c: the normal through the centre, linear in (p, R(q), c);
- a cylinder or capsule (radius r, axis a, half-length h about o) touches x on its side
  when x = p + R(q) o + t A - r c with A = R(q) a, A . c = 0 and |t| <= h (1 - 2 margin).

``ContactSpec`` is one contact as a problem names it (hashable, so problems with equal
contacts share a built program); ``finger_geometry`` resolves it on a ``RobotModel``.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..bmi import dot
from ..errors import InputError
from .geometry import vector
from .kinematics import add_face_contact, face_failures
from .robot_model import FACES, Face

# Fraction of each side (of the axial length for cylinders) kept free at either end.
DEFAULT_MARGIN = 0.1
SPEC_KEYS = ("link", "face", "collision", "pad", "margin")
PAD_KEYS = ("center", "normal", "size", "axis")


@dataclass(frozen=True)
class ContactSpec:
    """One contact's finger geometry as named in ``robot.contact_faces``.

    ``face``: "+x", ..., "-z" of a box; ``collision``: the link's collision element index
    (default: its first box when ``face`` is given, else its first element); ``pad``:
    (center, normal, size, axis or None) of a declared rectangle, link frame;
    ``margin``: in [0, 0.5), the fraction of each side kept off limits at either end.
    """

    link: str
    face: str | None = None
    collision: int | None = None
    pad: tuple | None = None
    margin: float = DEFAULT_MARGIN


def _tuple(value: object, count: int, field: str) -> tuple[float, ...]:
    """Return ``vector`` as a tuple: pads are parts of a hashable ``ContactSpec``."""
    return tuple(vector(value, count, field).tolist())


def _pad(data: object, field: str) -> tuple:
    if not isinstance(data, Mapping) or not {"center", "normal", "size"} <= set(data) \
            or not set(data) <= set(PAD_KEYS):
        raise InputError(field, "must be {center: [x, y, z], normal: [nx, ny, nz], "
                                "size: [w, h]} (optional axis: the direction of w)")
    normal = _tuple(data["normal"], 3, field + ".normal")
    size = _tuple(data["size"], 2, field + ".size")
    if np.linalg.norm(normal) < 1e-9:
        raise InputError(field + ".normal", "must not be zero")
    if min(size) <= 0:
        raise InputError(field + ".size", f"must be positive, got {list(size)}")
    axis = None
    if data.get("axis") is not None:
        axis = _tuple(data["axis"], 3, field + ".axis")
        if np.linalg.norm(np.cross(axis, normal)) < 1e-9 * np.linalg.norm(normal):
            raise InputError(field + ".axis", "must not be parallel to the normal")
    return _tuple(data["center"], 3, field + ".center"), normal, size, axis


def contact_spec(data: object, field: str = "robot.contact_faces") -> ContactSpec:
    """Validate one ``robot.contact_faces`` entry (a mapping) into a ``ContactSpec``."""
    if not isinstance(data, Mapping) or "link" not in data or not set(data) <= set(SPEC_KEYS):
        raise InputError(field, "must be {link: NAME, face: +x|-x|...} with optional "
                                "collision: K, margin: M, or {link: NAME, pad: {...}}")
    link = data["link"]
    if not isinstance(link, str) or not link:
        raise InputError(field + ".link", f"must be a link name, got {link!r}")
    face, collision, pad = data.get("face"), data.get("collision"), data.get("pad")
    if face is not None and face not in FACES:
        raise InputError(field + ".face", f"unknown face {face!r}; faces: {FACES}")
    if collision is not None and (isinstance(collision, bool) or not isinstance(collision, int)
                                  or collision < 0):
        raise InputError(field + ".collision", f"must be an index >= 0, got {collision!r}")
    if pad is not None:
        if face is not None or collision is not None:
            raise InputError(field, "a pad takes neither face nor collision")
        pad = _pad(pad, field + ".pad")
    margin = data.get("margin", DEFAULT_MARGIN)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) \
            or not (math.isfinite(margin) and 0.0 <= margin < 0.5):
        raise InputError(field + ".margin", f"must be a number in [0, 0.5), got {margin!r}")
    return ContactSpec(link, face, collision, pad, float(margin))


@dataclass(frozen=True, eq=False)
class FaceGeometry:
    """A planar convex finger face (link frame) and the margin kept off its edges."""

    face: Face
    margin: float = DEFAULT_MARGIN

    @property
    def admissible(self):
        """Return the face shrunk about its centroid by 1 - 2 margin: where contacts lie."""
        vertices = np.asarray(self.face.vertices, dtype=float)
        centre = vertices.mean(axis=0)
        shrunk = centre + (1.0 - 2.0 * self.margin) * (vertices - centre)
        return Face(vertices=shrunk, normal=self.face.normal)

    def add(self, program, robot_vars, link, point_expr, normal_expr, name):
        """Eq. 20-21 on the admissible face."""
        return add_face_contact(program, robot_vars, link, self.admissible, point_expr,
                                normal_expr, name=name)

    def failures(self, pose, link, x, c, tolerance):
        """Check x on the admissible face and the face normal -c."""
        return face_failures(pose, link, self.admissible, x, c, tolerance)


@dataclass(frozen=True, eq=False)
class SphereGeometry:
    """A sphere of ``radius`` about ``center`` (link frame): a fingertip."""

    center: np.ndarray
    radius: float

    def add(self, program, robot_vars, link, point_expr, normal_expr, name):
        """Pose x = p + R(q) o - r c: on the sphere, the object normal through its centre."""
        normal = np.asarray(normal_expr, dtype=object)
        # eq. 20-21 for a sphere: the point and the normal in one row.
        program.add_equality_constraint(np.asarray(point_expr, dtype=object)
                                        - robot_vars.point(link, self.center)
                                        + self.radius * normal)
        return self

    def failures(self, pose, link, x, c, tolerance):
        """Check x = centre - r c (unit c): on the sphere and on the normal's line."""
        centre = pose[:3, :3] @ self.center + pose[:3, 3]
        miss = np.linalg.norm(x - (centre - self.radius * c / np.linalg.norm(c)))
        if not miss <= tolerance:
            return [f"{link} sphere misses its contact point by {miss:.3g} m"]
        return []


@dataclass(frozen=True, eq=False)
class CylinderGeometry:
    """The side of a cylinder or capsule: ``axis`` unit, ``center`` mid-axis (link frame).

    Contacts lie on the lateral surface within ``half_span`` = (length / 2)(1 - 2 margin)
    of the centre along the axis.
    """

    center: np.ndarray
    axis: np.ndarray
    radius: float
    half_span: float

    def add(self, program, robot_vars, link, point_expr, normal_expr, name):
        """Pose x = p + R(q) o + t A - r c, A = R(q) a, A . c = 0, |t| <= half_span."""
        normal = np.asarray(normal_expr, dtype=object)
        (t,) = program.new_variables(1, f"{name}.t")
        axis = program.new_variables(3, f"{name}.axis")
        program.add_equality_constraint(axis - robot_vars.direction(link, self.axis))
        program.add_equality_constraint([dot(axis, normal)])  # eq. 21 for a side
        h = self.half_span
        # eq. 20b for a side: t on the admissible segment, with its product (valid).
        program.add_inequality_constraint([h - t, h + t, (h - t) * (h + t)])
        program.add_equality_constraint(np.asarray(point_expr, dtype=object)  # eq. 20a
                                        - robot_vars.point(link, self.center) - t * axis
                                        + self.radius * normal)
        # Redundant: A is a unit vector.
        program.add_equality_constraint([dot(axis, axis) - 1.0])
        return self

    def failures(self, pose, link, x, c, tolerance):
        """Check c orthogonal to the axis and x = o + t a - r c with |t| <= half_span."""
        rotation = pose[:3, :3]
        c = c / np.linalg.norm(c)
        axis = rotation @ self.axis
        offset = x - (rotation @ self.center + pose[:3, 3])
        t = offset @ axis
        problems = []
        tilt = abs(np.arcsin(np.clip(axis @ c, -1.0, 1.0)))
        if not tilt <= tolerance:
            problems.append(f"{link} cylinder axis is {tilt:.3g} rad off the object's "
                            "tangent plane")
        miss = np.linalg.norm(offset - t * axis + self.radius * c)
        beyond = max(abs(t) - self.half_span, 0.0)
        if not np.hypot(miss, beyond) <= tolerance:
            problems.append(f"{link} cylinder side misses its contact point by "
                            f"{np.hypot(miss, beyond):.3g} m")
        return problems


def pad_face(center, normal, size, axis=None):
    """Return the rectangle ``size`` = (w, h) about ``center``, normal ``normal``, as a Face.

    w runs along ``axis`` projected into the pad's plane; by default along the link
    frame's x, y or z axis least aligned with the normal (the first of them on a tie).
    """
    normal = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    if axis is None:
        axis = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.asarray(axis, dtype=float) - (np.asarray(axis, dtype=float) @ normal) * normal
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    w, h = np.asarray(size, dtype=float) / 2.0
    # (u, v, normal) is right-handed: these corners run counter-clockwise about it.
    corners = [np.asarray(center) + a * w * u + b * h * v
               for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return Face(vertices=np.array(corners), normal=normal)


def _element(robot, spec, field):
    if spec.collision is not None:
        return robot.collision_element(spec.link, spec.collision, field)
    if spec.face is not None:
        robot.collision_box(spec.link, field)  # raises, naming the link's elements
        return robot.first_box(spec.link, field)
    elements = robot.collision_elements(spec.link, field)
    if not elements:
        raise InputError(field, f"link {spec.link!r} has no collision geometry: declare a "
                                "pad")
    return elements[0]


def finger_geometry(robot, link, spec, field="robot.contact_faces"):
    """Resolve a contact on ``link``: a ``ContactSpec``, a face name or a ``Face``.

    A face name is the face of the link's first box with the default margin.
    """
    if isinstance(spec, Face):
        return FaceGeometry(spec)
    if isinstance(spec, str):
        spec = ContactSpec(link, face=spec)
    if spec.link != link:
        raise InputError(field, f"contact of {spec.link!r} given for link {link!r}")
    if spec.pad is not None:
        robot.collision_elements(link, field)  # raises on an unknown link
        return FaceGeometry(pad_face(*spec.pad), spec.margin)
    element = _element(robot, spec, field)
    where = f"collision {element.index} of link {link!r}"
    if element.type == "box":
        if spec.face is None:
            raise InputError(field, f"{where} is a box: name its face ({', '.join(FACES)})")
        return FaceGeometry(robot.box_face(link, spec.face, field, element.index),
                            spec.margin)
    if spec.face is not None:
        raise InputError(field, f"{where} is a {element.type}, it has no face {spec.face!r}")
    centre = element.origin[:3, 3]
    if element.type == "sphere":
        return SphereGeometry(centre, element.radius)
    if element.type in ("cylinder", "capsule"):
        return CylinderGeometry(centre, element.origin[:3, 2], element.radius,
                                element.length / 2.0 * (1.0 - 2.0 * spec.margin))
    raise InputError(field, f"{where} is a {element.type}: declare a pad {{center, normal, "
                            "size}} on it instead")
