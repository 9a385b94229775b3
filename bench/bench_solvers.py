#!/usr/bin/env python3
"""Per-SDP time of each ``solver`` path: Clarabel direct against cvxpy's conic solvers.

For each relaxation (a sphere's and a polyhedron's grasp, the IRB140 posture of
config/robot_sphere.yaml), each path is built once and solved with the costs Algorithm 1
sends it: the trace heuristic, then trace(X) - 2 x_lin' x at random x_lin. Reported: the
build, the first solve (cvxpy compiles the DPP problem there), the median of the
re-solves, and the largest gap to the direct path's optimum. Then whole plans of a
sphere per path (SDP calls and wall time over seeds).

    PYTHONPATH=. .venv/bin/python bench/bench_solvers.py [--solves N] [--out FILE]
"""

import argparse
import shlex
import sys
import time
from pathlib import Path

from benchmarks_file import machine_text, write_section
import cvxpy
import numpy as np

from grasp_bmi_ros.bmi import SemidefiniteRelaxation
from grasp_bmi_ros.bmi.cvxpy_relaxation import sdp_solvers
from grasp_bmi_ros.bmi.relaxation import DIRECT_SOLVER
from grasp_bmi_ros.planner import GraspPlanner, load_problem, problem_from_dict
from grasp_bmi_ros.planner.synthesis import _build

ROOT = Path(__file__).resolve().parents[1]
SPHERE = {"object": {"type": "sphere", "radius": 0.05}, "contacts": 4}
CUBE = {"object": {"type": "polyhedron",
                   "vertices": [[x, y, z] for x in (-0.04, 0.04) for y in (-0.04, 0.04)
                                for z in (-0.04, 0.04)]},
        "contacts": 4, "cone": "linearized"}
SEEDS = range(5)


def relaxations():
    """(name, BilinearProgram) of each benchmarked relaxation."""
    yield "sphere, 4 contacts, nonlinear", _build(problem_from_dict(SPHERE)).relaxation.program
    yield "cube, 4 contacts, linearized", _build(problem_from_dict(CUBE)).relaxation.program
    robot = load_problem(ROOT / "config" / "robot_sphere.yaml")
    yield "IRB140 posture (robot_sphere.yaml)", _build(robot).relaxation.program


def costs(relaxation, count, rng):
    """Yield the trace heuristic, then Algorithm 1's linearised rank costs at random x_lin."""
    trace = relaxation.trace_cost()
    yield trace
    n = relaxation.program.num_variables
    for _ in range(count):
        q = trace.copy()
        q[:n] -= 2.0 * rng.normal(scale=0.5, size=n)
        yield q


def time_path(program, solver, solves, reference):
    start = time.perf_counter()
    relaxation = SemidefiniteRelaxation(program, solver=solver)
    build = time.perf_counter() - start
    seconds, values, statuses = [], [], set()
    for q in costs(relaxation, solves, np.random.default_rng(0)):
        start = time.perf_counter()
        solution = relaxation.solve(q)
        seconds.append(time.perf_counter() - start)
        values.append(float(q @ solution.z))
        statuses.add(str(solution.status))
    gap = None if reference is None else max(abs(a - b) for a, b in zip(values, reference))
    return build, seconds, values, statuses, gap


def relaxation_rows(solves):
    rows = []
    for name, program in relaxations():
        reference = None
        for solver in (DIRECT_SOLVER, *sdp_solvers()):
            build, seconds, values, statuses, gap = time_path(program, solver, solves,
                                                              reference)
            reference = values if reference is None else reference
            gap = "-" if gap is None else f"{gap:.1e}"
            rows.append(f"| {name} | {solver} | {build * 1e3:.1f} | {seconds[0] * 1e3:.1f} "
                        f"| {np.median(seconds[1:]) * 1e3:.2f} | {gap} | "
                        f"{', '.join(sorted(statuses))} |")
            print(rows[-1], file=sys.stderr)
    return rows


def plan_rows():
    rows = []
    for solver in (DIRECT_SOLVER, *sdp_solvers()):
        planner, calls, seconds, converged = GraspPlanner(), [], [], 0
        for seed in SEEDS:
            problem = problem_from_dict({**SPHERE, "seed": seed, "solver": solver})
            result = planner.plan(problem)
            converged += result.status == "converged"
            calls.append(result.sdp_calls)
            seconds.append(result.total_seconds)
        rows.append(f"| {solver} | {converged}/{len(SEEDS)} | {np.median(calls):g} | "
                    f"{np.median(seconds) * 1e3:.1f} | {seconds[0] * 1e3:.1f} |")
        print(rows[-1], file=sys.stderr)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=10, help="re-solves per path")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    args = parser.parse_args()
    command = "PYTHONPATH=. .venv/bin/python bench/bench_solvers.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:])
    body = "\n".join([
        "## SDP solvers: Clarabel direct against cvxpy (issue 13, `solver:`)",
        "",
        f"`{command.strip()}`; {machine_text(ROOT)}, cvxpy {cvxpy.__version__}.",
        "",
        "One relaxation per row, built once per path, then solved with the trace cost and "
        f"{args.solves} linearised rank costs (Algorithm 1's): first solve (cvxpy compiles "
        "its DPP problem there), median re-solve, largest |q'z - q'z_direct| over the "
        "costs. Times are wall clock around `SemidefiniteRelaxation.solve` [ms].",
        "",
        "| relaxation | solver | build | first solve | per SDP (median) | gap to direct "
        "| statuses |",
        "|---|---|---|---|---|---|---|",
        *relaxation_rows(args.solves),
        "",
        f"Whole plans, 4 contacts on a 5 cm sphere, seeds {SEEDS.start}-{SEEDS.stop - 1} "
        "in one planner (the first plan builds the SDP):",
        "",
        "| solver | verified | SDP calls (median) | plan ms (median) | first plan ms |",
        "|---|---|---|---|---|",
        *plan_rows(),
    ])
    write_section(args.out, "solvers", body)


if __name__ == "__main__":
    main()
