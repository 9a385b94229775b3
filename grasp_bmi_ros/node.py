"""The ``grasp_planner`` ROS 2 node: grasp planning and optimization as services.

The problem of ``grasp-bmi plan`` is read from the node's parameters (the problem schema,
flattened: ``object.radius``, ``friction_coefficient``, ...). ``~/plan`` and ``~/optimize``
(std_srvs/Trigger) start a job on a worker thread and answer at once with its id;
``~/cancel`` stops it before its next SDP. While a job runs, ``~/progress`` and
``~/q1_progress`` report every iteration; when it ends, ``~/result`` carries the result
JSON, ``~/contact_markers`` draws the grasp and, with a robot, ``joint_states`` carries
the posture. This is the only module of the package that imports rclpy.
"""

import copy
import json
import math
import threading
import time
import traceback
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
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from .errors import InputError
from .grasp.geometry import QUATERNION_NORM_TOLERANCE
from .grasp.robot_model import FACES
from .markers import grasp_markers
from .planner import GraspResult, optimize, plan, problem_from_dict
from .planner.schema import CONE_TYPES, MESH_SURFACES, OBJECT_FIELDS, OBJECT_TYPES
from .robots import shipped_robot_path

PACKAGE = "grasp_bmi_ros"
SHIPPED_ROBOT = "irb140_robotiq"
OPTIMIZE_METHODS = ("alternation", "binary-search")
# How long destroy_node waits for a cancelled job to reach its next should_stop poll.
JOIN_SECONDS = 10.0
# Keep every progress message of a fast job: each SDP iteration of a sphere takes ~1 ms.
PROGRESS_DEPTH = 100
_MARKER_TYPES = {"sphere": Marker.SPHERE, "cylinder": Marker.CYLINDER,
                 "arrow": Marker.ARROW, "triangles": Marker.TRIANGLE_LIST}
_STATUS_LEVELS = {"converged": DiagnosticStatus.OK, "error": DiagnosticStatus.ERROR}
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


