"""The ``grasp_planner`` node: grasp planning and optimization as services.

The problem of ``grasp-bmi plan`` is read from the node's parameters (the problem schema,
flattened: ``object.radius``, ``friction_coefficient``, ...); the object may instead come
from the ``~/object_*`` topics (``node_objects``) and the robot from the
``robot_description`` topic. ``~/plan`` and ``~/optimize`` (std_srvs/Trigger) check what
is cheap to check, start a job on a worker thread and answer at once with its id; the
worker builds the problem (a mesh, a cloud, a URDF) and solves it. ``~/cancel`` stops it
at its next should_stop poll or, if none comes within ``CANCEL_GRACE``, publishes the
``cancelled`` result itself and drops the worker's outcome. While a job runs,
``~/progress`` and ``~/q1_progress`` report it; when it ends, ``~/result`` carries the
result JSON, ``~/contact_markers`` draws the grasp and, with a robot, ``joint_states``
carries the posture. This is the only module of the package that imports rclpy.
"""

import copy
import json
import math
import sys
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field

from ament_index_python.packages import get_package_share_path, PackageNotFoundError
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState, PointCloud2
from shape_msgs.msg import Mesh, SolidPrimitive
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from .errors import InputError
from .grasp.geometry import QUATERNION_NORM_TOLERANCE
from .grasp.robot_model import FACES
from .markers import grasp_markers
from .node_objects import CLOUD_TOPIC, CONVERTERS, MESH_TOPIC, PRIMITIVE_TOPIC, TOPIC_TYPES
from .planner import GraspPlanner, GraspResult, optimize, problem_from_dict
from .planner.search import ALGORITHMS
from .planner.schema import (CONE_TYPES, CONTACT_MODELS, DIRECT_SOLVER, MESH_SURFACES,
                             OBJECT_FIELDS, OBJECT_TYPES, solver_name, TOUCH_DEPTH_LIMITS)
from .robots import DEFAULT_ROBOT, shipped_robot_path
from .status import Status

PACKAGE = "grasp_bmi_ros"
OPTIMIZE_METHODS = tuple(ALGORITHMS)
# How long destroy_node waits for a cancelled job to reach its next should_stop poll.
JOIN_SECONDS = 10.0
# How long ~/cancel lets a job reach its next should_stop poll before it publishes the
# cancelled result itself: a mesh being read, a URDF parsed or an SDP outside Algorithm 1
# (which polls between interior-point iterations) can take seconds.
CANCEL_GRACE = 0.5
# The topic robot_state_publisher publishes the URDF on (latched).
DESCRIPTION_TOPIC = "robot_description"
# Keep every progress message of a fast job: each SDP iteration of a sphere takes ~1 ms.
PROGRESS_DEPTH = 100
_MARKER_TYPES = {"sphere": Marker.SPHERE, "cylinder": Marker.CYLINDER,
                 "arrow": Marker.ARROW, "triangles": Marker.TRIANGLE_LIST}
_STATUS_LEVELS = {Status.CONVERGED: DiagnosticStatus.OK, Status.ERROR: DiagnosticStatus.ERROR}
# A 8 cm cube, so that switching object.type to polyhedron alone gives a valid object.
_CUBE = [coordinate for x in (-0.04, 0.04) for y in (-0.04, 0.04) for z in (-0.04, 0.04)
         for coordinate in (x, y, z)]


