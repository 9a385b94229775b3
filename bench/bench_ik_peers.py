#!/usr/bin/env python3
"""IK and the reachability map against SNOPT with restarts, side by side (issue 11).

The palm centre of the shipped IRB140 + Robotiq 3-finger model must reach N targets
uniform in a 0.6 m cube: the reachability bench's cube, which straddles the workspace
boundary (both classes), and the cube of /work/shared/peers/drake_ik.py, inside it.
The project solves them in turn with one ``IkSolver`` (built once, not counted); the
peer is bench/peer_snopt_ik.py, pydrake's InverseKinematics on the same URDF and point
(a +-5e-5 m box about the target, joint limits on, built once), SNOPT from up to 10
random starts in the joint limits, stopping at the first that drake's forward kinematics
puts within 1e-4 m. Every posture of either side is judged by the same check, the
project's ``PostureCheck`` (yourdfpy FK, joint limits, 1e-4 m), run after the timing.
Map wall time = all N targets in one process. "This tree, relaxation first" is
IkOptions(local_first=False): no polish from the rest posture, the loose first
relaxation's point seeds it. Rewrites the ``ik_peers`` section of BENCHMARKS.md.

The peer needs pydrake, outside the project's venv:

    python3 -m venv ~/peers-venv && ~/peers-venv/bin/pip install drake==1.51.1 numpy
    PYTHONPATH=. .venv/bin/python bench/bench_ik_peers.py [--samples N] [--baseline TREE]

``--baseline TREE`` also times the project of another checkout (say a git worktree of
the commit before) on the same targets, in a subprocess with PYTHONPATH=TREE.
"""

import argparse
import datetime
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks_file import machine_text, write_section
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PEER = Path(__file__).resolve().parent / "peer_snopt_ik.py"
PEERS_PYTHON = Path.home() / "peers-venv" / "bin" / "python"
BOXES = {"boundary": ((0.9, 0.0, 0.35), 0.6), "inside": ((0.45, 0.0, 0.5), 0.6)}
TOLERANCE = 1e-4
BOX = 5e-5  # the peer's box half-width: within it, |error| < 1e-4 m
CERTIFICATE = 1e-7  # a posture this close contradicts an infeasible relaxation


def project_run(targets, **options):
    """Solve every target with one IkSolver; per target status, wall, CPU, SDPs, posture.

    ``options`` go to IkOptions (none for a baseline tree, which may not know them).
    """
    from grasp_bmi_ros.grasp.robot_model import load_robot
    from grasp_bmi_ros.planner.ik import IkOptions, IkSolver
    build = time.perf_counter()
    solver = IkSolver(load_robot("irb140_robotiq"), options=IkOptions(**options))
    build = time.perf_counter() - build
    rows = []
    for target in targets:
        wall, cpu = time.perf_counter(), time.process_time()
        result = solver.solve(target)
        rows.append({"seconds": time.perf_counter() - wall,
                     "cpu_seconds": time.process_time() - cpu, "status": result.status,
                     "sdp_calls": result.sdp_calls, "posture": result.joint_positions,
                     "distance_bound": result.distance_bound})
    return {"build_seconds": build, "targets": rows}


def baseline_run(tree, targets):
    with tempfile.TemporaryDirectory() as scratch:
        job, out = Path(scratch) / "targets.json", Path(scratch) / "out.json"
        job.write_text(json.dumps(targets.tolist()))
        env = dict(os.environ, PYTHONPATH=str(tree))
        subprocess.run([sys.executable, __file__, "--project-only", str(job), str(out)],
                       env=env, check=True, cwd=tree)
        return json.loads(out.read_text())


def peer_run(targets, restarts, seed, point):
    from grasp_bmi_ros.robots import shipped_robot_path
    if not PEERS_PYTHON.exists():
        sys.exit(f"no {PEERS_PYTHON}: make the peers' venv as this script's docstring says")
    with tempfile.TemporaryDirectory() as scratch:
        job, out = Path(scratch) / "job.json", Path(scratch) / "out.json"
        job.write_text(json.dumps({
            "urdf": str(shipped_robot_path("irb140_robotiq")), "base_link": "base_link",
            "link": "palm", "point": list(point), "targets": targets.tolist(),
            "restarts": restarts, "box": BOX, "check": TOLERANCE, "seed": seed}))
        subprocess.run([str(PEERS_PYTHON), str(PEER), str(job), str(out)], check=True)
        return json.loads(out.read_text())


