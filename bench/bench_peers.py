#!/usr/bin/env python3
"""The project against gradient-based NLP solvers, side by side, per verified grasp.

Eleven problems (five object types, both cone models, 3 and 4 contacts) are written as
YAML files; the project plans each with seeds 0..S-1 in one warm GraspPlanner, and
/work/shared/peers/nlp_force_closure.py solves the same files with SNOPT and IPOPT
(pydrake) from S random starts. Every grasp of either side is judged by the same
independent checker, /work/shared/tools/graspcheck.py (the project's own verification is
not taken). Time per verified grasp = total time of all runs / runs that passed.

The peers need pydrake, which lives outside the project's venv:

    python3 -m venv ~/peers-venv
    ~/peers-venv/bin/pip install drake==1.51.1 scipy pyyaml trimesh yourdfpy numpy

    PYTHONPATH=. .venv/bin/python bench/bench_peers.py [--seeds 10] [--rounds 2] [--baseline TREE]

The shared machine's speed drifts by tens of percent within minutes, so the sides take
turns problem by problem (project, then the peers, on one problem; the next round in the
other order) and each side's times are pooled over ``--rounds`` rounds of the same seeds
and starts: a ratio is of times measured minutes apart at most, not a whole phase apart.
``--baseline TREE`` also times the project in another checkout (a git worktree of an
older commit, say) for a before/after table; CLI start-up, and one plan of each
LONG_PLANS problem (too slow for seeds and peers), are timed for both.
"""

import argparse
import contextlib
import datetime
import io
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from benchmarks_file import machine_text, write_section

ROOT = Path(__file__).resolve().parents[1]
# ../shared beside the checkout (as in CI), or --shared DIR (a git worktree elsewhere).
SHARED = Path(__file__).resolve().parents[2] / "shared"
PEERS_PYTHON = Path.home() / "peers-venv" / "bin" / "python"
SOLVERS = ("snopt", "ipopt")


def _config(name, **changes):
    data = yaml.safe_load((ROOT / "config" / f"{name}.yaml").read_text())
    data.update(changes)
    if data.get("cone") == "nonlinear":
        data.pop("cone_edges", None)
    if "mesh_file" in data["object"]:
        data["object"]["mesh_file"] = str(ROOT / "config" / data["object"]["mesh_file"])
    return data


LINEARIZED = {"cone": "linearized", "cone_edges": 4}
PROBLEMS = {
    "sphere_nonlinear": _config("sphere"),
    "sphere_linearized": _config("sphere", **LINEARIZED),
    "sphere_linearized_3c": _config("sphere", contacts=3, **LINEARIZED),
    "ellipsoid_linearized_rotated": _config("ellipsoid"),
    "ellipsoid_nonlinear_rotated": _config("ellipsoid", cone="nonlinear"),
    "cylinder_nonlinear": _config("cylinder"),
    "cylinder_linearized": _config("cylinder", **LINEARIZED),
    "cube_linearized": _config("polyhedron"),
    "cube_nonlinear": _config("polyhedron", cone="nonlinear"),
    "mesh_nonlinear": _config("mesh"),
    "mesh_linearized": _config("mesh", **LINEARIZED),
}


# -- the project -----------------------------------------------------------------------

def measure_project(directory, seeds, names=tuple(PROBLEMS)):
    """{problem: runs} of ``names``, each run {seed, status, ms, cpu_ms, sdp_calls, passed}."""
    if str(SHARED / "tools") not in sys.path:  # called once per problem and round
        sys.path.insert(0, str(SHARED / "tools"))
    import graspcheck
    from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict

    rows = {}
    for name in names:
        data = PROBLEMS[name]
        planner = GraspPlanner()
        planner.plan(problem_from_dict(dict(data, seed=1000)))  # builds the SDP: not counted
        runs = []
        for seed in range(seeds):
            problem = problem_from_dict(dict(data, seed=seed))
            wall, cpu = time.perf_counter(), time.process_time()
            result = planner.plan(problem)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            passed = False
            if result.status == "converged":
                path = Path(directory) / f"{name}_{seed}.json"
                path.write_text(json.dumps(result.to_dict()))
                with contextlib.redirect_stdout(io.StringIO()):
                    passed = graspcheck.main(str(path), str(Path(directory) / f"{name}.yaml")) == 0
            runs.append({"seed": seed, "status": result.status, "ms": 1e3 * wall,
                         "cpu_ms": 1e3 * cpu, "sdp_calls": result.sdp_calls, "passed": passed})
        rows[name] = runs
        print(f"  project {name:30} {sum(r['passed'] for r in runs)}/{seeds} verified",
              file=sys.stderr)
    return rows