def _descriptor(description, low=None, high=None, read_only=False, dynamic=False):
    """Return a ParameterDescriptor, with an inclusive range when ``low`` is given."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     dynamic_typing=dynamic)
    if isinstance(low, int) and isinstance(high, int):
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high)]
    elif low is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
    return descriptor


# The shape parameters each object.type reads. Inline meshes and point clouds are too big
# for parameters: they come from the object topics.
PARAMETER_FIELDS = {kind: OBJECT_FIELDS[kind] for kind in
                    ("sphere", "ellipsoid", "cylinder", "polyhedron")}
PARAMETER_FIELDS["mesh"] = ("mesh_file", "surface", "facet_shrink")
PARAMETER_FIELDS["point_cloud"] = ("points_file", "noise", "facet_shrink")
assert set(PARAMETER_FIELDS) <= set(OBJECT_TYPES)


# name -> (default, descriptor). Ranges and read-only are enforced by rclpy itself;
# everything else about a single value by _check_parameters. Whether the values fit
# together (a polyhedron's hull, one finger face per contact) is the problem schema's
# business, checked when a job is requested.
PARAMETERS = {
    "object.type": ("sphere", _descriptor(
        f"Object type: {', '.join(PARAMETER_FIELDS)}. Setting it or a shape parameter makes "
        "the parameters the object source again.")),
    "object.radius": (0.05, _descriptor("Sphere or cylinder radius [m].", 1e-4, 100.0)),
    "object.semi_axes": ([0.06, 0.04, 0.03],
                         _descriptor("Ellipsoid semi-axes along the object's x, y, z [m].")),
    "object.height": (0.2, _descriptor("Cylinder height along the object's z axis [m].",
                                       1e-4, 100.0)),
    "object.vertices": (_CUBE, _descriptor("Polyhedron vertices, x y z of each in turn, "
                                           "in the object frame [m].")),
    "object.mesh_file": ("", _descriptor("Mesh file (any format trimesh reads), grasped on "
                                         "its real surface (object.surface); relative to "
                                         "the working directory.")),
    "object.surface": ("real", _descriptor("Mesh: real (contacts on the mesh itself) or "
                                           "hull (on its convex hull).")),
    "object.points_file": ("", _descriptor("Point cloud file (PLY, PCD, XYZ/CSV, NPY); "
                                           "relative to the working directory.")),
    "object.noise": (0.0, _descriptor("Point cloud: sensor noise std dev [m], of a points_file "
                                      "or of the clouds on ~/object_cloud (a PointCloud2 "
                                      "does not say); setting it keeps the object source.",
                                      0.0, 1.0)),
    "object.facet_shrink": (0.8, _descriptor("Polyhedron/mesh: each facet's admissible "
                                             "region, shrunk about its centroid.", 0.01, 1.0)),
    "object.position": ([0.0, 0.0, 0.0], _descriptor("Object origin in object.frame_id [m]; also "
                                                     "places a mesh or primitive received "
                                                     "on a topic.")),
    "object.orientation": ([0.0, 0.0, 0.0, 1.0],
                           _descriptor("Object orientation in object.frame_id, unit "
                                       "quaternion x y z w.")),
    "object.frame_id": ("world", _descriptor("Frame of the object pose, the contacts and "
                                             "the markers (with a robot: its base link's "
                                             "frame).")),
    "contacts": (4, _descriptor("Number of contacts (with a robot: one per contact link).",
                                2, 20)),
    "friction_coefficient": (0.5, _descriptor("Coulomb friction coefficient mu.", 0.0, 10.0)),
    "cone": ("nonlinear", _descriptor(f"Friction cone model: {', '.join(CONE_TYPES)}.")),
    "cone_edges": (4, _descriptor("Edges of each linearized friction cone; with nonlinear "
                                  "cones, of the pyramids ~/optimize certifies.", 3, 32)),
    "epsilon": (0.01, _descriptor("The eps of G G' >= eps D (eq. 8a), D the most one "
                                  "contact gives (README).", 1e-6, 1.0)),
    "seed": (0, _descriptor("Seed of the randomization step of Algorithm 1.", 0, 2**31 - 1)),
    "contact_model": ("point", _descriptor(
        f"Contact model: {', '.join(CONTACT_MODELS)} (soft also resists a torsion about the "
        "normal, up to torsional_friction times the normal force).")),
    "torsional_friction": (0.0, _descriptor("Soft contacts: gamma [m], N m of torsion per N "
                                            "of normal force; 0.0: not given (point).",
                                            0.0, 1.0)),
    "clearance": (0.0, _descriptor("With a robot: the least distance [m] every link keeps "
                                   "from the object and the obstacles.", 0.0, 1.0)),
    "solver": (DIRECT_SOLVER, _descriptor(
        f"The SDPs' solver: {DIRECT_SOLVER} (Clarabel's own API, the fastest) or a cvxpy "
        "conic solver that is installed (SCS, CLARABEL, MOSEK, ...).")),
    "obstacles.planes": ([], _descriptor(
        "With a robot: planes the links stay above, px py pz nx ny nz of each in turn "
        "(a point on it and its normal, towards the free side) [m].", dynamic=True)),
    "obstacles.boxes": ([], _descriptor(
        "With a robot: boxes the links stay out of, sx sy sz x y z qx qy qz qw of each in "
        "turn (size, centre, orientation) [m].", dynamic=True)),
    "robot_description": ("", _descriptor(
        "URDF text of the robot whose finger faces make the contacts. Empty: the last URDF "
        "received on the robot_description topic, else the shipped IRB140 + Robotiq "
        "3-finger model; used only when robot.contact_links is set.")),
    "robot.base_link": ("", _descriptor("Base link of the robot; empty: the URDF's root "
                                        "link.")),
    # Dynamically typed only so that an empty list can be given: rclpy types an empty
    # default as a byte array, `ros2 param set ... "[]"` sends a bool array, and a params
    # file's [] arrives unset. _check_parameters accepts exactly strings or nothing.
    "robot.contact_links": ([], _descriptor("Robot links touching the object, one per "
                                            "contact; empty: contacts only.", dynamic=True)),
    "robot.contact_faces": ([], _descriptor(f"Face ({', '.join(FACES)}) of each contact "
                                            "link's collision box that touches the object; "
                                            "'' for a sphere, cylinder or capsule.",
                                            dynamic=True)),
    "robot.contact_collisions": ([], _descriptor(
        "Collision element (0-based) of each contact link; -1: the first box for a face, "
        "else the first element; empty: all -1.", dynamic=True)),
    "robot.contact_margins": ([], _descriptor(
        "Fraction of each side of each contact face (of the length of a cylinder) kept "
        "free at either end; empty: 0.1 each.", dynamic=True)),
    "robot.package_paths": ([], _descriptor(
        "Where package:// meshes of the URDF are found first: NAME=FOLDER per package "
        "(relative to the working directory); then AMENT_PREFIX_PATH and ROS_PACKAGE_PATH. "
        "A URDF from robot_description is text: meshes relative to it cannot be found.",
        dynamic=True)),
    "robot.self_collision": (True, _descriptor(
        "Check, and keep apart, the robot's own links: every pair but adjacent ones, those "
        "touching at the zero posture and robot.allowed_collisions.")),
    "robot.allowed_collisions": ([], _descriptor(
        "Link pairs never checked for self-collision, their names two by two "
        "(a1 b1 a2 b2 ...).", dynamic=True)),
    "robot.touch_links": ([], _descriptor(
        "Links that may touch the object, their collision elements at most "
        "robot.touch_depth into it (a distal box overhanging a fingertip sphere); empty: "
        "none.", dynamic=True)),
    "robot.touch_depth": (0.0, _descriptor(
        "How far [m] the collision elements of robot.touch_links may reach into the "
        "object.", *TOUCH_DEPTH_LIMITS)),
    "optimize.method": ("alternation", _descriptor(
        f"~/optimize algorithm: {', '.join(OPTIMIZE_METHODS)}.")),
    "optimize.iterations": (20, _descriptor("~/optimize iterations.", 1, 1000)),
    "joint_states_rate": (1.0, _descriptor(
        "Rate [Hz] at which the last planned posture is republished on joint_states, so "
        "that a robot_state_publisher started later still sees it; 0: once per job.",
        0.0, 100.0, read_only=True)),
}


def _choice(options):
    return lambda value: None if value in options else f"must be one of {', '.join(options)}"


def _numbers(count):
    def check(values):
        if len(values) != count or not all(math.isfinite(v) for v in values):
            return f"must be {count} finite numbers"
        return None
    return check


def _positive_triple(values):
    return _numbers(3)(values) or (None if min(values) > 0 else "must all be positive")


def _vertices(values):
    if len(values) % 3 or len(values) < 12 or not all(math.isfinite(v) for v in values):
        return "must be x y z of at least 4 points: a multiple of 3, at least 12 finite numbers"
    return None


def _unit_quaternion(values):
    reason = _numbers(4)(values)
    if reason:
        return reason
    norm = math.sqrt(sum(v * v for v in values))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        return f"must be a unit quaternion x y z w, got norm {norm:.6g}"
    return None


def _groups(size, what):
    def check(values):
        if len(values) % size or not all(math.isfinite(v) for v in values):
            return f"must be {what} of each in turn: a multiple of {size} finite numbers"
        return None
    return check


def _non_empty(value):
    return None if value.strip() else "must not be empty"


def _names(values):
    return None if all(v.strip() for v in values) else "link names must not be empty"


def _solver(value):
    try:
        solver_name(value)
    except InputError as error:
        return error.reason
    return None


def _faces(values):
    wrong = [v for v in values if v not in FACES + ("",)]
    return f"unknown faces {wrong}; faces: {', '.join(FACES)}" if wrong else None


def _package_entries(values):
    wrong = [v for v in values if not v.partition("=")[0].strip() or "=" not in v]
    return f"entries must be NAME=FOLDER, got {wrong}" if wrong else None


CHECKS = {
    "object.type": _choice(tuple(PARAMETER_FIELDS)),
    "object.surface": _choice(MESH_SURFACES),
    "object.semi_axes": _positive_triple,
    "object.vertices": _vertices,
    "object.position": _numbers(3),
    "object.orientation": _unit_quaternion,
    "object.frame_id": _non_empty,
    "cone": _choice(CONE_TYPES),
    "contact_model": _choice(CONTACT_MODELS),
    "obstacles.planes": _groups(6, "px py pz nx ny nz"),
    "obstacles.boxes": _groups(10, "sx sy sz x y z qx qy qz qw"),
    "robot.contact_links": _names,
    "robot.contact_faces": _faces,
    "robot.package_paths": _package_entries,
    "robot.allowed_collisions": lambda values: _names(values) or (
        None if len(values) % 2 == 0 else "must name links two by two (pairs)"),
    "robot.touch_links": _names,
    "optimize.method": _choice(OPTIMIZE_METHODS),
    "solver": _solver,
}
_STRING_LISTS = ("robot.contact_links", "robot.contact_faces", "robot.package_paths",
                 "robot.allowed_collisions", "robot.touch_links")
_NUMBER_LISTS = {"robot.contact_collisions": (int,), "robot.contact_margins": (int, float),
                 "obstacles.planes": (int, float), "obstacles.boxes": (int, float)}


def _list_value(parameter):
    """Return the value of a parameter, dynamically typed lists read by their kind."""
    if parameter.name in _STRING_LISTS:
        return _string_list(parameter)
    if parameter.name in _NUMBER_LISTS:
        return _number_list(parameter, _NUMBER_LISTS[parameter.name])
    return parameter.value


def _number_list(parameter, types):
    """Return a dynamically typed number-list parameter's values; None for a wrong type."""
    if parameter.type_ == Parameter.Type.NOT_SET:
        return []
    if not parameter.type_.name.endswith("_ARRAY"):
        return None
    values = list(parameter.value)
    ok = all(isinstance(v, types) and not isinstance(v, bool) for v in values)
    return values if ok else None


