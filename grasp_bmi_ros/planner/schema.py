"""The one problem schema, shared by YAML files, node parameters and the Python API.

``problem_from_dict`` takes the plain data of a problem file and returns a validated,
frozen ``Problem``; every bad value raises ``InputError`` naming its field. Nothing is
silently dropped or altered: unknown keys and keys that the object type does not use are
errors too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..bmi.relaxation import DIRECT_SOLVER
from ..errors import InputError, key_field
from ..grasp.collision import collision_elements, contact_elements, parse_obstacles
from ..grasp.finger_contacts import contact_spec, finger_geometry
from ..grasp.geometry import Cylinder, Ellipsoid, Polyhedron, Pose, Sphere
from ..grasp.kinematics import check_mimics
from ..grasp.mesh_paths import package_paths
from ..grasp.robot_model import load_robot
from ..grasp.self_collision import allowed_pairs
from ..robots import DEFAULT_ROBOT

if TYPE_CHECKING:  # names used in annotations only
    from ..grasp.collision import BoxObstacle, PlaneObstacle
    from ..grasp.finger_contacts import ContactSpec
    from ..grasp.robot_model import RobotModel

OBJECT_TYPES = ("sphere", "ellipsoid", "cylinder", "polyhedron", "mesh", "point_cloud")
# The shape fields each object type takes (besides position, orientation, frame_id).
OBJECT_FIELDS = {
    "sphere": ("radius",),
    "ellipsoid": ("semi_axes",),
    "cylinder": ("radius", "height"),
    "polyhedron": ("vertices", "facet_shrink"),
    "mesh": ("mesh_file", "vertices", "faces", "surface", "facet_shrink"),
    "point_cloud": ("points_file", "points", "noise", "facet_shrink"),
}
# Measured objects come from a file or inline data: exactly one of these key sets.
OBJECT_SOURCES = {
    "mesh": (("mesh_file",), ("vertices", "faces")),
    "point_cloud": (("points_file",), ("points",)),
}
OPTIONAL_OBJECT_FIELDS = ("facet_shrink", "surface", "noise")
MESH_SURFACES = ("real", "hull")
POSE_FIELDS = ("position", "orientation", "frame_id")
CONE_TYPES = ("nonlinear", "linearized")
PROBLEM_FIELDS = ("object", "contacts", "friction_coefficient", "cone", "cone_edges",
                  "epsilon", "seed", "wrench_weights", "max_iterations", "attempts", "robot",
                  "contact_model", "torsional_friction", "obstacles", "clearance", "solver")
CONTACT_MODELS = ("point", "soft")
ROBOT_FIELDS = ("urdf", "base_link", "contact_faces", "joint_limits_override", "package_paths")
# Self-collision between the robot's links (grasp.self_collision): on by default.
ROBOT_FIELDS += ("self_collision", "allowed_collisions")
# Links that may touch the object, and how far their collision elements may reach into it
# (grasp.collision): MoveIt's touch_links, for collision boxes that overhang a fingertip.
ROBOT_FIELDS += ("touch_links", "touch_depth")
# touch_depth's range [m]: deeper is no collision check at all.
TOUCH_DEPTH_LIMITS = (0.0, 0.05)
# Inclusive ranges, the same as the node's parameter descriptors. Beyond them a problem
# is a mistake rather than a request: 1e20 contacts would build a BMI of gigabytes, and
# epsilon > 1 asks G G' for more than one contact's most along a principal wrench
# direction (see force_closure.wrench_scale), which few grasps and no pencil have.
LIMITS = {
    "contacts": (2, 20),
    "cone_edges": (3, 32),
    "epsilon": (1e-6, 1.0),
    "seed": (0, 2**31 - 1),
    "max_iterations": (1, 1000),
    "attempts": (1, 100),
}
DEFAULTS = {
    "contacts": 4,
    "friction_coefficient": 0.5,
    "cone": "nonlinear",
    "cone_edges": 4,
    "epsilon": 0.01,
    "seed": 0,
    "max_iterations": 60,
    "attempts": 3,
}


@dataclass(frozen=True)
class ObjectSpec:
    """The object as given (for the result) and as a shape + pose (for the solver)."""

    type: str
    fields: dict
    shape: object  # a grasp.geometry shape, MeshSurface or cloud surface
    pose: Pose
    frame_id: str = "world"

    def to_dict(self) -> dict:
        data = {"type": self.type, **self.fields}
        data["position"] = self.pose.position.tolist()
        data["orientation"] = self.pose.orientation.tolist()
        data["frame_id"] = self.frame_id
        return data


@dataclass(frozen=True)
class RobotSpec:
    """The robot section: which URDF, its base link, one finger contact per contact.

    ``contact_faces`` holds one (link, ``ContactSpec``) pair per contact.

    ``model`` is the loaded URDF and ``limits`` its joint limits after the override, so
    a bad robot is reported when the problem is read, not half-way through a solve.
    """

    urdf: str
    base_link: str
    contact_faces: tuple[tuple[str, ContactSpec], ...]
    joint_limits_override: dict[str, tuple[float, float]]
    model: RobotModel = field(repr=False, compare=False)
    limits: dict[str, tuple[float | None, float | None]] = field(repr=False, compare=False)
    # robot.package_paths: (NAME, folder) pairs where package:// meshes are found first.
    package_paths: tuple[tuple[str, str], ...] = ()
    # Self-collision checked (grasp.self_collision), but not between the sorted link
    # pairs of allowed_collisions.
    self_collision: bool = True
    allowed_collisions: frozenset[tuple[str, str]] = frozenset()
    # Links whose collision elements keep at least -touch_depth from the object, instead
    # of the problem's clearance (grasp.collision).
    touch_links: frozenset[str] = frozenset()
    touch_depth: float = 0.0


@dataclass(frozen=True)
class Problem:
    """A validated grasp problem (see issue 2, section 4, for the file format)."""

    object: ObjectSpec
    contacts: int
    friction_coefficient: float
    cone: str
    cone_edges: int
    epsilon: float
    seed: int
    max_iterations: int
    attempts: int
    wrench_weights: np.ndarray | None = None
    robot: RobotSpec | None = None
    # Soft fingers (contact_model "soft") resist a torsion |tau| <= gamma f_n about the
    # normal; gamma = torsional_friction, in metres (N m per N of normal force).
    contact_model: str = "point"
    torsional_friction: float = 0.0
    # With a robot: obstacles (grasp.collision) and the least distance every link keeps.
    obstacles: tuple[PlaneObstacle | BoxObstacle, ...] = ()
    clearance: float = 0.0
    # The SDPs' solver: DIRECT_SOLVER (Clarabel's own API), or a cvxpy solver's name.
    solver: str = DIRECT_SOLVER


def problem_from_dict(data: dict, base_dir: str | Path | None = None) -> Problem:
    """Validate plain problem data (a parsed YAML mapping) into a ``Problem``."""
    if not isinstance(data, dict):
        raise InputError("problem", f"must be a mapping, got {type(data).__name__}")
    _reject_unknown(data, PROBLEM_FIELDS, "")
    if "object" not in data:
        raise InputError("object", "is required")
    values = {**DEFAULTS, **{k: v for k, v in data.items() if k in DEFAULTS}}
    contacts = _integer(values["contacts"], "contacts")
    mu = _number(values["friction_coefficient"], "friction_coefficient", minimum=0.0)
    cone = values["cone"]
    if cone not in CONE_TYPES:
        raise InputError("cone", f"must be one of {', '.join(CONE_TYPES)}, got {cone!r}")
    # With nonlinear cones, cone_edges is the edges of the pyramids inscribed in them that
    # grasp optimisation certifies (planner.optimization); plan() uses the cones.
    robot = _robot(data["robot"], contacts, base_dir) if "robot" in data else None
    weights = data.get("wrench_weights")
    contact_model, gamma = _contact_model(data)
    if robot is None:
        for key in ("obstacles", "clearance"):
            if key in data:
                raise InputError(key, "needs a robot section: it constrains the robot's links")
    return Problem(
        object=_object(data["object"], base_dir),
        contacts=contacts,
        friction_coefficient=mu,
        cone=cone,
        cone_edges=_integer(values["cone_edges"], "cone_edges"),
        epsilon=_number(values["epsilon"], "epsilon", *LIMITS["epsilon"]),
        seed=_integer(values["seed"], "seed"),
        max_iterations=_integer(values["max_iterations"], "max_iterations"),
        attempts=_integer(values["attempts"], "attempts"),
        wrench_weights=None if weights is None else _weights(weights),
        robot=robot,
        contact_model=contact_model,
        torsional_friction=gamma,
        obstacles=parse_obstacles(data.get("obstacles", [])),
        clearance=_number(data.get("clearance", 0.0), "clearance", minimum=0.0),
        solver=solver_name(data.get("solver", DIRECT_SOLVER)),
    )


def solver_name(value: str) -> str:
    """Return the ``solver`` setting: DIRECT_SOLVER, or a cvxpy solver's name in capitals.

    cvxpy (0.7 s to import) is imported only to check a name other than the default.
    """
    if value == DIRECT_SOLVER:
        return value
    if not isinstance(value, str):
        raise InputError("solver", f"must be a string, got {value!r}")
    from ..bmi.cvxpy_relaxation import sdp_solvers
    installed = sdp_solvers()
    if value.upper() not in installed:
        raise InputError("solver", f"must be {DIRECT_SOLVER} or an installed cvxpy solver "
                                   f"that takes SDPs ({', '.join(installed)}), got {value!r}")
    return value.upper()


def _contact_model(data):
    """Return (contact model, gamma): gamma > 0 is required with soft, refused with point."""
    model = data.get("contact_model", "point")
    if model not in CONTACT_MODELS:
        raise InputError("contact_model",
                         f"must be one of {', '.join(CONTACT_MODELS)}, got {model!r}")
    if model == "point":
        if "torsional_friction" in data:
            raise InputError("torsional_friction", "applies to contact_model: soft only")
        return model, 0.0
    if "torsional_friction" not in data:
        raise InputError("torsional_friction", "is required with contact_model: soft "
                                               "(metres: N m of torsion per N of normal force)")
    gamma = _number(data["torsional_friction"], "torsional_friction", 0.0, 1.0)
    if gamma == 0:
        raise InputError("torsional_friction", "must be greater than 0 with contact_model: "
                                               "soft (use contact_model: point for none)")
    return model, gamma


def _object(data, base_dir):
    if not isinstance(data, dict):
        raise InputError("object", "must be a mapping")
    kind = data.get("type")
    if kind not in OBJECT_TYPES:
        raise InputError("object.type", f"must be one of {', '.join(OBJECT_TYPES)}, got {kind!r}")
    allowed = ("type",) + OBJECT_FIELDS[kind] + POSE_FIELDS
    for key in data:
        if key not in allowed:
            reason = (f"is not used by type {kind}" if _is_object_field(key)
                      else "unknown key")
            raise InputError(f"object.{key_field(key)}", reason)
    fields = {k: data[k] for k in OBJECT_FIELDS[kind] if k in data}
    if kind in OBJECT_SOURCES:
        _require_one_source(kind, fields)
    else:
        for key in OBJECT_FIELDS[kind]:
            if key not in fields and key not in OPTIONAL_OBJECT_FIELDS:
                raise InputError(f"object.{key}", f"is required for type {kind}")
    if kind == "mesh":
        fields.setdefault("surface", "real")
    shape = _shape(kind, fields, base_dir)
    if kind in ("polyhedron", "mesh", "point_cloud"):
        fields.setdefault("facet_shrink", shape.facet_shrink)
    pose = Pose(data.get("position", [0.0, 0.0, 0.0]), data.get("orientation", [0, 0, 0, 1]))
    frame_id = data.get("frame_id", "world")
    if not isinstance(frame_id, str) or not frame_id:
        raise InputError("object.frame_id", "must be a non-empty string")
    return ObjectSpec(kind, _plain(fields), shape, pose, frame_id)


def _shape(kind, fields, base_dir):
    if kind == "sphere":
        return Sphere(fields["radius"])
    if kind == "ellipsoid":
        return Ellipsoid(fields["semi_axes"])
    if kind == "cylinder":
        return Cylinder(fields["radius"], fields["height"])
    shrink = fields.get("facet_shrink", 0.8)
    if kind == "polyhedron":
        return Polyhedron(fields["vertices"], shrink)
    if kind == "point_cloud":
        from ..grasp.point_cloud import load_point_cloud, point_cloud_surface

        noise = fields.get("noise")
        if "points" in fields:
            return point_cloud_surface(fields["points"], noise, shrink, "object.points")
        return load_point_cloud(_file(fields, "points_file", base_dir), noise, shrink)
    from ..grasp.mesh_surface import load_mesh_hull, load_mesh_surface, mesh_surface

    surface = fields["surface"]
    if surface not in MESH_SURFACES:
        raise InputError("object.surface", f"must be one of {', '.join(MESH_SURFACES)}, "
                         f"got {surface!r}")
    if "vertices" in fields:
        if surface == "hull":
            return Polyhedron(fields["vertices"], shrink)
        return mesh_surface(fields["vertices"], fields["faces"], shrink, "object.vertices")
    path = _file(fields, "mesh_file", base_dir)
    return load_mesh_hull(path, shrink) if surface == "hull" else load_mesh_surface(path, shrink)


def _file(fields, key, base_dir):
    path = fields[key]
    if not isinstance(path, str) or not path:
        raise InputError(f"object.{key}", "must be a file path")
    resolved = Path(path) if base_dir is None else Path(base_dir) / path
    if resolved.is_dir():
        raise InputError(f"object.{key}", f"{resolved} is a directory, not a file")
    return resolved


def _require_one_source(kind, fields):
    """Require a mesh or cloud from one file or its inline data, not both or neither."""
    given = [keys for keys in OBJECT_SOURCES[kind] if any(k in fields for k in keys)]
    options = " or ".join("+".join(keys) for keys in OBJECT_SOURCES[kind])
    if len(given) != 1:
        field = f"object.{OBJECT_SOURCES[kind][0][0]}"
        raise InputError(field, f"type {kind} needs exactly one of {options}")
    for key in given[0]:
        if key not in fields:
            raise InputError(f"object.{key}", f"is required with object.{given[0][0]}")


def _robot(data, contacts, base_dir):
    if not isinstance(data, dict):
        raise InputError("robot", "must be a mapping")
    _reject_unknown(data, ROBOT_FIELDS, "robot.")
    urdf = data.get("urdf", DEFAULT_ROBOT)
    if not isinstance(urdf, str) or not urdf.strip():
        raise InputError("robot.urdf", "must be a path, a shipped robot name or URDF text")
    if base_dir is not None and not urdf.lstrip().startswith("<") and \
            (Path(base_dir) / urdf).exists():
        urdf = str(Path(base_dir) / urdf)
    faces = data.get("contact_faces")
    if not isinstance(faces, list) or len(faces) != contacts:
        raise InputError("robot.contact_faces", f"must list one face per contact ({contacts})")
    parsed = []
    for k, face in enumerate(faces):
        spec = contact_spec(face, f"robot.contact_faces[{k}]")
        parsed.append((spec.link, spec))
    override = data.get("joint_limits_override", {})
    if not isinstance(override, dict):
        raise InputError("robot.joint_limits_override", "must map joint names to [lower, upper]")
    # robot.package_paths (grasp.mesh_paths): relative folders are the problem file's.
    packages = package_paths(data.get("package_paths", {}), base_dir)
    model = load_robot(urdf, data.get("base_link"), packages)
    for k, (link, spec) in enumerate(parsed):
        finger_geometry(model, link, spec, field=f"robot.contact_faces[{k}]")
    check_mimics(model, [link for link, _ in parsed])
    limits = model.joint_limits(override)
    # Every grasp posture is collision-checked: each collision mesh is found and loaded
    # (once per file version) now, so that a bad one is reported when the problem is read.
    elements = collision_elements(model)
    self_collision = data.get("self_collision", True)
    if not isinstance(self_collision, bool):
        raise InputError("robot.self_collision", f"must be true or false, got {self_collision!r}")
    allowed = allowed_pairs(data.get("allowed_collisions", []), model.link_names)
    touch_links, touch_depth = _touch(data, model, elements, parsed)
    return RobotSpec(urdf, model.base_link, tuple(parsed), dict(override), model, limits,
                     tuple(sorted((name, str(path)) for name, path in packages.items())),
                     self_collision, allowed, touch_links, touch_depth)


def _touch(data, model, elements, contact_faces):
    """Validate robot.touch_links and touch_depth.

    A touch link has a collision element that carries no contact (``contact_elements``:
    those touch already), and is named once.
    """
    links = data.get("touch_links", [])
    if not isinstance(links, (list, tuple)):
        raise InputError("robot.touch_links", f"must be a list of link names, got {links!r}")
    contact = {index for link, spec in contact_faces
               for index in contact_elements(elements, link, spec)} if links else set()
    for k, name in enumerate(links):
        where = f"robot.touch_links[{k}]"
        if not isinstance(name, str):
            raise InputError(where, f"must be a link name (a string), got {name!r}")
        if name not in model.link_names:
            raise InputError(where, f"unknown link {name!r}; links: {list(model.link_names)}")
        if not model.collision_elements(name):
            raise InputError(where, f"link {name!r} has no collision element to touch with")
        if all(index in contact for index, e in enumerate(elements) if e.link == name):
            raise InputError(where, f"link {name!r} touches with its contact's element "
                                    "already, and has no other")
        if name in links[:k]:
            raise InputError(where, f"names {name!r} twice")
    # + 0.0: -0.0 is 0.0, and is echoed so.
    depth = _number(data.get("touch_depth", 0.0), "robot.touch_depth", *TOUCH_DEPTH_LIMITS) + 0.0
    if depth and not links:
        raise InputError("robot.touch_depth", "applies to robot.touch_links, which is empty")
    return frozenset(links), depth


def _is_object_field(key):
    return any(key in names for names in OBJECT_FIELDS.values())


def _reject_unknown(data, allowed, prefix):
    for key in data:
        if key not in allowed:
            raise InputError(f"{prefix}{key_field(key)}", "unknown key")


def _integer(value, name):
    """Return ``value`` if it is an integer in LIMITS[name]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(name, f"must be an integer, got {value!r}")
    low, high = LIMITS[name]
    if not low <= value <= high:
        raise InputError(name, f"must be in [{low}, {high}], got {value}")
    return int(value)


def _number(value, name, minimum, maximum=math.inf):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InputError(name, f"must be a number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and minimum <= value <= maximum):
        bound = f"at least {minimum:g}" if maximum == math.inf \
            else f"in [{minimum:g}, {maximum:g}]"
        raise InputError(name, f"must be a finite number {bound}, got {value}")
    return value


def _weights(value):
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError("wrench_weights", "must be 6 numbers (a diagonal) or a 6x6 matrix")
    if array.shape == (6,):
        array = np.diag(array)
    if array.shape != (6, 6) or not np.all(np.isfinite(array)):
        raise InputError("wrench_weights", "must be 6 finite numbers or a 6x6 matrix")
    if not np.allclose(array, array.T) or np.linalg.eigvalsh(array)[0] <= 0:
        raise InputError("wrench_weights", "must be symmetric positive definite")
    return array


def _plain(fields):
    """Numpy-free copy of the shape fields, for JSON."""
    return {k: (np.asarray(v).tolist() if isinstance(v, (list, tuple, np.ndarray)) else v)
            for k, v in fields.items()}