def project_in(tree, directory, seeds, names):
    """Run measure_project on ``names`` in the checkout at ``tree`` (a child process)."""
    out = Path(directory) / f"project_{abs(hash(str(tree)))}.json"
    env = {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{ROOT / 'bench'}"}
    subprocess.run([sys.executable, __file__, "--project-only", str(out), "--seeds", str(seeds),
                    "--problems-dir", str(directory), "--shared", str(SHARED),
                    "--names", ",".join(names)], env=env, check=True, cwd=tree)
    return json.loads(out.read_text())


# -- the peers -------------------------------------------------------------------------

def measure_peers(python, directory, seeds, time_limit, name):
    """Return the peer script's records on problem ``name`` per solver, and drake's version."""
    out = Path(directory) / "peers.json"
    script = SHARED / "peers" / "nlp_force_closure.py"
    subprocess.run([str(python), str(script), "--problems", str(Path(directory) / f"{name}.yaml"),
                    "--starts", str(seeds), "--solvers", ",".join(SOLVERS),
                    "--time-limit", str(time_limit), "--out", str(out)],
                   check=True, cwd=directory, stdout=subprocess.DEVNULL)
    data = json.loads(out.read_text())
    runs = {}
    for record in data["records"]:
        runs.setdefault((record["problem"], record["solver"]), []).append(record)
    return runs, data["drake_version"]


def measure_in_turns(args, directory):
    """(project, baseline or None, peers or None): every side on each problem in turn, pooled.

    Round r measures each problem with the project (and the baseline), then the peers;
    odd rounds the other way round. Each side's runs of a problem are pooled over rounds.
    """
    project, baseline, peer_runs, drake = {}, {}, {}, None
    with_peers = Path(args.peers_python).exists()

    def ours(name):
        _pool(project, measure_project(directory, args.seeds, [name]))
        if args.baseline:
            _pool(baseline, project_in(Path(args.baseline).resolve(), directory, args.seeds,
                                       [name]))

    def theirs(name):
        nonlocal drake
        if with_peers:
            runs, drake = measure_peers(args.peers_python, directory, args.seeds,
                                        args.time_limit, name)
            _pool(peer_runs, runs)

    for turn in range(args.rounds):
        for name in PROBLEMS:
            for side in (ours, theirs) if turn % 2 == 0 else (theirs, ours):
                side(name)
    return (project, baseline if args.baseline else None,
            (peer_runs, drake) if with_peers else None)


def _pool(pooled, runs):
    """Add one turn's runs, per key, to those ``pooled`` holds."""
    for key, entries in runs.items():
        pooled.setdefault(key, []).extend(entries)


# -- one long plan ---------------------------------------------------------------------

# Plans too slow for seeds x trees x peers, timed once per tree: (config, what it shows).
LONG_PLANS = (("config/torus.yaml", "a non-convex mesh: most polishes fail"),)
LONG_PLAN = """
import json, sys, time
from grasp_bmi_ros.planner import GraspPlanner, load_problem
problem = load_problem(sys.argv[1])
cpu = time.process_time()
result = GraspPlanner().plan(problem)
print(json.dumps({"status": result.status, "sdp_calls": result.sdp_calls,
                  "cpu_s": time.process_time() - cpu}))
"""


def long_plan(tree, config):
    """{status, sdp_calls, cpu_s} of one plan of ``config`` in the checkout at ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", LONG_PLAN, config], env=env, cwd=tree,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


# -- start-up --------------------------------------------------------------------------

def cli_seconds(tree, argv, repeats=5):
    """Median wall time of ``grasp-bmi ARGV`` run from ``tree`` in a fresh interpreter."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "grasp_bmi_ros.cli", *argv], env=env, cwd=tree,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def node_ready_seconds(tree, repeats=3):
    """Median wall time from starting the node's process to its first answered ~/plan.

    The node runs as a user starts it (``grasp_planner``'s main, the shipped params file)
    in a fresh interpreter on a domain id of its own; a client in this process, whose
    rclpy is loaded before the clock starts, waits for ~/plan and calls it. "Ready" is
    the Trigger's answer (the job it starts runs in the node's worker thread, after it).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    times = []
    for run in range(repeats):
        # A domain of its own per run: the last run's participants, still in the
        # middleware's discovery data for a while, would otherwise delay this one's.
        domain = 10 + (os.getpid() + 7 * run) % 90
        with tempfile.TemporaryDirectory() as logs:
            env = {**os.environ, "PYTHONPATH": str(tree), "ROS_DOMAIN_ID": str(domain),
                   "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOG_DIR": logs}
            context = Context()
            rclpy.init(context=context, domain_id=domain)
            client = Node(f"bench_ready_{run}", context=context)
            service = client.create_client(Trigger, f"/bench_planner_{run}/plan")
            start = time.perf_counter()
            process = subprocess.Popen(
                [sys.executable, "-c", "import sys; from grasp_bmi_ros.node import main; "
                 "sys.exit(main())", "--ros-args", "-r", f"__node:=bench_planner_{run}",
                 "--params-file", str(Path(tree) / "config" / "grasp_planner.yaml")],
                env=env, cwd=tree, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                if not service.wait_for_service(timeout_sec=60.0):
                    raise RuntimeError(f"{tree}: the node's ~/plan did not appear in 60 s")
                future = service.call_async(Trigger.Request())
                rclpy.spin_until_future_complete(
                    client, future, SingleThreadedExecutor(context=context), 60.0)
                if not future.done() or not future.result().success:
                    raise RuntimeError(f"{tree}: ~/plan was not answered with success")
                times.append(time.perf_counter() - start)
            finally:
                process.terminate()
                process.wait(timeout=60)
                client.destroy_node()
                rclpy.shutdown(context=context)
    return statistics.median(times)


# -- the report ------------------------------------------------------------------------

def per_verified(total_ms, passed):
    return total_ms / passed if passed else float("inf")


def _ms(value):
    return "-" if value == float("inf") else f"{value:.1f}"


def project_cells(runs):
    passed = sum(r["passed"] for r in runs)
    total = sum(r["cpu_ms"] for r in runs)
    return (passed, statistics.median(r["cpu_ms"] for r in runs), per_verified(total, passed),
            statistics.median(r["sdp_calls"] for r in runs))


def peer_cells(runs):
    passed = sum(r["passed"] for r in runs)
    solve = sum(1e3 * r["solve_cpu_s"] for r in runs)
    both = solve + sum(1e3 * r["build_s"] for r in runs)
    return (passed, statistics.median(1e3 * r["solve_cpu_s"] for r in runs),
            per_verified(solve, passed), per_verified(both, passed))


def round_ratios(project_runs, snopt_runs, seeds):
    """Project ÷ SNOPT per verified grasp in each round alone (runs come a round at a time)."""
    texts = []
    for start in range(0, len(project_runs), seeds):
        ours = project_cells(project_runs[start:start + seeds])[2]
        theirs = peer_cells(snopt_runs[start:start + seeds])[2]
        texts.append(f"{ours / theirs:.2f}" if 0 < theirs < float("inf") else "-")
    return texts


def geometric_mean(values):
    finite = [v for v in values if 0 < v < float("inf")]
    if not finite:
        return float("nan")
    product = 1.0
    for v in finite:
        product *= v
    return product ** (1 / len(finite))


def report(project, baseline, peers, seeds, rounds, startup, argv, started, load_start,
           long=()):
    out = ["## The project against SNOPT and IPOPT, per verified grasp (issue 11)\n"]
    out.append(f"Command: `PYTHONPATH=. {shlex.join([os.path.relpath(sys.executable)] + argv)}`  ")
    out.append(f"Date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; "
               f"machine: {machine_text(ROOT)}.  ")
    out.append(f"Load average at start {load_start:.2f}, at end {os.getloadavg()[0]:.2f} "
               f"(2 cores shared with other jobs: wall times are noisy). "
               f"Run time {time.perf_counter() - started:.0f} s.\n")
    out.append(
        f"Each problem: the project plans seeds 0..{seeds - 1} in one warm GraspPlanner "
        "(one plan before them builds the SDP and is not counted); the peers "
        "(`/work/shared/peers/nlp_force_closure.py`) solve the same YAML from "
        f"{seeds} random starts. The sides take turns problem by problem, {rounds} "
        "round(s) of the same seeds and starts (every other round the peers first), and each "
        f"side's counts and times are pooled over the rounds (out of {seeds * rounds}). "
        "Every grasp of both is judged by "
        "`/work/shared/tools/graspcheck.py` (8-edge pyramids; on the surface to 1e-3). "
        "Times are CPU times (the machine is shared; wall times swing 2-5x with its load): "
        "ms/verified = total CPU time of all runs ÷ runs that passed. Project times are "
        "whole plan() calls (SDPs, polish, its own LP/qhull verification); peer times are "
        "the solve, and solve + building the MathematicalProgram (wall; a new start needs "
        "a new program). Ratio = project ÷ SNOPT per verified grasp: below 1 the project "
        "is faster; 'SNOPT none' where SNOPT verified no grasp at all; 'each round': "
        "that ratio of each round alone, in turn, which shows how far the machine's "
        "drift moves it.\n")
    header = ["problem", "project verified", "median ms", "ms/verified", "SDP calls med"]
    if baseline:
        header += ["before: verified", "before: ms/verified", "before: SDP med"]
    if peers:
        for solver in SOLVERS:
            header += [f"{solver} verified", f"{solver} median ms",
                       f"{solver} ms/verified (solve; +build)"]
        header += ["ratio vs SNOPT solve", "ratio vs SNOPT solve+build",
                   "ratio vs SNOPT solve, each round"]
    out.append("| " + " | ".join(header) + " |")
    out.append("|" + "---|" * len(header))
    ratios, ratios_build = [], []
    for name in PROBLEMS:
        passed, median, verified, calls = project_cells(project[name])
        runs = seeds * rounds
        cells = [name, f"{passed}/{runs}", f"{median:.1f}", _ms(verified), f"{calls:g}"]
        if baseline:
            b_passed, _, b_verified, b_calls = project_cells(baseline[name])
            cells += [f"{b_passed}/{runs}", _ms(b_verified), f"{b_calls:g}"]
        if peers:
            snopt = None
            for solver in SOLVERS:
                p_passed, p_median, p_solve, p_both = peer_cells(peers[0][(name, solver)])
                cells += [f"{p_passed}/{runs}", f"{p_median:.1f}",
                          f"{_ms(p_solve)}; {_ms(p_both)}"]
                if solver == "snopt":
                    snopt = (p_solve, p_both)
            if snopt[0] == float("inf"):
                cells += ["SNOPT none", "SNOPT none", "-"]
            else:
                ratios.append(verified / snopt[0])
                ratios_build.append(verified / snopt[1])
                cells += [f"{ratios[-1]:.2f}", f"{ratios_build[-1]:.2f}",
                          ", ".join(round_ratios(project[name], peers[0][(name, "snopt")],
                                                 seeds))]
        out.append("| " + " | ".join(cells) + " |")
    if peers:
        out.append(f"\nProject ÷ SNOPT per verified grasp, over the problems SNOPT solved: "
                   f"geometric mean {geometric_mean(ratios):.2f} (solve only), "
                   f"{geometric_mean(ratios_build):.2f} (solve + build); worst "
                   f"{max(ratios):.2f} / {max(ratios_build):.2f}. drake {peers[1]}.")
    else:
        out.append(f"\nPeers not run: no pydrake at {PEERS_PYTHON}. Make one with `python3 -m "
                   "venv ~/peers-venv && ~/peers-venv/bin/pip install drake==1.51.1 scipy "
                   "pyyaml trimesh yourdfpy numpy`, or pass --peers-python.")
    if long:
        out.append("\nOne plan each (the seed in the file), CPU time of plan() in a fresh "
                   "process:\n")
        labels = [f"{label}: status, SDPs, CPU s" for label, _ in long[0][1]]
        out.append("| problem | " + " | ".join(labels) + " |")
        out.append("|---|" + "---|" * len(long[0][1]))
        for (config, why), runs in long:
            out.append(f"| `{config}` ({why}) | " + " | ".join(
                f"{r['status']}, {r['sdp_calls']}, {r['cpu_s']:.2f}" for _, r in runs) + " |")
    out.append("\nStart-up (median wall time of 5 runs, fresh interpreter, "
               "`python -m grasp_bmi_ros.cli`; the node: 3 runs, from starting its process "
               "to a client's first answered ~/plan, `node_ready_seconds`):\n")
    out.append("| command | " + " | ".join(label for label, _ in startup) + " |")
    out.append("|---|" + "---|" * len(startup))
    for i, command in enumerate(("--help", "plan --problem config/sphere.yaml")):
        out.append(f"| `grasp-bmi {command}` | "
                   + " | ".join(f"{times[i]:.2f} s" for _, times in startup) + " |")
    out.append("| node `grasp_planner` ready (~/plan answered) | "
               + " | ".join(f"{times[2]:.2f} s" for _, times in startup) + " |")
    return "\n".join(out)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=2,
                        help="turns of every side on every problem, pooled")
    parser.add_argument("--peers-python", default=str(PEERS_PYTHON))
    parser.add_argument("--time-limit", type=float, default=10.0, help="per peer solve (s)")
    parser.add_argument("--baseline", help="another checkout to time the project in too")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"), help="'-' to print")
    parser.add_argument("--shared", help="the peers and checkers (default ../shared beside "
                        "the checkout)")
    parser.add_argument("--project-only", help=argparse.SUPPRESS)
    parser.add_argument("--problems-dir", help=argparse.SUPPRESS)
    parser.add_argument("--names", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    global SHARED
    SHARED = Path(args.shared).resolve() if args.shared else SHARED
    if args.project_only:
        Path(args.project_only).write_text(json.dumps(measure_project(
            args.problems_dir, args.seeds, args.names.split(","))))
        return 0
    started, load_start = time.perf_counter(), os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as directory:
        for name, data in PROBLEMS.items():
            (Path(directory) / f"{name}.yaml").write_text(yaml.safe_dump(data))
        project, baseline, peers = measure_in_turns(args, directory)
    trees = [("this tree", ROOT)]
    if args.baseline:
        trees.insert(0, ("before", Path(args.baseline).resolve()))
    long = [((config, why), [(label, long_plan(tree, config)) for label, tree in trees])
            for config, why in LONG_PLANS]
    startup = [(label, [cli_seconds(tree, ["--help"]),
                        cli_seconds(tree, ["plan", "--problem", "config/sphere.yaml"]),
                        node_ready_seconds(tree)]) for label, tree in trees]
    body = report(project, baseline, peers, args.seeds, args.rounds, startup,
                  ["bench/bench_peers.py"] + argv, started, load_start, long)
    if args.out == "-":
        print(body)
    else:
        write_section(args.out, "peers", body)
        print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