# Setting one of these makes the parameters the object source again. The pose parameters
# are not among them: they also place a mesh or primitive received on a topic; nor is the
# noise, which the clouds received on ~/object_cloud take too.
SHAPE_PARAMETERS = {"object.type"} | {f"object.{key}" for keys in PARAMETER_FIELDS.values()
                                      for key in keys} - {"object.noise"}


def _string_list(parameter):
    """Return the value of a dynamically typed string-list parameter; None for a wrong type."""
    if parameter.type_ == Parameter.Type.NOT_SET:
        return []
    if parameter.type_ == Parameter.Type.STRING_ARRAY:
        return list(parameter.value)
    is_array = parameter.type_.name.endswith("_ARRAY")
    return [] if is_array and len(parameter.value) == 0 else None


def object_data(values, topic=None, message=None):
    """Return the problem schema's object dict, from the parameters or a topic's message.

    ``values`` are the parameters ({name: value}); ``message`` was received on object
    ``topic`` (None: the parameters are the object source). A cloud brings its own frame;
    a mesh or primitive has no header and takes the pose parameters. Raises InputError
    for a message that cannot be an object.
    """
    pose = {"position": list(values["object.position"]),
            "orientation": list(values["object.orientation"]),
            "frame_id": values["object.frame_id"]}
    if topic == CLOUD_TOPIC:
        return {**pose, **CONVERTERS[topic](message), "noise": values["object.noise"]}
    if topic is not None:
        return {**pose, **CONVERTERS[topic](message)}
    kind = values["object.type"]
    obj = {"type": kind, **pose}
    for key in PARAMETER_FIELDS[kind]:
        value = values[f"object.{key}"]
        if key == "vertices":
            value = [list(value[i:i + 3]) for i in range(0, len(value), 3)]
        elif key == "semi_axes":
            value = list(value)
        obj[key] = value
    return obj


