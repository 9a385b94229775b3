"""The installed ``grasp_planner`` console script, run as a process and driven over DDS.

This is how a user's ROS system meets the node: a separate process, its parameters from
the shipped params file and the command line, its services and topics over the
middleware. The node gets a name and a domain id of its own, discovery stays on this
host, and its logs go to a temporary directory.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from diagnostic_msgs.msg import DiagnosticStatus
from std_msgs.msg import String
from std_srvs.srv import Trigger

from grasp_bmi_ros.grasp.quality import verify_force_closure

ROOT = Path(__file__).resolve().parents[1]
# Console scripts are installed next to the interpreter that installed them.
SCRIPT = Path(sys.executable).with_name("grasp_planner")
NODE = f"grasp_planner_{os.getpid()}"
# Differs from test_node's domain id in the same process.
DOMAIN_ID = 10 + (os.getpid() + 45) % 90
TIMEOUT = 60.0


@pytest.fixture(scope="module")
def ros_env(tmp_path_factory):
    """Return the environment of the node and of this test's own client, once set up."""
    assert SCRIPT.exists(), f"no grasp_planner next to {sys.executable}: the install is broken"
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path_factory.mktemp("ros_log")))
    with pytest.MonkeyPatch.context() as patch:
        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            patch.setenv(key, env[key])
        yield env


def run_node(env, *ros_args):
    return subprocess.Popen([str(SCRIPT), "--ros-args", "-r", f"__node:={NODE}", *ros_args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def test_the_installed_node_plans_over_dds_and_stops_on_sigint(ros_env):
    process = run_node(ros_env, "--params-file", str(ROOT / "config" / "grasp_planner.yaml"),
                       "-p", "object.radius:=0.08", "-p", "object.position:=[0.0, 0.0, 1.0]")
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    client = Node("grasp_planner_process_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        results, received = [], threading.Event()

        def on_result(message):
            results.append(json.loads(message.data))
            received.set()

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        client.create_subscription(String, f"/{NODE}/result", on_result, latched)
        plan = client.create_client(Trigger, f"/{NODE}/plan")
        assert plan.wait_for_service(timeout_sec=TIMEOUT), "the node's ~/plan did not appear"
        answered = threading.Event()
        future = plan.call_async(Trigger.Request())
        future.add_done_callback(lambda _: answered.set())
        assert answered.wait(TIMEOUT)
        assert future.result().success, future.result().message
        assert received.wait(TIMEOUT), "no result"
        (result,) = results
        assert result["job_id"] == future.result().message
        assert result["status"] == "converged", result["message"]
        assert result["object"]["radius"] == 0.08
        contacts = result["contacts"]
        check = verify_force_closure([c["position"] for c in contacts],
                                     [c["normal"] for c in contacts],
                                     [c["force"] for c in contacts],
                                     result["friction_coefficient"], [0.0, 0.0, 1.0],
                                     tol=1e-5)  # the tolerance a converged result claims
        assert check.ok, check.reasons
    finally:
        executor.shutdown()
        spinner.join(TIMEOUT)
        client.destroy_node()
        rclpy.shutdown(context=context)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr, stderr


def test_a_bad_initial_parameter_stops_the_node_saying_why(ros_env):
    process = run_node(ros_env, "-p", "object.type:=cube")
    _, stderr = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 2, stderr
    assert "object.type: must be one of sphere" in stderr
    assert "Traceback" not in stderr, stderr


class Client:
    """A client node of its own Context: the node's ~/plan, ~/optimize, ~/result, ~/progress."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = Node("grasp_planner_process_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.results, self.progress = [], []
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(String, f"/{NODE}/result",
                                      lambda m: self.results.append(json.loads(m.data)),
                                      latched)
        self.node.create_subscription(DiagnosticStatus, f"/{NODE}/progress",
                                      self.progress.append, 100)
        self.services = {name: self.node.create_client(Trigger, f"/{NODE}/{name}")
                         for name in ("plan", "optimize")}
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def start(self, name):
        """Start a job on a node that may just be starting; return the job id."""
        service = self.services[name]
        assert service.wait_for_service(timeout_sec=TIMEOUT), f"no ~/{name}"
        answered = threading.Event()
        future = service.call_async(Trigger.Request())
        future.add_done_callback(lambda _: answered.set())
        assert answered.wait(TIMEOUT)
        assert future.result().success, future.result().message
        return future.result().message

    def wait(self, condition):
        deadline = time.monotonic() + TIMEOUT
        while not condition():
            assert time.monotonic() < deadline, "timed out"
            time.sleep(0.02)

    def close(self):
        self.executor.shutdown()
        self.spinner.join(TIMEOUT)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def client(ros_env):
    started = Client()
    yield started
    started.close()


def test_job_ids_of_a_restarted_node_are_new(ros_env, client):
    ids = []
    for _ in range(2):
        process = run_node(ros_env)
        try:
            job_id = client.start("plan")
            client.wait(lambda: any(r["job_id"] == job_id for r in client.results))
            ids.append(job_id)
        finally:
            process.terminate()
            process.communicate(timeout=TIMEOUT)
        # A call made while the old node still shows in the graph may go to it alone.
        client.wait(lambda: client.node.count_publishers(f"/{NODE}/result") == 0)
    assert ids[0] != ids[1]
    # The old run's last result is the one a late subscriber got first: the new job's id
    # cannot be taken for it.
    assert client.results[0]["job_id"] == ids[0]


def test_sigint_during_a_job_ends_it_as_cancelled_quietly(ros_env, client):
    process = run_node(ros_env, "-p", "cone:=linearized", "-p", "contacts:=3",
                       "-p", "optimize.iterations:=1000")
    try:
        job_id = client.start("optimize")
        client.wait(lambda: any(s.message == "optimization" for s in client.progress))
    finally:
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 0, stderr
    # Nor rcl's "Failed to publish log message to rosout": the node logs nothing there
    # once the context is gone.
    assert "Traceback" not in stderr and "ailed" not in stderr, stderr
    assert f"job {job_id}: cancelled" in stderr and "the node shut down" in stderr, stderr
