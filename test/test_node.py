"""The grasp_planner node in-process, driven over ROS as a user's client would drive it.

The node and a client node share one rclpy Context of their own, on a domain id of their
own, with discovery kept inside this process; one executor spins both in a thread. Tests
named ``test_robot_*`` need plan() to support a robot (issue 3); ``test_optimize_*``
need optimize() (issue 4).
"""

import json
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState, PointCloud2, PointField
from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray
import yaml

from grasp_bmi_ros import node as node_module
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.markers import NAMESPACES
from grasp_bmi_ros.node import GraspPlannerNode, PARAMETERS
from grasp_bmi_ros.planner import synthesis
from grasp_bmi_ros.planner.schema import OBJECT_TYPES, problem_from_dict
from grasp_bmi_ros.robots import shipped_robot_path

CONFIG = os.path.join(os.path.dirname(__file__), "..", "config", "grasp_planner")
# Generous: a 2-core machine may be running other test suites alongside.
TIMEOUT = 60.0
FINGERS = ["finger_1_link_3", "finger_2_link_3", "finger_middle_link_3"]
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# The tolerance a converged result is certified to (G f = 0, cone margins, LP margin).
CERTIFIED_TOLERANCE = 1e-5


class Inbox:
    """Messages of one subscription, with a wait for the first that matches."""

    def __init__(self):
        self.messages = []
        self._condition = threading.Condition()
        self.matched = threading.Event()

    def __call__(self, message):
        with self._condition:
            self.messages.append(message)
            self._condition.notify_all()

    def on_matched(self, info):
        if info.current_count > 0:
            self.matched.set()

    def wait_for(self, predicate, timeout=TIMEOUT):
        deadline = time.monotonic() + timeout
        with self._condition:
            while True:
                for message in self.messages:
                    if predicate(message):
                        return message
                remaining = deadline - time.monotonic()
                assert remaining > 0, "timed out waiting for a message"
                self._condition.wait(remaining)

    def snapshot(self):
        with self._condition:
            return list(self.messages)

    def clear(self):
        with self._condition:
            self.messages.clear()


class Harness:
    """The node under test, and a client node with its services, topics and parameters."""

    def __init__(self, context, overrides):
        self.node = GraspPlannerNode(context=context, parameter_overrides=overrides)
        self.client = Node("grasp_planner_test_client", context=context)
        self.inboxes = {}
        for name, kind, qos in (("result", String, LATCHED),
                                ("contact_markers", MarkerArray, LATCHED),
                                ("progress", DiagnosticStatus, 100),
                                ("q1_progress", Float64, 100)):
            self._subscribe(f"/grasp_planner/{name}", kind, qos, name)
        self._subscribe("/joint_states", JointState, 10, "joint_states")
        self.services = {name: self.client.create_client(Trigger, f"/grasp_planner/{name}")
                         for name in ("plan", "optimize", "cancel")}
        self.set_parameters_client = self.client.create_client(
            SetParameters, "/grasp_planner/set_parameters")
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        for inbox in self.inboxes.values():
            assert inbox.matched.wait(TIMEOUT), "the node's topics were not discovered"

    def _subscribe(self, topic, kind, qos, name):
        inbox = Inbox()
        self.client.create_subscription(
            kind, topic, inbox, qos,
            event_callbacks=SubscriptionEventCallbacks(matched=inbox.on_matched))
        self.inboxes[name] = inbox

    def _call(self, client, request, timeout=TIMEOUT):
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), f"no answer from {client.srv_name} within {timeout} s"
        return future.result()

    def trigger(self, name, timeout=TIMEOUT):
        """Call ~/plan, ~/optimize or ~/cancel; return the Trigger response."""
        return self._call(self.services[name], Trigger.Request(), timeout)

    def start(self, name, timeout=TIMEOUT):
        """Start a job that must be accepted; return its id."""
        response = self.trigger(name, timeout)
        assert response.success, response.message
        return response.message

    def publish(self, topic, message, received):
        """Publish ``message`` on ``topic`` to the node; wait until ``received()``."""
        publisher = self.client.create_publisher(type(message), topic, LATCHED)
        wait_until(lambda: publisher.get_subscription_count() > 0)
        publisher.publish(message)
        wait_until(received)

    def result(self, job_id, timeout=TIMEOUT):
        """Wait for the result of job ``job_id``; return it as a dict."""
        message = self.inboxes["result"].wait_for(
            lambda m: json.loads(m.data)["job_id"] == job_id, timeout)
        return json.loads(message.data)

    def results(self, job_id):
        """Every result received so far for job ``job_id``."""
        return [data for data in (json.loads(m.data) for m in
                                  self.inboxes["result"].snapshot())
                if data["job_id"] == job_id]

    def set_parameters(self, **values):
        """Set parameters (dots spelled as __) through the node's parameter service."""
        return self.send_parameters([Parameter(name.replace("__", "."), value=value)
                                     for name, value in values.items()])

    def send_parameters(self, parameters):
        """Send rclpy Parameters to the node's set_parameters service; return the results."""
        request = SetParameters.Request(parameters=[p.to_parameter_msg() for p in parameters])
        return self._call(self.set_parameters_client, request).results

    def close(self):
        self.executor.shutdown()
        self.thread.join(TIMEOUT)
        self.node.destroy_node()
        self.client.destroy_node()