# name -> (default, descriptor). Ranges and read-only are enforced by rclpy itself;
# everything else about a single value by _check_parameters. Whether the values fit
# together (a polyhedron's hull, one finger face per contact) is the problem schema's
# business, checked when a job is requested.
PARAMETERS = {
    "object.type": ("sphere", _descriptor(f"Object type: {', '.join(OBJECT_TYPES)}.")),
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
    "object.noise": (0.0, _descriptor("Point cloud: sensor noise std dev [m].", 0.0, 1.0)),
    "object.facet_shrink": (0.8, _descriptor("Polyhedron/mesh: each facet's admissible "
                                             "region, shrunk about its centroid.", 0.01, 1.0)),
    "object.position": ([0.0, 0.0, 0.0], _descriptor("Object origin in object.frame_id [m].")),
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
    "cone_edges": (4, _descriptor("Edges of each linearized friction cone.", 3, 32)),
    "epsilon": (0.01, _descriptor("The eps of G G' >= eps I (eq. 8a), for the object "
                                  "scaled to unit size.", 1e-6, 1.0)),
    "seed": (0, _descriptor("Seed of the randomization step of Algorithm 1.", 0, 2**31 - 1)),
    "robot_description": ("", _descriptor(
        "URDF text of the robot whose finger faces make the contacts. Empty: the shipped "
        "IRB140 + Robotiq 3-finger model when robot.contact_links is set, else no robot.")),
    "robot.base_link": ("", _descriptor("Base link of the robot; empty: the URDF's root "
                                        "link.")),
    # Dynamically typed only so that an empty list can be given: rclpy types an empty
    # default as a byte array, `ros2 param set ... "[]"` sends a bool array, and a params
    # file's [] arrives unset. _check_parameters accepts exactly strings or nothing.
    "robot.contact_links": ([], _descriptor("Robot links touching the object, one per "
                                            "contact; empty: contacts only.", dynamic=True)),
    "robot.contact_faces": ([], _descriptor(f"Face ({', '.join(FACES)}) of each contact "
                                            "link's collision box that touches the object.",
                                            dynamic=True)),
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


def _non_empty(value):
    return None if value.strip() else "must not be empty"


def _names(values):
    return None if all(v.strip() for v in values) else "link names must not be empty"


def _faces(values):
    wrong = [v for v in values if v not in FACES]
    return f"unknown faces {wrong}; faces: {', '.join(FACES)}" if wrong else None


CHECKS = {
    "object.type": _choice(OBJECT_TYPES),
    "object.surface": _choice(MESH_SURFACES),
    "object.semi_axes": _positive_triple,
    "object.vertices": _vertices,
    "object.position": _numbers(3),
    "object.orientation": _unit_quaternion,
    "object.frame_id": _non_empty,
    "cone": _choice(CONE_TYPES),
    "robot.contact_links": _names,
    "robot.contact_faces": _faces,
    "optimize.method": _choice(OPTIMIZE_METHODS),
}
_STRING_LISTS = ("robot.contact_links", "robot.contact_faces")


def _string_list(parameter):
    """Return the value of a dynamically typed string-list parameter; None for a wrong type."""
    if parameter.type_ == Parameter.Type.NOT_SET:
        return []
    if parameter.type_ == Parameter.Type.STRING_ARRAY:
        return list(parameter.value)
    is_array = parameter.type_.name.endswith("_ARRAY")
    return [] if is_array and len(parameter.value) == 0 else None


def problem_data(values, shipped_robot):
    """Build the problem schema's plain data from parameter values ({name: value}).

    ``shipped_robot`` is the URDF used when contact links are given without a
    robot_description. Raises InputError, naming parameters, for values that do not fit
    together.
    """
    kind = values["object.type"]
    obj = {"type": kind, "position": list(values["object.position"]),
           "orientation": list(values["object.orientation"]),
           "frame_id": values["object.frame_id"]}
    for key in OBJECT_FIELDS[kind]:
        if f"object.{key}" not in values or (kind in ("mesh", "point_cloud") and
                                             key in ("vertices", "faces", "points")):
            continue  # a mesh or cloud comes from its file here (inline data: topics)
        value = values[f"object.{key}"]
        if key == "vertices":
            value = [list(value[i:i + 3]) for i in range(0, len(value), 3)]
        elif key == "semi_axes":
            value = list(value)
        obj[key] = value
    data = {"object": obj}
    for key in ("contacts", "friction_coefficient", "cone", "cone_edges", "epsilon", "seed"):
        data[key] = values[key]
    links, faces = values["robot.contact_links"], values["robot.contact_faces"]
    description = values["robot_description"]
    if not links:
        if description.strip():
            raise InputError("robot.contact_links", "robot_description is set but no contact "
                             "links are: name one link per contact, or clear "
                             "robot_description to plan contacts only")
        return data
    if len(faces) != len(links):
        raise InputError("robot.contact_faces", f"needs one face per contact link "
                         f"({len(links)}), got {len(faces)}")
    if len(links) != values["contacts"]:
        raise InputError("robot.contact_links", f"needs one link per contact "
                         f"(contacts = {values['contacts']}), got {len(links)}")
    robot = {"urdf": description if description.strip() else str(shipped_robot),
             "contact_faces": [{"link": link, "face": face} for link, face in zip(links, faces)]}
    if values["robot.base_link"]:
        robot["base_link"] = values["robot.base_link"]
    data["robot"] = robot
    return data


def find_shipped_robot():
    """Return (path of the shipped robot URDF, where it was found).

    A ROS installation finds it in the package's share directory through the ament index;
    without one (pip install, source tree) it is the copy installed with the Python package.
    """
    try:
        path = get_package_share_path(PACKAGE, print_warning=False) / "robots" / \
            f"{SHIPPED_ROBOT}.urdf"
        if path.is_file():
            return path, "ament index"
    except (PackageNotFoundError, OSError):  # OSError: AMENT_PREFIX_PATH is not set
        pass
    return shipped_robot_path(SHIPPED_ROBOT), "Python package data"


def _ros_reason(error):
    """``field: reason`` with the schema's robot.urdf called by its parameter's name."""
    field_name = "robot_description" if error.field == "robot.urdf" else error.field
    return f"{field_name}: {error.reason}"


@dataclass(eq=False)
class _Job:
    """One ~/plan or ~/optimize request, from its start to its result."""

    id: int
    kind: str
    problem: object
    options: dict
    stop: threading.Event = field(default_factory=threading.Event)
    start: float = field(default_factory=time.monotonic)
    thread: threading.Thread = None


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
        self._shipped_robot, where = find_shipped_robot()
        self.get_logger().info(f"shipped robot model: {self._shipped_robot} ({where})")

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._result_pub = self.create_publisher(String, "~/result", latched)
        self._marker_pub = self.create_publisher(MarkerArray, "~/contact_markers", latched)
        self._progress_pub = self.create_publisher(DiagnosticStatus, "~/progress",
                                                   PROGRESS_DEPTH)
        self._q1_pub = self.create_publisher(Float64, "~/q1_progress", PROGRESS_DEPTH)
        self._joint_pub = self.create_publisher(JointState, "joint_states", 10)

        # Guards _job and _next_id, shared by the executor and the worker thread.
        self._lock = threading.Lock()
        self._job = None
        self._next_id = 1
        self._posture = None
        rate = self.get_parameter("joint_states_rate").value
        if rate > 0:
            self.create_timer(1.0 / rate, self._republish_posture)

        self.create_service(Trigger, "~/plan", self._on_plan)
        self.create_service(Trigger, "~/optimize", self._on_optimize)
        self.create_service(Trigger, "~/cancel", self._on_cancel)

    def _check_parameters(self, parameters):
        for parameter in parameters:
            value = parameter.value
            if parameter.name in _STRING_LISTS:
                value = _string_list(parameter)
                if value is None:
                    return SetParametersResult(successful=False, reason=(
                        f"{parameter.name}: must be a list of strings, got {parameter.value!r}"))
            check = CHECKS.get(parameter.name)
            reason = check(value) if check else None
            if reason:
                return SetParametersResult(successful=False,
                                           reason=f"{parameter.name}: {reason}")
        return SetParametersResult(successful=True)

    def _on_plan(self, request, response):
        return self._start("plan", response)

    def _on_optimize(self, request, response):
        return self._start("optimize", response)

    def _on_cancel(self, request, response):
        with self._lock:
            job = self._job
            if job is None:
                response.success, response.message = False, "no job is running"
            else:
                job.stop.set()
                response.success, response.message = True, str(job.id)
        return response

    def _start(self, kind, response):
        """Start a job, or say why not; the answer's message is the new job's id."""
        with self._lock:
            if self._job is not None:
                response.success = False
                response.message = (f"busy: job {self._job.id} ({self._job.kind}) is running;"
                                    " wait for its result or call ~/cancel")
                return response
            try:
                problem = self._problem()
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
            job = _Job(self._next_id, kind, problem, {
                "method": self.get_parameter("optimize.method").value,
                "iterations": self.get_parameter("optimize.iterations").value,
            })
            self._next_id += 1
            job.thread = threading.Thread(target=self._run, args=(job,), daemon=True,
                                          name=f"grasp-job-{job.id}")
            self._job = job
            job.thread.start()
        self.get_logger().info(f"job {job.id}: {kind} started ({problem.object.type}, "
                               f"{problem.contacts} contacts)")
        response.success, response.message = True, str(job.id)
        return response

    def _problem(self):
        # Validating here lets the service refuse bad parameters at once. It is cheap,
        # except for a mesh file, which trimesh reads.
        names = list(PARAMETERS)
        values = {p.name: (_string_list(p) if p.name in _STRING_LISTS else p.value)
                  for p in self.get_parameters(names)}
        return problem_from_dict(problem_data(values, self._shipped_robot))

    def _run(self, job):
        """Worker thread: solve, then publish the outcome, whatever happens."""
        def progress(report):
            self._publish_progress(job, report)

        try:
            if job.kind == "plan":
                result = plan(job.problem, progress=progress, should_stop=job.stop.is_set)
            else:
                result = optimize(job.problem, method=job.options["method"],
                                  iterations=job.options["iterations"], progress=progress,
                                  should_stop=job.stop.is_set)
        except InputError as error:
            result = GraspResult(status="error", message=_ros_reason(error),
                                 object=job.problem.object.to_dict())
        # A job must end with a result and leave the node serving, whatever went wrong.
        except Exception as error:
            self.get_logger().error(f"job {job.id} failed:\n{traceback.format_exc()}")
            result = GraspResult(status="error", message=f"{type(error).__name__}: {error}",
                                 object=job.problem.object.to_dict())
        self._finish(job, result)

    def _finish(self, job, result):
        data = {"job_id": job.id, "job": job.kind, **result.to_dict()}
        elapsed = time.monotonic() - job.start
        with self._lock:
            # A node shut down under a running job has nowhere left to publish.
            if self.context.ok():
                self._publish_markers(job.problem, data.get("contacts", []))
                self._posture = data.get("joint_positions")
                self._republish_posture()
                status = DiagnosticStatus(
                    level=_STATUS_LEVELS.get(data["status"], DiagnosticStatus.WARN),
                    name=self.get_fully_qualified_name(), message=data["status"],
                    values=[KeyValue(key="job_id", value=str(job.id)),
                            KeyValue(key="phase", value="done"),
                            KeyValue(key="elapsed_seconds", value=f"{elapsed:.3f}")])
                self._progress_pub.publish(status)
                self._result_pub.publish(String(data=json.dumps(data)))
            # Cleared together with the result, so whoever saw it may start the next job.
            self._job = None
        self.get_logger().info(f"job {job.id}: {data['status']} after {elapsed:.2f} s"
                               + (f": {data['message']}" if data.get("message") else ""))

    def _publish_progress(self, job, report):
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
        if report.lower_bound is not None:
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
            job = self._job
        if job is not None:
            job.stop.set()
            job.thread.join(JOIN_SECONDS)
        super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C or shutdown; exit status 2 for bad initial parameters."""
    rclpy.init(args=args)
    node = None
    try:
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