def robot_data(values, shipped_robot, topic_urdf=None):
    """Return (the problem schema's robot dict, where its URDF came from), or (None, None).

    The URDF is the robot_description parameter, else ``topic_urdf`` (the last one on
    the robot_description topic), else ``shipped_robot``. Raises InputError, naming
    parameters, for values that do not fit together.
    """
    links, faces = values["robot.contact_links"], values["robot.contact_faces"]
    description = values["robot_description"]
    if not links:
        if description.strip():
            raise InputError("robot.contact_links", "robot_description is set but no contact "
                             "links are: name one link per contact, or clear "
                             "robot_description to plan contacts only")
        return None, None
    if len(faces) != len(links):
        raise InputError("robot.contact_faces", f"needs one face per contact link "
                         f"({len(links)}), got {len(faces)}")
    if len(links) != values["contacts"]:
        raise InputError("robot.contact_links", f"needs one link per contact "
                         f"(contacts = {values['contacts']}), got {len(links)}")
    if description.strip():
        urdf, source = description, "parameter robot_description"
    elif topic_urdf:
        urdf, source = topic_urdf, f"topic {DESCRIPTION_TOPIC}"
    else:
        urdf, source = str(shipped_robot), f"shipped model {shipped_robot}"
    robot = {"urdf": urdf, "contact_faces": _contact_entries(values, links, faces)}
    if values["robot.base_link"]:
        robot["base_link"] = values["robot.base_link"]
    if values["robot.package_paths"]:
        robot["package_paths"] = list(values["robot.package_paths"])
    allowed = values["robot.allowed_collisions"]
    robot["self_collision"] = values["robot.self_collision"]
    robot["allowed_collisions"] = [allowed[k:k + 2] for k in range(0, len(allowed), 2)]
    # A depth without touch links is the schema's error to report, not dropped here.
    if values["robot.touch_links"] or values["robot.touch_depth"]:
        robot["touch_links"] = list(values["robot.touch_links"])
        robot["touch_depth"] = values["robot.touch_depth"]
    return robot, source


def _contact_entries(values, links, faces):
    """robot.contact_faces entries from the per-contact parameter lists."""
    collisions, margins = values["robot.contact_collisions"], values["robot.contact_margins"]
    for name, given in (("robot.contact_collisions", collisions),
                        ("robot.contact_margins", margins)):
        if given and len(given) != len(links):
            raise InputError(name, f"needs one value per contact link ({len(links)}), got "
                                   f"{len(given)}")
    entries = []
    for k, (link, face) in enumerate(zip(links, faces)):
        entry = {"link": link}
        if face:
            entry["face"] = face
        if collisions and collisions[k] != -1:
            entry["collision"] = collisions[k]
        if margins:
            entry["margin"] = float(margins[k])
        entries.append(entry)
    return entries