def judge(check, point, targets, runs):
    """Judge every side's postures by the project's yourdfpy check; count wrong answers.

    Sets ``passed`` and ``error`` (metres from the target, inf without a posture) per
    target, and ``wrong``: claims of a posture that fails the check, plus proofs that a
    passing posture of any side contradicts (it comes closer than the proved distance,
    or than CERTIFICATE for a Farkas certificate; a target proved 1e-5 m out of reach
    may still have postures within the check's 1e-4 m).
    """
    for run in runs.values():
        run["passed"], run["error"] = np.zeros(len(targets), bool), np.full(len(targets), np.inf)
        for k, (target, row) in enumerate(zip(targets, run["targets"])):
            if row["posture"] is None or row.get("status") == "infeasible":
                continue
            pose = check.poses(row["posture"], ["palm"])["palm"]
            run["error"][k] = np.linalg.norm(pose[:3, :3] @ point + pose[:3, 3] - target)
            run["passed"][k] = not check.failures(row["posture"],
                                                  points=[("palm", point, target)])
    closest = np.min([np.where(run["passed"], run["error"], np.inf) for run in runs.values()],
                     axis=0)
    for run in runs.values():
        claimed = np.array([r.get("status", "converged" if r.get("reported") else "")
                            == "converged" for r in run["targets"]])
        bounds = np.array([CERTIFICATE if r.get("distance_bound") is None
                           else r["distance_bound"] for r in run["targets"]])
        proved = np.array([r.get("status") == "infeasible" for r in run["targets"]])
        run["wrong"] = int(np.sum(claimed & ~run["passed"]) + np.sum(proved & (closest < bounds)))
    return np.any([run["passed"] for run in runs.values()], axis=0)


def stats_ms(values):
    values = 1e3 * np.asarray(values, dtype=float)
    if not len(values):
        return "-"
    return f"{np.median(values):.2f} / {np.mean(values):.2f}"


def box_rows(name, targets, runs, reachable, proved):
    """Markdown rows of one cube: one column per side."""
    n = len(targets)
    lines = [f"**{name} cube** (centre {BOXES[name][0]}, {n} targets): "
             f"{int(reachable.sum())} reachable (a posture of some side passes the check), "
             f"{int(proved.sum())} proved unreachable by this tree, "
             f"{n - int(reachable.sum()) - int(proved.sum())} neither.", "",
             "| | " + " | ".join(runs) + " |", "|---|" + "---|" * len(runs)]

    def row(label, cell):
        lines.append(f"| {label} | " + " | ".join(cell(run) for run in runs.values()) + " |")

    def times(run, mask, key="seconds"):
        return [r[key] for r, m in zip(run["targets"], mask) if m]

    row("reachable targets solved (yourdfpy check)",
        lambda run: f"{int(np.sum(run['passed'] & reachable))}/{int(reachable.sum())}")
    row("reachable: ms per target, wall, median / mean",
        lambda run: stats_ms(times(run, reachable)))
    row("reachable: ms per target, CPU, median / mean",
        lambda run: stats_ms(times(run, reachable, "cpu_seconds")))
    row("proved unreachable: ms per target, wall, median / mean",
        lambda run: stats_ms(times(run, proved)))

    def verdict(run):
        if "status" not in run["targets"][0]:  # the peer cannot prove anything
            return f"gave up after {np.median(times(run, proved, 'solves')):g} starts" \
                if proved.any() else "-"
        return f"{sum(r['status'] == 'infeasible' for r in run['targets'])} proved"

    row("unreachable: what the side says", verdict)
    row("wrong answers (a posture claimed that fails the check, or a proof contradicted)",
        lambda run: str(run["wrong"]))
    row("proofs with a margin below the check's 1e-4 m",
        lambda run: str(sum(r.get("status") == "infeasible"
                            and (r.get("distance_bound") or 1.0) < TOLERANCE
                            for r in run["targets"])) if "status" in run["targets"][0] else "-")
    row(f"map: wall time of all {n} targets, one process (s)",
        lambda run: f"{sum(r['seconds'] for r in run['targets']):.2f}")
    row("map: CPU time (s)",
        lambda run: f"{sum(r['cpu_seconds'] for r in run['targets']):.2f}")
    return lines


