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
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray
import yaml

from grasp_bmi_ros import node as node_module
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.markers import NAMESPACES
from grasp_bmi_ros.node import GraspPlannerNode, PARAMETERS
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

    def _call(self, client, request):
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(TIMEOUT), f"no answer from {client.srv_name}"
        return future.result()

    def trigger(self, name):
        """Call ~/plan, ~/optimize or ~/cancel; return the Trigger response."""
        return self._call(self.services[name], Trigger.Request())

    def start(self, name):
        """Start a job that must be accepted; return its id."""
        response = self.trigger(name)
        assert response.success, response.message
        return int(response.message)

    def result(self, job_id):
        """Wait for the result of job ``job_id``; return it as a dict."""
        message = self.inboxes["result"].wait_for(
            lambda m: json.loads(m.data)["job_id"] == job_id)
        return json.loads(message.data)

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
    real_plan = node_module.plan

    def gated_plan(problem, progress=None, should_stop=None):
        assert gate.wait(TIMEOUT)
        return real_plan(problem, progress, should_stop)

    monkeypatch.setattr(node_module, "plan", gated_plan)
    job_id = harness.start("plan")
    for service in ("plan", "optimize"):
        refused = harness.trigger(service)
        assert not refused.success
        assert "busy" in refused.message and str(job_id) in refused.message
    gate.set()
    assert harness.result(job_id)["status"] == "converged"
    next_id = harness.start("plan")
    assert next_id == job_id + 1
    assert harness.result(next_id)["status"] == "converged"


def test_cancel_without_a_job_says_so(harness):
    response = harness.trigger("cancel")
    assert not response.success and "no job" in response.message


def test_a_failing_job_ends_with_a_result_saying_why(harness, monkeypatch):
    def broken_plan(problem, progress=None, should_stop=None):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(node_module, "plan", broken_plan)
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
    ("contacts", 2.5, "Wrong parameter type"),
    ("joint_states_rate", 5.0, "read-only"),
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
    ({"object__type": "mesh"}, "object.mesh_file"),
    ({"robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 2},
     "robot.contact_faces"),
    ({"robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 3},
     "robot.contact_links: needs one link per contact"),
    ({"robot_description": "<robot name='r'/>"}, "robot.contact_links"),
    ({"contacts": 3, "robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 3,
      "robot__contact_margins": [0.1]}, "robot.contact_margins: needs one value"),
    ({"contacts": 3, "robot__contact_links": FINGERS, "robot__contact_faces": ["+y"] * 3,
      "robot__contact_collisions": [0, 0, 3]}, "robot.contact_faces[2]"),
    ({"object__type": "polyhedron", "object__vertices": [0.0] * 12}, "object.vertices"),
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
    data = node_module.problem_data(values, shipped_robot_path())
    assert data["robot"]["contact_faces"] == [
        {"link": FINGERS[0], "face": "+y", "margin": 0.2},
        {"link": FINGERS[1], "collision": 0, "margin": 0.0},
        {"link": FINGERS[2], "face": "-y", "collision": 0, "margin": 0.3}]


@overrides(contacts=3, robot__contact_links=FINGERS, robot__contact_faces=["+y"] * 3,
           robot_description="<robot name='broken'><link name='a'>")
def test_robot_job_on_a_bad_robot_description_fails_saying_why_and_the_next_works(harness):
    # The URDF is parsed when the job is requested: the request fails, saying why.
    response = harness.trigger("plan")
    assert not response.success
    assert response.message.startswith("invalid parameters: robot_description: ")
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
    assert all(b >= a - 1e-9 for a, b in zip(bounds, bounds[1:])), bounds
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