def contact_data(values):
    """Return the schema's contact_model and torsional_friction keys; 0.0 is not given."""
    data = {"contact_model": values["contact_model"]}
    if values["torsional_friction"] != 0.0:
        data["torsional_friction"] = values["torsional_friction"]
    return data


def obstacle_data(values, robot):
    """Return the schema's obstacles and clearance keys from the flat parameter lists.

    Without a ``robot`` only those given, so that the schema refuses them by name.
    """
    planes, boxes = values["obstacles.planes"], values["obstacles.boxes"]
    obstacles = [{"type": "plane", "point": list(planes[k:k + 3]),
                  "normal": list(planes[k + 3:k + 6])} for k in range(0, len(planes), 6)]
    obstacles += [{"type": "box", "size": list(boxes[k:k + 3]),
                   "position": list(boxes[k + 3:k + 6]),
                   "orientation": list(boxes[k + 6:k + 10])} for k in range(0, len(boxes), 10)]
    data = {"obstacles": obstacles, "clearance": values["clearance"]}
    return data if robot else {key: value for key, value in data.items() if value}


def find_shipped_robot():
    """Return (path of the shipped robot URDF, where it was found).

    A ROS installation finds it in the package's share directory through the ament index;
    without one (pip install, source tree) it is the copy installed with the Python package.
    """
    try:
        path = get_package_share_path(PACKAGE, print_warning=False) / "robots" / \
            f"{DEFAULT_ROBOT}.urdf"
        if path.is_file():
            return path, "ament index"
    except (PackageNotFoundError, OSError):  # OSError: AMENT_PREFIX_PATH is not set
        pass
    return shipped_robot_path(DEFAULT_ROBOT), "Python package data"


def _ros_reason(error):
    """``field: reason`` with the schema's robot.urdf called by its parameter's name."""
    field_name = "robot_description" if error.field == "robot.urdf" else error.field
    return f"{field_name}: {error.reason}"


_PROBLEM_KEYS = ("contacts", "friction_coefficient", "cone", "cone_edges", "epsilon", "seed",
                 "solver")


@dataclass(frozen=True)
class _Request:
    """What a job is built from, taken when it is requested."""

    values: dict  # parameter name -> value
    robot: dict = None  # the schema's robot dict, its URDF chosen (robot_data)
    robot_source: str = None  # where that URDF came from
    object_topic: str = None  # None: the object comes from the parameters
    object_message: object = None

    def cheap(self):
        """Whether the problem builds quickly enough for the service callback.

        Reading a mesh file, converting a cloud or a mesh message and parsing a URDF can
        each take seconds: the worker does those.
        """
        if self.robot is not None:
            return False
        if self.object_topic is None:
            return self.values["object.type"] not in ("mesh", "point_cloud")
        return self.object_topic == PRIMITIVE_TOPIC

    def key(self):
        """Return what the problem is built from, bar the object message; None: from a file."""
        if self.object_topic is None and self.values["object.type"] in ("mesh", "point_cloud"):
            return None
        return (repr(sorted(self.values.items())), repr(self.robot), self.object_topic)

    def data(self):
        """Return the problem schema's plain data; raise InputError for a bad object message."""
        data = {"object": object_data(self.values, self.object_topic, self.object_message),
                **{key: self.values[key] for key in _PROBLEM_KEYS}}
        data.update(contact_data(self.values))
        if self.robot is not None:
            data["robot"] = self.robot
        data.update(obstacle_data(self.values, self.robot is not None))
        return data


@dataclass(eq=False)
class _Job:
    """One ~/plan or ~/optimize request, from its start to its result."""

    id: str
    kind: str
    request: _Request
    sources: dict  # object_source and, with a robot, robot_source, for the result
    problem: object = None  # built in the service callback when cheap, else by the worker
    stop: threading.Event = field(default_factory=threading.Event)
    start: float = field(default_factory=time.monotonic)
    thread: threading.Thread = None
    done: bool = False  # its result is out (the worker's, or the one ~/cancel published)
    last_bound: float = None  # the last value on ~/q1_progress

    def object_dict(self):
        """Return the object for the result: as built, or, unbuilt, its type if known."""
        if self.problem is not None:
            return self.problem.object.to_dict()
        if self.request.object_topic is None:
            return {"type": self.request.values["object.type"]}
        kind = TOPIC_TYPES.get(self.request.object_topic)
        return {"type": kind} if kind else {}