def map_race(args, check, point):
    """Rows of the map race: both sides on ``args.map_samples`` targets of each cube."""
    lines = [f"**The map race**: {args.map_samples} targets of each cube, this tree and "
             f"SNOPT (up to {args.restarts} starts) one after the other, one process each; "
             "every posture judged by the same yourdfpy check.", "",
             "| cube | side | solved (check passed) | proved unreachable | neither | "
             "wrong answers | wall (s) | CPU (s) |", "|---|---|---|---|---|---|---|---|"]
    for name, (centre, size) in BOXES.items():
        targets = sample_box_of(centre, size, args.map_samples, args.seed)
        runs = {"this tree": project_run(targets),
                "SNOPT": peer_run(targets, args.restarts, args.seed, point.tolist())}
        print(f"map race {name}: solved", file=sys.stderr)
        judge(check, point, targets, runs)
        for side, run in runs.items():
            proved = sum(r.get("status") == "infeasible" for r in run["targets"])
            solved = int(run["passed"].sum())
            lines.append(
                f"| {name} | {side} | {solved} | {proved} | "
                f"{len(targets) - solved - proved} | {run['wrong']} | "
                f"{sum(r['seconds'] for r in run['targets']):.2f} | "
                f"{sum(r['cpu_seconds'] for r in run['targets']):.2f} |")
    return lines + [""]


def sample_box_of(centre, size, count, seed):
    from grasp_bmi_ros.planner.reachability import sample_box
    return sample_box(centre, size, count, seed)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--restarts", type=int, default=10)
    parser.add_argument("--baseline", help="another checkout of the project, timed too")
    parser.add_argument("--baseline-name", help="what --baseline holds, for the text "
                                                "(default: its path)")
    parser.add_argument("--map-samples", type=int, default=10000,
                        help="the map race: this tree and SNOPT only, on this many targets "
                             "of each cube (0: none)")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"),
                        help="markdown file whose section is rewritten; '-' prints only")
    parser.add_argument("--project-only", nargs=2, metavar=("TARGETS", "OUT"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.project_only:
        targets = json.loads(Path(args.project_only[0]).read_text())
        Path(args.project_only[1]).write_text(json.dumps(project_run(targets)))
        return
    from grasp_bmi_ros.grasp.kinematics import PostureCheck
    from grasp_bmi_ros.grasp.robot_model import load_robot
    from grasp_bmi_ros.planner.ik import IkSolver
    robot = load_robot("irb140_robotiq")
    point = IkSolver(robot).point
    check = PostureCheck(robot, robot.joint_limits(), TOLERANCE)
    load_start, start = os.getloadavg()[0], time.perf_counter()
    sections, ratios = [], []
    for name, (centre, size) in BOXES.items():
        targets = sample_box_of(centre, size, args.samples, args.seed)
        runs = {"this tree": project_run(targets),
                "this tree, relaxation first": project_run(targets, local_first=False)}
        if args.baseline:
            runs["before"] = baseline_run(args.baseline, targets)
        runs[f"SNOPT, up to {args.restarts} starts"] = peer_run(
            targets, args.restarts, args.seed, point.tolist())
        print(f"{name}: solved", file=sys.stderr)
        reachable = judge(check, point, targets, runs)
        proved = np.array([r["status"] == "infeasible" for r in runs["this tree"]["targets"]])
        sections += box_rows(name, targets, runs, reachable, proved) + [""]
        ours, peer = (np.array([r["seconds"] for r in run["targets"]])
                      for run in (runs["this tree"], list(runs.values())[-1]))
        ratios.append((name, np.median(ours[reachable]) / np.median(peer[reachable]),
                       ours.sum() / peer.sum()))
    maps = map_race(args, check, point) if args.map_samples else []
    command = "PYTHONPATH=. .venv/bin/python bench/bench_ik_peers.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:])
    lines = [
        "## IK and the reachability map against SNOPT with restarts (issue 11)", "",
        f"Command: `{command.strip()}`  ",
        f"Date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; "
        f"machine: {machine_text(ROOT)}.  ",
        f"Load average at start {load_start:.2f}, at end {os.getloadavg()[0]:.2f} (the 2 "
        f"cores are shared: CPU times are each process's own). Run time "
        f"{time.perf_counter() - start:.0f} s.", "",
        __doc__.split("\n\n")[1].replace("\n", " ")
        + (f" Before = the project of {args.baseline_name or args.baseline}, on the same "
           "targets." if args.baseline else ""), "",
        *sections,
        *maps,
        "This tree ÷ SNOPT: " + "; ".join(
            f"{name} cube: reachable median {r:.2f}, map wall {m:.2f}" for name, r, m in ratios)
        + " (goals: <= 2 and <= 1). Map times are measured, not extrapolated.",
    ]
    section = "\n".join(lines) + "\n"
    print(section)
    if args.out != "-":
        write_section(args.out, "ik_peers", section)


if __name__ == "__main__":
    main()