@pytest.fixture(scope="module")
def context(tmp_path_factory):
    """Give these tests a Context and domain id of their own, discovering nothing outside."""
    with pytest.MonkeyPatch.context() as env:
        # Every rclpy.init writes logs; keep them out of the home directory.
        env.setenv("ROS_LOG_DIR", str(tmp_path_factory.mktemp("ros_log")))
        env.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
        ros_context = Context()
        rclpy.init(context=ros_context, domain_id=10 + os.getpid() % 90)
        yield ros_context
        rclpy.shutdown(context=ros_context)


@pytest.fixture
def harness(request, context):
    """Start a fresh node with the declared defaults, or the overrides a test gives."""
    overrides = [Parameter(name, value=value)
                 for name, value in getattr(request, "param", {}).items()]
    started = Harness(context, overrides)
    yield started
    started.close()


def wait_until(condition, timeout=TIMEOUT):
    """Poll ``condition`` until it holds; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting for a condition"
        time.sleep(0.01)


def overrides(**values):
    """Parametrize ``harness`` with parameter values; dots in names are spelled __."""
    return pytest.mark.parametrize(
        "harness", [{k.replace("__", "."): v for k, v in values.items()}], indirect=True)


def _values(status):
    return {kv.key: kv.value for kv in status.values}


def contact_arrays(result):
    contacts = result["contacts"]
    return ([c["position"] for c in contacts], [c["normal"] for c in contacts],
            [c["force"] for c in contacts])


def independently_verified(result):
    points, normals, forces = contact_arrays(result)
    edges = None
    if result["cone"] == "linearized":
        edges = [c["cone_edges"] for c in result["contacts"]]
    return verify_force_closure(points, normals, forces, result["friction_coefficient"],
                                result["object"]["position"], edges=edges,
                                tol=CERTIFIED_TOLERANCE)


@overrides(object__position=[0.3, -0.2, 0.5], object__frame_id="grasp_test_frame")
def test_plan_on_a_sphere_publishes_a_verified_grasp_and_its_markers(harness):
    job_id = harness.start("plan")
    result = harness.result(job_id)
    assert result["status"] == "converged", result["message"]
    assert result["job"] == "plan"
    assert len(result["contacts"]) == 4
    check = independently_verified(result)
    assert check.ok, check.reasons

    markers = harness.inboxes["contact_markers"].wait_for(lambda m: True).markers
    assert markers[0].action == Marker.DELETEALL
    drawn = {(m.ns, m.id) for m in markers[1:]}
    assert ("object", 0) in drawn
    for namespace in ("contacts", "normals", "cones", "forces"):
        assert {i for ns, i in drawn if ns == namespace} == set(range(4)), namespace
    assert {m.header.frame_id for m in markers[1:]} == {"grasp_test_frame"}
    spheres = [m for m in markers if m.ns == "contacts"]
    for marker, contact in zip(sorted(spheres, key=lambda m: m.id), result["contacts"]):
        position = marker.pose.position
        np.testing.assert_allclose([position.x, position.y, position.z], contact["position"])

    progress = harness.inboxes["progress"].wait_for(
        lambda m: _values(m).get("job_id") == str(job_id) and m.message != "done")
    assert int(_values(progress)["sdp_calls"]) >= 1


@overrides(cone="linearized", cone_edges=4, contacts=4)
def test_plan_with_linearized_cones_draws_pyramids(harness):
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert independently_verified(result).ok
    markers = harness.inboxes["contact_markers"].wait_for(lambda m: True).markers
    cones = [m for m in markers if m.ns == "cones"]
    # Four side triangles per pyramid, three points each.
    assert {len(m.points) for m in cones} == {12}


def test_a_request_while_busy_is_refused_and_the_node_serves_after(harness, monkeypatch):
    gate = threading.Event()
    real_plan = harness.node._planner.plan

    def gated_plan(problem, progress=None, should_stop=None):
        assert gate.wait(TIMEOUT)
        return real_plan(problem, progress, should_stop)

    monkeypatch.setattr(harness.node._planner, "plan", gated_plan)
    job_id = harness.start("plan")
    for service in ("plan", "optimize"):
        refused = harness.trigger(service)
        assert not refused.success
        assert "busy" in refused.message and str(job_id) in refused.message
    gate.set()
    assert harness.result(job_id)["status"] == "converged"
    next_id = harness.start("plan")
    run, number = job_id.rsplit("-", 1)
    assert next_id == f"{run}-{int(number) + 1}"
    assert harness.result(next_id)["status"] == "converged"


def test_the_node_plans_with_its_own_planner_and_solver(harness):
    shared = synthesis._DEFAULT_PLANNER._built
    before = len(shared)
    assert harness.result(harness.start("plan"))["status"] == "converged"
    assert len(harness.node._planner._built) == 1 and len(shared) == before
    # The same problem through cvxpy and SCS is another structure of the node's planner.
    assert all(r.successful for r in harness.set_parameters(solver="SCS"))
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged" and independently_verified(result).ok
    solvers = {built.relaxation.solver for built in harness.node._planner._built.values()}
    assert solvers == {"clarabel-direct", "SCS"} and len(shared) == before


def test_cancel_without_a_job_says_so(harness):
    response = harness.trigger("cancel")
    assert not response.success and "no job" in response.message


def test_a_failing_job_ends_with_a_result_saying_why(harness, monkeypatch):
    def broken_plan(problem, progress=None, should_stop=None):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(harness.node._planner, "plan", broken_plan)
    result = harness.result(harness.start("plan"))
    assert result["status"] == "error"
    assert "solver exploded" in result["message"]
    monkeypatch.undo()
    assert harness.result(harness.start("plan"))["status"] == "converged"


def test_a_request_that_breaks_the_problem_builder_is_answered(harness, monkeypatch):
    def broken_schema(data, base_dir=None):
        raise RuntimeError("schema bug")

    monkeypatch.setattr(node_module, "problem_from_dict", broken_schema)
    response = harness.trigger("plan")
    assert not response.success and "schema bug" in response.message
    monkeypatch.undo()
    assert harness.result(harness.start("plan"))["status"] == "converged"


@pytest.mark.parametrize("name, value, reason", [
    ("object.type", "cube", "must be one of sphere"),
    ("object.radius", -0.1, "out of range"),
    ("object.orientation", [0.0, 0.0, 0.0, 2.0], "unit quaternion"),
    ("object.semi_axes", [0.1, 0.2], "3 finite numbers"),
    ("object.vertices", [0.0] * 13, "multiple of 3"),
    ("cone", "pyramid", "must be one of nonlinear"),
    ("robot.contact_faces", ["+w"], "unknown faces"),
    ("robot.contact_links", [1, 2], "list of strings"),
    ("robot.contact_margins", ["a"], "list of numbers"),
    ("robot.contact_collisions", [0.5], "list of numbers"),
    ("contacts", 1, "out of range"),
    ("contact_model", "rigid", "must be one of point, soft"),
    ("torsional_friction", -0.01, "out of range"),
    ("clearance", -0.001, "out of range"),
    ("obstacles.planes", [0.0, 0.0, 0.0, 0.0, 0.0], "obstacles.planes: must be px py pz"),
    ("obstacles.boxes", [0.1] * 11, "obstacles.boxes: must be sx sy sz"),
    ("obstacles.planes", ["a"], "list of numbers"),
    ("contacts", 2.5, "Wrong parameter type"),
    ("joint_states_rate", 5.0, "read-only"),
    ("solver", "NO_SUCH_SOLVER", "an installed cvxpy solver"),
])
def test_a_bad_parameter_is_rejected_with_a_reason(harness, name, value, reason):
    before = harness.node.get_parameter(name).value
    (result,) = harness.set_parameters(**{name.replace(".", "__"): value})
    assert not result.successful
    assert reason in result.reason
    assert harness.node.get_parameter(name).value == before


def test_empty_lists_of_any_type_clear_the_contact_links(harness):
    assert all(r.successful for r in harness.set_parameters(
        robot__contact_links=FINGERS, robot__contact_faces=["+y"] * 3))
    # What `ros2 param set ... "[]"` sends (an empty bool array) and what rclpy makes of
    # a bare [] (an empty byte array).
    assert all(r.successful for r in harness.send_parameters([
        Parameter("robot.contact_links", Parameter.Type.BOOL_ARRAY, []),
        Parameter("robot.contact_faces", Parameter.Type.BYTE_ARRAY, [])]))
    assert harness.result(harness.start("plan"))["status"] == "converged"


@pytest.mark.parametrize("values, field", [
    ({"robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 2},
     "robot.contact_faces"),
    ({"robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 3},
     "robot.contact_links: needs one link per contact"),
    ({"robot_description": "<robot name='r'/>"}, "robot.contact_links"),
    ({"contacts": 3, "robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 3,
      "robot__contact_margins": [0.1]}, "robot.contact_margins: needs one value"),
    ({"object__type": "polyhedron", "object__vertices": [0.0] * 12}, "object.vertices"),
    ({"contact_model": "soft"}, "torsional_friction: is required"),
    ({"torsional_friction": 0.01}, "torsional_friction: applies to contact_model: soft"),
    ({"clearance": 0.01}, "clearance: needs a robot section"),
    ({"obstacles__planes": [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]}, "obstacles: needs a robot"),
])
def test_parameters_that_do_not_fit_together_are_refused_at_the_request(
        harness, values, field):
    assert all(r.successful for r in harness.set_parameters(**values))
    response = harness.trigger("plan")
    assert not response.success
    assert response.message.startswith("invalid parameters: ") and field in response.message


# config/robot_sphere.yaml: a ball pinched between the side faces of fingers 1 and 2.
@overrides(contacts=3, robot__contact_links=FINGERS, robot__contact_faces=["+z", "-z", "+y"],
           object__type="sphere", object__radius=0.021,
           object__position=[0.7997, 0.0, 0.7119], object__frame_id="base_link")
def test_robot_plan_with_the_shipped_model_publishes_all_15_joints(harness):
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert independently_verified(result).ok
    assert result["robot_source"] == f"shipped model {shipped_robot_path()}"
    movable = load_robot(shipped_robot_path()).movable_joints
    assert len(movable) == 15
    assert set(result["joint_positions"]) == set(movable)
    joints = harness.inboxes["joint_states"].wait_for(lambda m: len(m.name) > 0)
    assert sorted(joints.name) == sorted(movable)
    posture = dict(zip(joints.name, joints.position))
    assert posture == pytest.approx(result["joint_positions"])


def test_contact_collisions_and_margins_reach_the_problem():
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update({"contacts": 3, "robot.contact_links": FINGERS,
                   "robot.contact_faces": ["+y", "", "-y"],
                   "robot.contact_collisions": [-1, 0, 0],
                   "robot.contact_margins": [0.2, 0.0, 0.3]})
    data, _ = node_module.robot_data(values, shipped_robot_path())
    assert data["contact_faces"] == [
        {"link": FINGERS[0], "face": "+y", "margin": 0.2},
        {"link": FINGERS[1], "collision": 0, "margin": 0.0},
        {"link": FINGERS[2], "face": "-y", "collision": 0, "margin": 0.3}]


def test_self_collision_parameters_reach_the_problem():
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update({"contacts": 3, "robot.contact_links": FINGERS,
                   "robot.contact_faces": ["+y"] * 3, "robot.self_collision": False,
                   "robot.allowed_collisions": ["palm", FINGERS[0], "link_1", "link_3"]})
    data, _ = node_module.robot_data(values, shipped_robot_path())
    assert data["self_collision"] is False
    assert data["allowed_collisions"] == [["palm", FINGERS[0]], ["link_1", "link_3"]]
    check = node_module.CHECKS["robot.allowed_collisions"]
    assert check(["palm", "link_1"]) is None and "pairs" in check(["palm"])


def test_touch_parameters_reach_the_problem_and_a_lone_depth_is_refused_there():
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update({"contacts": 3, "robot.contact_links": FINGERS,
                   "robot.contact_faces": ["+y"] * 3})
    data, _ = node_module.robot_data(values, shipped_robot_path())
    assert "touch_links" not in data and "touch_depth" not in data
    values.update({"robot.touch_links": FINGERS[:2], "robot.touch_depth": 0.004})
    data, _ = node_module.robot_data(values, shipped_robot_path())
    assert data["touch_links"] == FINGERS[:2] and data["touch_depth"] == 0.004
    values["robot.touch_links"] = []
    data, _ = node_module.robot_data(values, shipped_robot_path())
    with pytest.raises(InputError) as caught:
        problem_from_dict({"object": {"type": "sphere", "radius": 0.05}, "contacts": 3,
                           "robot": data})
    assert caught.value.field == "robot.touch_depth"
    assert node_module.CHECKS["robot.touch_links"]([" "]) == "link names must not be empty"


def test_contact_model_and_obstacle_parameters_become_the_problem_keys():
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update({"contact_model": "soft", "torsional_friction": 0.008, "clearance": 0.003,
                   "obstacles.planes": [0.0, 0.0, -0.1, 0.0, 0.0, 1.0, 1, 0, 0, -1, 0, 0],
                   "obstacles.boxes": [0.1, 0.2, 0.3, 0.5, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0]})
    data = node_module._Request(values, robot={"urdf": "irb140_robotiq"}).data()
    assert data["contact_model"] == "soft" and data["torsional_friction"] == 0.008
    assert data["clearance"] == 0.003
    assert data["obstacles"] == [
        {"type": "plane", "point": [0.0, 0.0, -0.1], "normal": [0.0, 0.0, 1.0]},
        {"type": "plane", "point": [1, 0, 0], "normal": [-1, 0, 0]},
        {"type": "box", "size": [0.1, 0.2, 0.3], "position": [0.5, 0.0, 0.1],
         "orientation": [0.0, 0.0, 0.0, 1.0]}]
    # The defaults are no keys at all without a robot: point contacts, nothing in the way.
    defaults = {name: default for name, (default, _) in PARAMETERS.items()}
    data = node_module._Request(defaults).data()
    assert data["contact_model"] == "point"
    assert not {"torsional_friction", "obstacles", "clearance"} & set(data)


# config/soft_pinch.yaml through the node: two soft fingers hold a cube, two point ones
# could not.
@overrides(contacts=2, contact_model="soft", torsional_friction=0.01,
           object__type="polyhedron")
def test_soft_contacts_from_the_parameters_pinch_a_cube(harness):
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert result["contact_model"] == "soft" and result["torsional_friction"] == 0.01
    assert all("torsion" in contact for contact in result["contacts"])


@overrides(contacts=3, robot__contact_links=FINGERS, robot__contact_faces=["+y"] * 3,
           robot__contact_collisions=[0, 0, 3])
def test_a_collision_index_the_link_lacks_ends_the_job_naming_the_contact(harness):
    # The robot is loaded by the worker, so the call is accepted and the result says why.
    result = harness.result(harness.start("plan"))
    assert result["status"] == "error"
    assert "robot.contact_faces[2]" in result["message"]


@overrides(contacts=3, robot__contact_links=FINGERS, robot__contact_faces=["+y"] * 3,
           robot_description="<robot name='broken'><link name='a'>")
def test_robot_job_on_a_bad_robot_description_fails_saying_why_and_the_next_works(harness):
    # The URDF is parsed by the worker, not in the service callback: the job is
    # accepted, and its result says why it failed.
    result = harness.result(harness.start("plan"))
    assert result["status"] == "error"
    assert result["message"].startswith("robot_description: ")
    assert result["robot_source"] == "parameter robot_description"
    assert all(r.successful for r in harness.set_parameters(
        robot_description="", robot__contact_links=[], robot__contact_faces=[], contacts=4))
    assert harness.result(harness.start("plan"))["status"] == "converged"


@overrides(contacts=3, cone="linearized", optimize__iterations=4)
def test_optimize_publishes_a_rising_q1_lower_bound(harness):
    result = harness.result(harness.start("optimize"))
    assert result["status"] == "converged", result["message"]
    assert result["job"] == "optimize"
    assert independently_verified(result).ok
    bounds = [m.data for m in harness.inboxes["q1_progress"].snapshot()]
    assert len(bounds) >= 2
    # Each new bound once: several SDPs of an iteration report the same best bound.
    assert all(b > a for a, b in zip(bounds, bounds[1:])), bounds
    reported = [float(_values(m)["lower_bound"]) for m in harness.inboxes["progress"].snapshot()
                if _values(m).get("lower_bound")]
    assert len(reported) > len(bounds)
    assert bounds == pytest.approx(sorted(set(reported)), rel=1e-5)
    assert bounds[-1] > bounds[0]
    assert result["q1_lower_bound"] == pytest.approx(bounds[-1])
    assert result["q1_lower_bound"] <= result["q1"] + 1e-9


@overrides(contacts=3, cone="linearized", optimize__iterations=1000)
def test_optimize_cancel_stops_it_within_an_iteration(harness):
    job_id = harness.start("optimize")
    harness.inboxes["q1_progress"].wait_for(lambda m: True)
    cancelled = harness.trigger("cancel")
    assert cancelled.success and cancelled.message == str(job_id)
    asked = time.monotonic()
    result = harness.result(job_id)
    assert result["status"] == "cancelled"
    # One SDP of this problem takes milliseconds; the margin is for a loaded machine.
    assert time.monotonic() - asked < 10.0
    assert harness.result(harness.start("plan"))["status"] == "converged"


def _flatten(tree, prefix=""):
    """ROS params-file nesting ({object: {type: ...}}) as dotted names."""
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def test_the_shipped_config_holds_the_declared_defaults():
    with open(CONFIG + ".yaml") as stream:
        (section,) = yaml.safe_load(stream).values()
    assert _flatten(section["ros__parameters"]) == {
        name: default for name, (default, _) in PARAMETERS.items()}


def test_the_rviz_config_shows_the_markers_and_the_robot():
    with open(CONFIG + ".rviz") as stream:
        displays = yaml.safe_load(stream)["Visualization Manager"]["Displays"]
    by_class = {display["Class"]: display for display in displays}
    markers = by_class["rviz_default_plugins/MarkerArray"]
    assert markers["Topic"]["Value"] == "/grasp_planner/contact_markers"
    assert markers["Topic"]["Durability Policy"] == "Transient Local"
    assert set(markers["Namespaces"]) == set(NAMESPACES)
    robot = by_class["rviz_default_plugins/RobotModel"]
    assert robot["Description Topic"]["Value"] == "/robot_description"


# -- object topics, robot_description topic -------------------------------------------

def _primitive(kind, dimensions):
    return SolidPrimitive(type=kind, dimensions=dimensions)


def _cloud(points, frame_id="camera"):
    """Return an unorganised float32 PointCloud2 of x, y, z with 4 padding bytes a point."""
    points = np.asarray(points, dtype="<f4")
    padded = np.zeros((len(points), 4), dtype="<f4")
    padded[:, :3] = points
    message = PointCloud2(height=1, width=len(points), point_step=16,
                          row_step=16 * len(points), is_dense=False, is_bigendian=False,
                          fields=[PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32,
                                             count=1) for k, n in enumerate("xyz")])
    message.header.frame_id = frame_id
    message.data = padded.tobytes()
    return message


def _surfaces_merged():
    return "point_cloud" in OBJECT_TYPES


needs_surfaces = pytest.mark.skipif(not _surfaces_merged(), reason=(
    "inline mesh and point_cloud objects come with the surfaces branch's schema"))


def _send_object(harness, topic, message):
    harness.publish(f"/grasp_planner/{topic}", message,
                    lambda: harness.node.object_source == f"topic ~/{topic}")


@overrides(object__position=[0.1, 0.2, 0.3], object__frame_id="table")
@pytest.mark.parametrize("message, kind, fields", [
    (_primitive(SolidPrimitive.SPHERE, [0.04]), "sphere", {"radius": 0.04}),
    (_primitive(SolidPrimitive.CYLINDER, [0.2, 0.03]), "cylinder",
     {"radius": 0.03, "height": 0.2}),
    (_primitive(SolidPrimitive.BOX, [0.06, 0.08, 0.1]), "polyhedron",
     {"vertices": [[x, y, z] for x in (-0.03, 0.03) for y in (-0.04, 0.04)
                   for z in (-0.05, 0.05)]}),
])
def test_a_primitive_on_the_topic_is_the_next_jobs_object_posed_by_the_parameters(
        harness, message, kind, fields):
    _send_object(harness, "object_primitive", message)
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert result["object_source"] == "topic ~/object_primitive"
    obj = result["object"]
    assert obj["type"] == kind and obj["frame_id"] == "table"
    assert obj["position"] == [0.1, 0.2, 0.3]
    for key, value in fields.items():
        np.testing.assert_allclose(sorted(np.atleast_1d(obj[key]).tolist()),
                                   sorted(np.atleast_1d(value).tolist()))
    assert independently_verified(result).ok


def test_a_bad_primitive_is_refused_with_the_reason_and_a_shape_parameter_takes_over(harness):
    _send_object(harness, "object_primitive", _primitive(SolidPrimitive.CONE, [0.1, 0.05]))
    refused = harness.trigger("plan")
    assert not refused.success
    assert "~/object_primitive.type: CONE is not supported" in refused.message
    # The pose parameters place a topic's object; a shape parameter replaces it.
    assert all(r.successful for r in harness.set_parameters(object__position=[0.0, 0.0, 1.0]))
    assert harness.node.object_source == "topic ~/object_primitive"
    assert all(r.successful for r in harness.set_parameters(object__radius=0.07))
    assert harness.node.object_source == "parameters"
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged"
    assert result["object_source"] == "parameters"
    assert result["object"]["radius"] == 0.07


def test_a_cloud_without_z_ends_its_job_in_an_error_and_the_node_serves_on(harness):
    message = _cloud([[0.0, 0.0, 0.0]] * 4)
    message.fields = message.fields[:2]
    _send_object(harness, "object_cloud", message)
    result = harness.result(harness.start("plan"))
    assert result["status"] == "error"
    assert result["message"].startswith("~/object_cloud.fields: has no z field")
    assert result["object_source"] == "topic ~/object_cloud"
    _send_object(harness, "object_primitive", _primitive(SolidPrimitive.SPHERE, [0.05]))
    assert harness.result(harness.start("plan"))["status"] == "converged"


def _box_samples(half, count, center):
    """Points on the surface of an axis-aligned cube: a cloud with flat faces to grasp."""
    rng = np.random.default_rng(0)
    points = rng.uniform(-half, half, size=(count, 3))
    axis = rng.integers(0, 3, size=count)
    points[np.arange(count), axis] = half * rng.choice([-1.0, 1.0], size=count)
    return center + points


@needs_surfaces
def test_a_cloud_on_the_topic_is_grasped_in_its_own_frame(harness):
    centre = np.array([0.4, 0.0, 0.2])
    points = _box_samples(0.04, 3000, centre)
    points[::10] = np.nan  # invalid returns: skipped
    _send_object(harness, "object_cloud", _cloud(points, frame_id="camera_optical"))
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert result["object_source"] == "topic ~/object_cloud"
    obj = result["object"]
    assert obj["type"] == "point_cloud" and obj["frame_id"] == "camera_optical"
    assert obj["position"] == [0.0, 0.0, 0.0] and obj["orientation"] == [0.0, 0.0, 0.0, 1.0]
    assert independently_verified(result).ok
    for contact in result["contacts"]:
        # On a face of the cube: its largest coordinate about the centre is the half side.
        offset = np.abs(np.array(contact["position"]) - centre)
        assert offset.max() == pytest.approx(0.04, abs=2e-3)


@needs_surfaces
def test_a_cloud_is_reconstructed_once_per_message_and_noise(harness, monkeypatch):
    built = []
    build = node_module.problem_from_dict
    monkeypatch.setattr(node_module, "problem_from_dict",
                        lambda data: built.append(data) or build(data))
    cloud = _cloud(_box_samples(0.04, 3000, np.array([0.4, 0.0, 0.2])))
    _send_object(harness, "object_cloud", cloud)
    for _ in range(2):
        assert harness.result(harness.start("plan"))["status"] == "converged"
    assert len(built) == 1
    # The noise is the cloud's too, and setting it keeps the topic the object source.
    assert all(r.successful for r in harness.set_parameters(object__noise=0.0002))
    assert harness.node.object_source == "topic ~/object_cloud"
    assert harness.result(harness.start("plan"))["status"] == "converged"
    assert len(built) == 2 and built[1]["object"]["noise"] == 0.0002
    # A new message, even of the same points, is another measurement.
    received = harness.node._object[1]
    harness.publish("/grasp_planner/object_cloud", cloud,
                    lambda: harness.node._object[1] is not received)
    assert harness.result(harness.start("plan"))["status"] == "converged"
    assert len(built) == 3


@needs_surfaces
@overrides(object__position=[0.0, 0.0, 0.5], object__frame_id="table")
def test_a_mesh_on_the_topic_is_grasped_posed_by_the_parameters(harness):
    corners = [(x, y, z) for x in (-0.04, 0.04) for y in (-0.04, 0.04) for z in (-0.04, 0.04)]
    # The 12 outward triangles of the cube (corner k = 4 x + 2 y + z, each bit 0 or 1).
    triangles = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
                 (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    message = Mesh(vertices=[Point(x=x, y=y, z=z) for x, y, z in corners],
                   triangles=[MeshTriangle(vertex_indices=t) for t in triangles])
    _send_object(harness, "object_mesh", message)
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert result["object_source"] == "topic ~/object_mesh"
    assert result["object"]["type"] == "mesh" and result["object"]["frame_id"] == "table"
    assert independently_verified(result).ok
    for contact in result["contacts"]:
        assert max(abs(np.array(contact["position"]) - [0.0, 0.0, 0.5])) == pytest.approx(
            0.04, abs=1e-3)


@overrides(contacts=3, robot__contact_links=FINGERS, robot__contact_faces=["+z", "-z", "+y"],
           object__type="sphere", object__radius=0.021,
           object__position=[0.7997, 0.0, 0.7119], object__frame_id="base_link")
def test_a_robot_description_on_the_topic_is_the_robot_while_the_parameter_is_empty(harness):
    urdf = shipped_robot_path().read_text()
    harness.publish("/robot_description", String(data=urdf),
                    lambda: harness.node.topic_urdf == urdf)
    result = harness.result(harness.start("plan"))
    assert result["status"] == "converged", result["message"]
    assert result["robot_source"] == "topic robot_description"
    assert independently_verified(result).ok
    # The parameter wins over the topic.
    assert all(r.successful for r in harness.set_parameters(
        robot_description="<robot name='broken'><link name='a'>"))
    result = harness.result(harness.start("plan"))
    assert result["robot_source"] == "parameter robot_description"
    assert result["status"] == "error"


# -- what the service callbacks must not do -------------------------------------------

# What the audits measured: a cancel must not wait for a mesh load or an SDP.
PROMPT = 2.0


def _gated(monkeypatch, owner, name, gate):
    """Make owner.<name> wait for ``gate`` first, deaf to should_stop."""
    real = getattr(owner, name)

    def slow(*args, **kwargs):
        assert gate.wait(TIMEOUT)
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, slow)


@overrides(object__type="mesh", object__mesh_file=os.path.join(
    os.path.dirname(__file__), "..", "config", "meshes", "wedge.stl"))
def test_a_mesh_is_read_by_the_worker_and_a_cancel_during_the_read_is_prompt(
        harness, monkeypatch):
    gate = threading.Event()
    _gated(monkeypatch, node_module, "problem_from_dict", gate)
    asked = time.monotonic()
    job_id = harness.start("plan", timeout=PROMPT)
    cancelled = harness.trigger("cancel", timeout=PROMPT)
    assert cancelled.success and cancelled.message == job_id
    result = harness.result(job_id, timeout=PROMPT)
    assert result["status"] == "cancelled"
    assert time.monotonic() - asked < 2 * PROMPT
    gate.set()
    assert harness.result(harness.start("plan"))["status"] == "converged"
    # The worker of the cancelled job read its mesh after all; its outcome was dropped.
    assert [r["status"] for r in harness.results(job_id)] == ["cancelled"]


def test_a_cancel_during_an_uninterruptible_solve_publishes_cancelled_at_once(
        harness, monkeypatch):
    gate = threading.Event()
    _gated(monkeypatch, harness.node._planner, "plan", gate)
    job_id = harness.start("plan")
    asked = time.monotonic()
    assert harness.trigger("cancel", timeout=PROMPT).success
    result = harness.result(job_id, timeout=PROMPT)
    assert result["status"] == "cancelled" and "dropped" in result["message"]
    assert time.monotonic() - asked < PROMPT
    gate.set()
    next_id = harness.start("plan")
    assert harness.result(next_id)["status"] == "converged"
    assert [r["status"] for r in harness.results(job_id)] == ["cancelled"]


@overrides(contacts=3, optimize__iterations=2)
def test_optimize_with_nonlinear_cones_brackets_the_cones_q1(harness):
    result = harness.result(harness.start("optimize"))
    assert result["status"] == "converged", result["message"]
    assert result["cone"] == "nonlinear"
    assert independently_verified(result).ok
    assert 0 < result["q1_lower_bound"] <= result["q1"] <= result["q1_upper"]


def test_a_job_is_logged_as_started_before_its_end(harness, monkeypatch):
    def instant_error(problem, progress=None, should_stop=None):
        raise InputError("object", "refused at once")

    # The node's log lines as it writes them, in order: stderr's buffering (rcutils') is
    # no part of what is tested.
    log, logger = [], harness.node.get_logger()

    class Recorder:
        def __getattr__(self, level):
            def write(message, *args, **kwargs):
                log.append(message)
                return getattr(logger, level)(message, *args, **kwargs)
            return write

    monkeypatch.setattr(harness.node, "get_logger", lambda: Recorder())
    monkeypatch.setattr(harness.node._planner, "plan", instant_error)
    for _ in range(5):
        job_id = harness.start("plan")
        assert harness.result(job_id)["status"] == "error"
        # The end is logged just after the result is published.
        wait_until(lambda: any(f"job {job_id}: error" in line for line in log))
        lines = [line for line in log if f"job {job_id}:" in line]
        assert "plan started" in lines[0] and "error" in lines[-1], lines


def _rss_bytes():
    with open("/proc/self/statm") as stream:
        return int(stream.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(os.environ.get("GRASP_BMI_SOAK") != "1",
                    reason="run in a process of its own by test_node_soak.py")
def test_soak_hundreds_of_plans_keep_the_memory_bounded(harness):
    """A long-running node: every job's result, and no growth beyond the first jobs'.

    In a process of its own, as a deployed node is: after the rest of the suite the
    heap is so fragmented that RSS says little about the node.
    """
    def run(count):
        for _ in range(count):
            assert harness.result(harness.start("plan"))["status"] == "converged"
            # Measure the node, not this test's inboxes.
            for inbox in harness.inboxes.values():
                inbox.clear()

    run(30)
    before = _rss_bytes()
    run(270)
    growth = _rss_bytes() - before
    # Measured: 2 MB.
    assert growth < 10e6, f"RSS grew by {growth / 1e6:.1f} MB over 270 plans"


def test_markers_that_cannot_be_drawn_do_not_withhold_the_result(harness, monkeypatch):
    def broken_markers(object_spec, contacts, friction_coefficient):
        raise TypeError("no marker for this shape")

    monkeypatch.setattr(node_module, "grasp_markers", broken_markers)
    assert harness.result(harness.start("plan"))["status"] == "converged"
    monkeypatch.undo()
    assert harness.result(harness.start("plan"))["status"] == "converged"


def test_cone_edges_reach_optimize_with_nonlinear_cones():
    # With nonlinear cones cone_edges is the pyramids ~/optimize certifies over.
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update({"cone": "nonlinear", "cone_edges": 6})
    problem = problem_from_dict(node_module._Request(values).data())
    assert problem.cone == "nonlinear" and problem.cone_edges == 6
