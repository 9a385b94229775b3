#!/usr/bin/env python3
"""Scene timings: a collision-free grasp posture with a table, and a soft-finger pinch.

Each problem is planned once cold (a fresh planner: the BMI and SDP are built) and then
``--repeats`` times warm (the same planner, seeds 1, 2, ...), as a node serving requests
would. Times are wall clock of ``GraspPlanner.plan``, verification included.

    PYTHONPATH=. .venv/bin/python bench/bench_scenes.py [--repeats N] [--out FILE]
"""

import argparse
import dataclasses
import os
import statistics
import time
from pathlib import Path

from benchmarks_file import machine_text, write_section

from grasp_bmi_ros.planner import GraspPlanner, load_problem

ROOT = Path(__file__).resolve().parents[1]
SCENES = [
    ("Fig. 21 can, table plane, 5 mm clearance", "robot_cylinder_table.yaml", {}),
    ("Fig. 21 can on a box table 15 mm below it, 2 mm clearance",
     "robot_cylinder_box_table.yaml", {}),
    ("Fig. 21 can, linearized cones (finger links cleared)",
     "robot_cylinder_linearized.yaml", {}),
    ("soft pinch of a cube, nonlinear cones", "soft_pinch.yaml", {}),
    ("soft pinch of a cube, linearized cones", "soft_pinch.yaml", {"cone": "linearized"}),
]


def run(problem, planner):
    start = time.perf_counter()
    result = planner.plan(problem)
    return time.perf_counter() - start, result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    args = parser.parse_args()
    rows = []
    for title, name, changes in SCENES:
        problem = dataclasses.replace(load_problem(ROOT / "config" / name), **changes)
        planner = GraspPlanner()
        cold, result = run(problem, planner)
        warm = [run(dataclasses.replace(problem, seed=k), planner)
                for k in range(1, args.repeats + 1)]
        converged = sum(r.status == "converged" for _, r in warm)
        clearance = "" if result.min_clearance is None else \
            f"{result.min_clearance * 1000:.1f} mm ({result.min_clearance_link})"
        own = "" if result.min_self_clearance is None else \
            f"{result.min_self_clearance * 1000:.1f} mm " \
            f"({' / '.join(result.min_self_clearance_pair)})"
        rows.append(f"| {title} | {result.status} | {cold:.2f} | "
                    f"{statistics.median(t for t, _ in warm):.2f} | "
                    f"{converged}/{len(warm)} | {clearance} | {own} |")
        print(rows[-1], flush=True)
    body = "\n".join([
        "## Scenes: collision-free posture with a table, soft-finger pinch",
        "",
        f"Machine: {machine_text(ROOT)}; load average {os.getloadavg()[0]:.1f} at the start "
        "(other jobs share the cores).",
        "",
        "    PYTHONPATH=. .venv/bin/python bench/bench_scenes.py "
        f"--repeats {args.repeats}",
        "",
        "Goal: the collision-free grasp posture with a table in under 2 s.",
        "",
        "| problem | cold status | cold [s] | warm median [s] | warm converged | "
        "least link clearance (cold) | least self-clearance (cold) |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ])
    write_section(args.out, "scenes", body)


if __name__ == "__main__":
    main()
