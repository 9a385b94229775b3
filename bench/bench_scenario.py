#!/usr/bin/env python3
"""The two-finger scenario's times, through the node and through the API.

config/scenario_pinch.yaml: arm7_parallel_gripper pinches a T-piece on the table seen as
a noisy point cloud. Each of ``--runs`` fresh processes times one cold job (the first of a
fresh node or planner: the cloud reconstructed, the URDF parsed, the SDP built) and
``--repeats`` warm ones. Node times are wall clock from the ~/plan call to the ~/result
message, the cloud on ~/object_cloud; API times are ``load_problem`` plus
``GraspPlanner.plan`` (cold), ``GraspPlanner.plan`` (warm, seeds 1, 2, ...).

    PYTHONPATH=. .venv/bin/python bench/bench_scenario.py [--runs N] [--repeats N]
"""

import argparse
import dataclasses
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import threading
import time

from benchmarks_file import machine_text, write_section

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "config" / "scenario_pinch.yaml"


def api_times(repeats):
    """Return (cold seconds, [warm seconds], statuses) of the API in this process."""
    from grasp_bmi_ros.planner import GraspPlanner, load_problem

    start = time.perf_counter()
    problem = load_problem(PROBLEM)
    planner = GraspPlanner()
    statuses = [planner.plan(problem).status]
    cold = time.perf_counter() - start
    warm = []
    for seed in range(1, repeats + 1):
        start = time.perf_counter()
        statuses.append(planner.plan(dataclasses.replace(problem, seed=seed)).status)
        warm.append(time.perf_counter() - start)
    return cold, warm, statuses


def node_parameters():
    """Return the node parameters of config/scenario_pinch.yaml (rclpy Parameters), its data."""
    import yaml
    from rclpy.parameter import Parameter

    from grasp_bmi_ros.robots import shipped_robot_path

    data = yaml.safe_load(PROBLEM.read_text())
    contacts = data["robot"]["contact_faces"]
    plane = data["obstacles"][0]
    values = {
        "contacts": data["contacts"], "friction_coefficient": data["friction_coefficient"],
        "contact_model": data["contact_model"],
        "torsional_friction": data["torsional_friction"],
        "object.noise": data["object"]["noise"],
        "robot_description": shipped_robot_path(data["robot"]["urdf"]).read_text(),
        "robot.contact_links": [c["link"] for c in contacts],
        "robot.contact_faces": [c["face"] for c in contacts],
        "robot.contact_collisions": [c["collision"] for c in contacts],
        "obstacles.planes": [float(v) for v in plane["point"] + plane["normal"]],
        "clearance": data["clearance"],
    }
    return [Parameter(name, value=value) for name, value in values.items()], data


def cloud_message(points):
    """Return an unorganised float32 PointCloud2 of the points, in the base frame."""
    import numpy as np
    from sensor_msgs.msg import PointCloud2, PointField

    message = PointCloud2(height=1, width=len(points), point_step=12,
                          row_step=12 * len(points), is_dense=True, is_bigendian=False,
                          fields=[PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32,
                                             count=1) for k, n in enumerate("xyz")])
    message.header.frame_id = "base_link"
    message.data = np.asarray(points, dtype="<f4").tobytes()
    return message


def node_times(repeats):
    """Return (cold seconds, [warm seconds], statuses) of a fresh node in this process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from grasp_bmi_ros.grasp.point_files import read_points
    from grasp_bmi_ros.node import GraspPlannerNode

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    context = Context()
    rclpy.init(context=context, domain_id=10 + os.getpid() % 90)
    parameters, data = node_parameters()
    node = GraspPlannerNode(context=context, parameter_overrides=parameters)
    client = Node("bench_scenario_client", context=context)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    results, arrived = {}, threading.Condition()

    def on_result(message):
        result = json.loads(message.data)
        with arrived:
            results[result["job_id"]] = result
            arrived.notify_all()

    client.create_subscription(String, "/grasp_planner/result", on_result, latched)
    publisher = client.create_publisher(type(cloud_message([])), "/grasp_planner/object_cloud",
                                        latched)
    trigger = client.create_client(Trigger, "/grasp_planner/plan")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        points = read_points(PROBLEM.parent / data["object"]["points_file"])
        while publisher.get_subscription_count() == 0 or \
                client.count_publishers("/grasp_planner/result") == 0:
            time.sleep(0.01)
        publisher.publish(cloud_message(points))
        while node.object_source != "topic ~/object_cloud":
            time.sleep(0.01)
        assert trigger.wait_for_service(timeout_sec=30.0)
        times, statuses = [], []
        for _ in range(repeats + 1):
            start = time.perf_counter()
            done = threading.Event()
            future = trigger.call_async(Trigger.Request())
            future.add_done_callback(lambda _: done.set())
            assert done.wait(30.0) and future.result().success, "~/plan refused"
            job = future.result().message
            with arrived:
                assert arrived.wait_for(lambda: job in results, 60.0), "no result"
            times.append(time.perf_counter() - start)
            statuses.append(results[job]["status"])
        return times[0], times[1:], statuses
    finally:
        executor.shutdown()
        spinner.join()
        node.destroy_node()
        client.destroy_node()
        rclpy.shutdown(context=context)


def runs(kind, count, repeats):
    """Run ``count`` fresh processes of ``kind``; return their (cold, warm, statuses)."""
    outcomes = []
    for _ in range(count):
        output = subprocess.run([sys.executable, __file__, "--only", kind, "--repeats",
                                 str(repeats)], check=True, capture_output=True, text=True)
        outcomes.append(json.loads(output.stdout.strip().splitlines()[-1]))
    return outcomes


def row(title, outcomes):
    cold = [o[0] for o in outcomes]
    warm = [t for o in outcomes for t in o[1]]
    statuses = [s for o in outcomes for s in o[2]]
    converged = sum(s == "converged" for s in statuses)
    return (f"| {title} | {statistics.median(cold):.2f} ({min(cold):.2f}-{max(cold):.2f}) | "
            f"{statistics.median(warm):.2f} ({min(warm):.2f}-{max(warm):.2f}) | "
            f"{converged}/{len(statuses)} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", choices=("node", "api"), help=argparse.SUPPRESS)
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    args = parser.parse_args()
    if args.only:
        print(json.dumps((node_times if args.only == "node" else api_times)(args.repeats)))
        return
    load = os.getloadavg()[0]
    rows = [row("node: ~/plan to ~/result, cloud on ~/object_cloud",
                runs("node", args.runs, args.repeats)),
            row("API: load_problem + GraspPlanner.plan", runs("api", args.runs, args.repeats))]
    print("\n".join(rows))
    body = "\n".join([
        "## The two-finger scenario: a parallel gripper pinches a T-piece seen as a cloud",
        "",
        f"Machine: {machine_text(ROOT)}; load average {load:.1f} at the start (the times "
        "grow with it: other work shares the cores).",
        "",
        "    PYTHONPATH=. .venv/bin/python bench/bench_scenario.py "
        f"--runs {args.runs} --repeats {args.repeats}",
        "",
        "config/scenario_pinch.yaml (5857 points, 0.5 mm noise; soft fingers; the table "
        "plane, 2 mm clearance). Cold: the first job of a fresh process (median of the "
        "runs, range); warm: the later jobs of each. The node reuses the problem it built "
        "for the same cloud message; the API's warm plans reuse the built SDP. Goal: "
        "under 1 s.",
        "",
        "| path | cold [s] | warm median [s] | converged |",
        "|---|---|---|---|",
        *rows,
    ])
    write_section(args.out, "scenario", body)


if __name__ == "__main__":
    main()