class GraspPlannerNode(Node):
    """Serves ~/plan, ~/optimize and ~/cancel; one job at a time, on a worker thread."""

    def __init__(self, **kwargs):
        super().__init__("grasp_planner", **kwargs)
        # Registered before declaring, so that overrides from the command line and params
        # files are checked too.
        self.add_on_set_parameters_callback(self._check_parameters)
        for name, (default, descriptor) in PARAMETERS.items():
            # rclpy writes the name and type into a descriptor: give each node its own.
            self.declare_parameter(name, default, copy.deepcopy(descriptor))
        self.add_post_set_parameters_callback(self._parameters_set)
        self._shipped_robot, where = find_shipped_robot()
        self.get_logger().info(f"shipped robot model: {self._shipped_robot} ({where})")

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._result_pub = self.create_publisher(String, "~/result", latched)
        self._marker_pub = self.create_publisher(MarkerArray, "~/contact_markers", latched)
        self._progress_pub = self.create_publisher(DiagnosticStatus, "~/progress",
                                                   PROGRESS_DEPTH)
        self._q1_pub = self.create_publisher(Float64, "~/q1_progress", PROGRESS_DEPTH)
        self._joint_pub = self.create_publisher(JointState, "joint_states", 10)

        # Guards the fields below, shared by the executor, the worker and cancel timers.
        self._lock = threading.Lock()
        self._job = None
        # Job ids are "<run>-<n>": a restarted node never reuses an earlier run's ids, so
        # a client matching ~/result by id cannot take an old run's result for its job.
        self._run_id = uuid.uuid4().hex[:8]
        self._jobs_started = 0
        self._posture = None
        self._object = None  # (topic, last message), or None: the parameters
        self._topic_urdf = None
        self._last_built = None  # (request key, object message, problem): see _build
        self._closing = False
        # The node's own: its jobs keep their built SDPs apart from the CLI's and the API's.
        self._planner = GraspPlanner()
        rate = self.get_parameter("joint_states_rate").value
        if rate > 0:
            self.create_timer(1.0 / rate, self._republish_posture)

        for topic, kind in ((CLOUD_TOPIC, PointCloud2), (MESH_TOPIC, Mesh),
                            (PRIMITIVE_TOPIC, SolidPrimitive)):
            self.create_subscription(kind, topic, self._object_callback(topic), 1)
        self.create_subscription(String, DESCRIPTION_TOPIC, self._on_description, latched)
        self.create_service(Trigger, "~/plan", self._on_plan)
        self.create_service(Trigger, "~/optimize", self._on_optimize)
        self.create_service(Trigger, "~/cancel", self._on_cancel)

    @property
    def object_source(self):
        """Return where the next job's object comes from: ``parameters`` or ``topic <name>``."""
        with self._lock:
            return "parameters" if self._object is None else f"topic {self._object[0]}"

    @property
    def topic_urdf(self):
        """Return the last URDF received on the robot_description topic, or None."""
        with self._lock:
            return self._topic_urdf

    def _check_parameters(self, parameters):
        for parameter in parameters:
            value = parameter.value
            if parameter.name in _STRING_LISTS or parameter.name in _NUMBER_LISTS:
                value = _list_value(parameter)
                kind = "strings" if parameter.name in _STRING_LISTS else "numbers"
                if value is None:
                    return SetParametersResult(successful=False, reason=(
                        f"{parameter.name}: must be a list of {kind}, got {parameter.value!r}"))
            check = CHECKS.get(parameter.name)
            reason = check(value) if check else None
            if reason:
                return SetParametersResult(successful=False,
                                           reason=f"{parameter.name}: {reason}")
        return SetParametersResult(successful=True)

    def _parameters_set(self, parameters):
        names = [p.name for p in parameters if p.name in SHAPE_PARAMETERS]
        if names:
            with self._lock:
                previous, self._object = self._object, None
            if previous is not None:
                self.get_logger().info(f"object source: parameters ({names[0]} was set)")

    def _object_callback(self, topic):
        def store(message):
            # Only kept: the message is read when a job is built, so a bad one is
            # reported to whoever asks for a job and never stops the executor.
            with self._lock:
                previous, self._object = self._object, (topic, message)
            if previous is None or previous[0] != topic:
                self.get_logger().info(f"object source: topic {topic}")
        return store

    def _on_description(self, message):
        with self._lock:
            changed, self._topic_urdf = message.data != self._topic_urdf, message.data
        if changed:
            self.get_logger().info(f"URDF received on topic {DESCRIPTION_TOPIC} "
                                   f"({len(message.data)} characters)")

    def _on_plan(self, request, response):
        return self._start("plan", response)

    def _on_optimize(self, request, response):
        return self._start("optimize", response)

    def _on_cancel(self, request, response):
        with self._lock:
            job = self._job
            if job is None:
                response.success, response.message = False, "no job is running"
                return response
            job.stop.set()
        timer = threading.Timer(CANCEL_GRACE, self._abandon, args=(job,))
        timer.daemon = True
        timer.start()
        response.success, response.message = True, job.id
        return response

    def _abandon(self, job):
        """Publish a job's cancelled result if the worker has not reached a stop poll yet."""
        result = GraspResult(status=Status.CANCELLED, message=(
            f"cancelled on request; the worker did not stop within {CANCEL_GRACE} s (an "
            "uninterruptible SDP or problem build), so its outcome is dropped"),
            object=job.object_dict())
        self._finish(job, result)

    def _start(self, kind, response):
        """Start a job, or say why not; the answer's message is the new job's id."""
        with self._lock:
            if self._job is not None:
                response.success = False
                response.message = (f"busy: job {self._job.id} ({self._job.kind}) is running;"
                                    " wait for its result or call ~/cancel")
                return response
            try:
                request = self._request(kind)
                problem = problem_from_dict(request.data()) if request.cheap() else None
            except InputError as error:
                response.success = False
                response.message = f"invalid parameters: {_ros_reason(error)}"
                return response
            # An exception escaping a callback would stop the executor, and the node with it.
            except Exception as error:
                self.get_logger().error(f"building the problem failed:\n{traceback.format_exc()}")
                response.success = False
                response.message = f"cannot build the problem: {type(error).__name__}: {error}"
                return response
            self._jobs_started += 1
            sources = {"object_source": "parameters" if request.object_topic is None
                       else f"topic {request.object_topic}"}
            if request.robot is not None:
                sources["robot_source"] = request.robot_source
            job = _Job(f"{self._run_id}-{self._jobs_started}", kind, request, sources, problem)
            job.thread = threading.Thread(target=self._run, args=(job,), daemon=True,
                                          name=f"grasp-job-{job.id}")
            self._job = job
            # Logged before the worker starts, so that this line precedes the job's end.
            self.get_logger().info(
                f"job {job.id}: {kind} started ({problem.object.type if problem else 'object'}"
                f" from {sources['object_source']}, {request.values['contacts']} contacts"
                + (f", robot from {sources['robot_source']}" if request.robot else "") + ")")
            job.thread.start()
        response.success, response.message = True, job.id
        return response

    def _request(self, kind):
        """Snapshot what the job is built from; raise InputError for what is cheap to check.

        Called with the lock held.
        """
        values = {p.name: _list_value(p) for p in self.get_parameters(list(PARAMETERS))}
        robot, robot_source = robot_data(values, self._shipped_robot, self._topic_urdf)
        topic, message = self._object or (None, None)
        return _Request(values, robot, robot_source, topic, message)

    def _run(self, job):
        """Worker thread: build the problem if need be, solve, publish the outcome."""
        def progress(report):
            self._publish_progress(job, report)

        def shutting_down():
            return self._closing or not self.context.ok()

        def should_stop():
            return job.stop.is_set() or shutting_down()

        try:
            if job.problem is None:
                job.problem = self._build(job.request)
            if should_stop():
                result = GraspResult(status=Status.CANCELLED, message="cancelled on request",
                                     object=job.object_dict())
            elif job.kind == "plan":
                result = self._planner.plan(job.problem, progress, should_stop)
            else:
                result = optimize(job.problem, method=job.request.values["optimize.method"],
                                  iterations=job.request.values["optimize.iterations"],
                                  progress=progress, should_stop=should_stop,
                                  planner=self._planner)
        except InputError as error:
            result = GraspResult(status=Status.ERROR, message=_ros_reason(error),
                                 object=job.object_dict())
        # A job must end with a result and leave the node serving, whatever went wrong.
        except Exception as error:
            if shutting_down():
                # The node shutting down under the job (Ctrl-C) is no failure of the job.
                result = GraspResult(status=Status.CANCELLED, message="the node shut down",
                                     object=job.object_dict())
            else:
                self.get_logger().error(f"job {job.id} failed:\n{traceback.format_exc()}")
                result = GraspResult(status=Status.ERROR,
                                     message=f"{type(error).__name__}: {error}",
                                     object=job.object_dict())
        if shutting_down() and result.status == Status.CANCELLED:
            result.message = "the node shut down"
        self._finish(job, result)

    def _build(self, request):
        """Return the problem of ``request``: the last one built again for the same request.

        Reconstructing a cloud and parsing a URDF are most of a job on a cloud (0.4 s of
        0.65 s in the two-finger scenario); asked again about the same message, robot and
        parameters, a node need not redo them. Objects read from files are read anew:
        the file may have changed.
        """
        key = request.key()
        with self._lock:
            last = self._last_built
        if key is not None and last is not None and last[0] == key \
                and last[1] is request.object_message:
            return last[2]
        problem = problem_from_dict(request.data())
        if key is not None:
            with self._lock:
                self._last_built = (key, request.object_message, problem)
        return problem

    def _finish(self, job, result):
        """Publish a job's result, unless it is out already (a worker after ~/cancel's)."""
        data = {"job_id": job.id, "job": job.kind, **job.sources, **result.to_dict()}
        elapsed = time.monotonic() - job.start
        with self._lock:
            if job.done:
                return
            job.done = True
            try:
                # A node shut down under a running job has nowhere left to publish.
                if self.context.ok() and not self._closing:
                    self._publish_outcome(job, data, elapsed)
            # Whatever went wrong (markers for a shape they cannot draw, a shutdown in
            # between), the node must not stay busy with a finished job.
            except Exception:
                if self.context.ok():
                    self.get_logger().error(f"job {job.id}: publishing its outcome failed:"
                                            f"\n{traceback.format_exc()}")
            finally:
                # Cleared together with the result, so whoever saw it may start the next job.
                if self._job is job:
                    self._job = None
        line = (f"job {job.id}: {data['status']} after {elapsed:.2f} s"
                + (f": {data['message']}" if data.get("message") else ""))
        if self.context.ok():
            self.get_logger().info(line)
        else:
            # A shut-down context can no longer carry the node's log to /rosout, and
            # Ctrl-C's shutdown finalises rclpy's logging from the signal handler, maybe
            # while this line is logged (the line was lost once under load): stderr alone.
            print(f"[INFO] [{self.get_name()}]: {line}", file=sys.stderr, flush=True)

    def _publish_outcome(self, job, data, elapsed):
        if job.problem is not None:
            self._posture = data.get("joint_positions")
            self._republish_posture()
            try:
                self._publish_markers(job.problem, data.get("contacts", []))
            # Drawing is a courtesy: it must not withhold the result.
            except Exception:
                self.get_logger().error(f"job {job.id}: drawing its markers failed:\n"
                                        f"{traceback.format_exc()}")
        status = DiagnosticStatus(
            level=_STATUS_LEVELS.get(data["status"], DiagnosticStatus.WARN),
            name=self.get_fully_qualified_name(), message=data["status"],
            values=[KeyValue(key="job_id", value=job.id),
                    KeyValue(key="phase", value="done"),
                    KeyValue(key="elapsed_seconds", value=f"{elapsed:.3f}")])
        self._progress_pub.publish(status)
        self._result_pub.publish(String(data=json.dumps(data)))

    def _publish_progress(self, job, report):
        # An abandoned job's worker may still report; a shut-down node cannot publish.
        if job.done or self._closing or not self.context.ok():
            return
        values = {"job_id": job.id, "phase": report.phase, "iteration": report.iteration,
                  "sdp_calls": report.sdp_calls, "rank_residual": report.rank_residual,
                  "lower_bound": report.lower_bound, "q1": report.q1,
                  "elapsed_seconds": report.elapsed_seconds}
        # Not-applicable figures (no lower bound during synthesis, say) are empty strings.
        self._progress_pub.publish(DiagnosticStatus(
            level=DiagnosticStatus.OK, name=self.get_fully_qualified_name(),
            message=report.phase,
            values=[KeyValue(key=k, value="" if v is None else
                             (f"{v:.6g}" if isinstance(v, float) else str(v)))
                    for k, v in values.items()]))
        # Optimisation reports after every SDP, several per iteration, each with the best
        # bound so far: only a new bound is news.
        if report.lower_bound is not None and report.lower_bound != job.last_bound:
            job.last_bound = report.lower_bound
            self._q1_pub.publish(Float64(data=float(report.lower_bound)))

    def _publish_markers(self, problem, contacts):
        frame = problem.object.frame_id
        markers = [Marker(action=Marker.DELETEALL)]
        for shape in grasp_markers(problem.object, contacts, problem.friction_coefficient):
            marker = Marker(ns=shape.namespace, id=shape.id, type=_MARKER_TYPES[shape.kind],
                            action=Marker.ADD, frame_locked=True)
            # A zero stamp asks rviz for the latest transform of the frame.
            marker.header.frame_id = frame
            position, orientation = marker.pose.position, marker.pose.orientation
            position.x, position.y, position.z = (float(v) for v in shape.position)
            orientation.x, orientation.y, orientation.z, orientation.w = (
                float(v) for v in shape.orientation)
            marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in shape.scale)
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = shape.color
            marker.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in shape.points]
            markers.append(marker)
        self._marker_pub.publish(MarkerArray(markers=markers))

    def _republish_posture(self):
        posture = self._posture
        if posture:
            message = JointState(name=list(posture), position=[float(v) for v in
                                                               posture.values()])
            message.header.stamp = self.get_clock().now().to_msg()
            self._joint_pub.publish(message)

    def destroy_node(self):
        """Cancel a running job and wait for it before the node goes."""
        with self._lock:
            job, self._closing = self._job, True
        if job is not None:
            job.stop.set()
            job.thread.join(JOIN_SECONDS)
        super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C or shutdown; exit status 2 for bad initial parameters."""
    node = None
    try:
        # Inside the try: a Ctrl-C while the middleware starts must still shut it down.
        rclpy.init(args=args)
        node = GraspPlannerNode()
        rclpy.spin(node)
    # Overrides from the command line or a params file that the node rejects (a wrong
    # type, say radius:=1 for a double) leave it nothing sensible to serve.
    except ParameterException as error:
        get_logger("grasp_planner").error(f"bad initial parameters: {error}")
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
