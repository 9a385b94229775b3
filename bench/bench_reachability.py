#!/usr/bin/env python3
"""Reachability map of the 15-joint IRB140 + 3-finger hand: Fig. 13-14 (Section 4.2).

Classifies samples of a 0.6 m box that straddles the workspace boundary with the IK BMI
(``grasp-bmi reachability``), then cross-checks every sample the BMI did not solve with
a least-squares IK from several random starts: a least-squares posture that reaches a
sample proved unreachable would be a false proof. Fig. 14's statistic (SDP calls of the
reachable samples) is trivial on that default path (no SDP), so the first
``--fig14-samples`` of the same samples are solved again relaxation first
(``IkOptions(local_first=False)``) and by Algorithm 1 alone (``IkOptions(polish=False)``,
the paper's method). Rewrites its section of BENCHMARKS.md and the PNGs
fig13_reachability.png, fig14_sdp_calls.png (Algorithm 1 alone) and
fig14_relaxation_first.png in bench/out/.

    PYTHONPATH=. .venv/bin/python bench/bench_reachability.py [--samples N]
        [--fig14-samples M] [--workers K]
"""

import argparse
import concurrent.futures
import dataclasses
import datetime
import os
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

from benchmarks_file import machine_text, write_section
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.commands.reachability import ProgressBar
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.planner.ik import IkOptions, resolve_link
from grasp_bmi_ros.planner.reachability import (FEW_SDP_CALLS, HISTOGRAM_NAME, SCATTER_NAME,
                                                ReachabilityJob, run_reachability,
                                                write_outputs)

ROOT = Path(__file__).resolve().parents[1]
# The box straddles the outer workspace boundary in front of the robot: the palm centre
# reaches at most 0.97 m from the shoulder, which sits 0.352 m above the base.
BOX_CENTER, BOX_SIZE = (0.9, 0.0, 0.35), 0.6
PAPER = {"within_5": 0.8136, "seconds": 0.25}
GOALS = {"median_ms": 25.0, "undecided": 0.02, "wall_s": 240.0}
# A least-squares posture this close to a sample reaches it (the IK check's tolerance).
REACHED = 1e-4
# Closer than this to a sample whose relaxation is infeasible would contradict the proof.
CERTIFICATE_CONTRADICTED = 1e-7
# The Fig. 14 runs: the paper's order (the relaxation before any local solve) and the
# paper's method alone (no joint-space polish anywhere).
FIG14_PATHS = {"relaxation first": IkOptions(local_first=False),
               "Algorithm 1 alone": IkOptions(polish=False)}


class ChainPoint:
    """The IK point of a link as a function of its chain's joint values (plain numpy)."""

    def __init__(self, robot, link, point):
        parent = {joint.child: joint for joint in robot.joints}
        chain = []
        while link != robot.base_link:
            chain.append(parent[link])
            link = parent[link].parent
        self.joints = chain[::-1]
        self.movable = [j for j in self.joints if j.type != "fixed"]
        limits = robot.joint_limits()
        bounds = [limits[j.name] for j in self.movable]
        self.lower = np.array([-np.pi if lo is None else lo for lo, _ in bounds])
        self.upper = np.array([np.pi if hi is None else hi for _, hi in bounds])
        self.point = np.asarray(point, dtype=float)
        self._origins = [Rotation.from_quat(j.origin_quat, scalar_first=True).as_matrix()
                         for j in self.joints]
        self._axes = [Rotation.from_quat(j.axis_frame_quat, scalar_first=True).as_matrix()
                      for j in self.joints]

    def __call__(self, values):
        """(point, Jacobian of the point in the joint values)."""
        rotation, position = np.eye(3), np.zeros(3)
        axes, origins = [], []
        for joint, origin, axis_frame in zip(self.joints, self._origins, self._axes):
            position = position + rotation @ joint.origin_xyz
            rotation = rotation @ origin
            if joint.type == "fixed":
                continue
            axes.append(rotation @ joint.axis)
            origins.append(position)
            value = values[len(axes) - 1]
            if joint.type == "prismatic":
                position = position + axes[-1] * value
            else:
                c, s = np.cos(value), np.sin(value)
                spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                rotation = rotation @ axis_frame @ spin @ axis_frame.T
        point = position + rotation @ self.point
        jacobian = np.column_stack([
            axis if joint.type == "prismatic" else np.cross(axis, point - at)
            for joint, axis, at in zip(self.movable, axes, origins)])
        return point, jacobian


def least_squares_distance(chain, target, starts, seed, enough):
    """Smallest |point - target| found by bounded least squares from random starts.

    Stops early once below ``enough``.
    """
    rng = np.random.default_rng(seed)
    best = np.inf
    for _ in range(starts):
        start = rng.uniform(chain.lower, chain.upper)
        fit = least_squares(lambda v: chain(v)[0] - target, start, jac=lambda v: chain(v)[1],
                            bounds=(chain.lower, chain.upper), method="dogbox", xtol=1e-10,
                            ftol=1e-10, gtol=1e-10, max_nfev=100)
        best = min(best, float(np.linalg.norm(fit.fun)))
        if best < enough:
            break
    return best


_chain = None


def _start_checker(robot, link, point):
    global _chain
    _chain = ChainPoint(load_robot(robot), link, point)


def _check(args):
    target, starts, seed, enough = args
    return least_squares_distance(_chain, target, starts, seed, enough)


def cross_check(targets, enough, robot, link, point, starts, workers):
    """Least-squares distance of every target, in ``workers`` processes."""
    with concurrent.futures.ProcessPoolExecutor(workers, initializer=_start_checker,
                                                initargs=(robot, link, point)) as pool:
        jobs = [(t, starts, i, e) for i, (t, e) in enumerate(zip(targets, enough))]
        return np.array(list(pool.map(_check, jobs, chunksize=16)))


def contradiction(reach_map):
    """Per sample, the least-squares distance below which its status would be wrong.

    A proved distance bound, or CERTIFICATE_CONTRADICTED for a certificate, for red
    samples; REACHED (it is reachable after all) for the others.
    """
    statuses = np.array(reach_map.statuses)
    bounds = np.where(np.isnan(reach_map.distance_bounds), CERTIFICATE_CONTRADICTED,
                      reach_map.distance_bounds)
    return np.where(statuses == "infeasible", bounds, REACHED)


def percent(part, whole):
    return f"{100.0 * part / whole:.2f}%" if whole else "n/a"


def fig14_rows(paths):
    """Table rows comparing the SDP calls of each path's reachable samples ({name: map})."""
    rows = []
    for name, reach_map in paths.items():
        summary = reach_map.summary()
        calls = reach_map.sdp_calls[np.array(reach_map.statuses) == "converged"]
        methods = ", ".join(f"{method} {count}" for method, count in
                            summary["methods"].items() if count)
        counts = summary["counts"]
        rows += [
            f"| {name}, {summary['samples']} samples: reachable within {FEW_SDP_CALLS} SDP "
            f"calls (Fig. 14) | {percent(np.sum(calls <= FEW_SDP_CALLS), len(calls))} | "
            f"{100 * PAPER['within_5']:.2f}% | |",
            f"| {name}: SDP calls of reachable samples, median / mean / max | "
            f"{np.median(calls):g} / {np.mean(calls):.2f} / {np.max(calls)} | - | |",
            f"| {name}: green / red / blue; decided by | {counts['converged']} / "
            f"{counts['infeasible']} / {counts['not_converged']}; {methods} | - | |",
            f"| {name}: time per IK, wall / CPU median (ms); wall time of all (s) | "
            f"{1e3 * summary['median_ik_seconds']:.1f} / "
            f"{1e3 * summary['median_ik_cpu_seconds']:.1f}; "
            f"{summary['wall_seconds']:.1f} | mean {1e3 * PAPER['seconds']:.0f} | |",
        ]
    return rows


def report(args, job, point, reach_map, distances, fig14, load, elapsed):
    """Return the markdown section; ``distances`` are the unsolved samples', in order.

    ``fig14`` maps the name of each Fig. 14 path to its map.
    """
    summary = reach_map.summary()
    counts, total = summary["counts"], summary["samples"]
    statuses = np.array(reach_map.statuses)
    unsolved = statuses[statuses != "converged"]
    red = unsolved == "infeasible"
    red_distances = distances[red]
    thresholds = contradiction(reach_map)[statuses != "converged"][red]
    contradicted = int(np.sum(red_distances < thresholds))
    red_within = int(np.sum(red_distances < REACHED))
    bounds = reach_map.distance_bounds[statuses != "converged"][red]
    tightness = (bounds / red_distances)[np.isfinite(bounds)]
    blue_reached = int(np.sum(distances[unsolved == "not_converged"] < REACHED))
    spread = " / ".join(f"{v:.4f}" for v in np.percentile(tightness, [0, 50, 100])) \
        if len(tightness) else "n/a"
    calls = reach_map.sdp_calls[statuses == "converged"]
    methods = ", ".join(f"{method} {count}" for method, count in summary["methods"].items()
                        if count)
    fig14_samples = {m.summary()["samples"] for m in fig14.values()}
    median_ms = 1e3 * summary["median_ik_seconds"]
    command = "PYTHONPATH=. .venv/bin/python bench/bench_reachability.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:])
    centre = ", ".join(f"{v:g}" for v in job.box_center)
    verdict = {True: "met", False: "**missed**"}
    lines = [
        "## Reachability map: Fig. 13-14 (Section 4.2)",
        "",
        f"Command: `{command.strip()}`  ",
        f"Date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; "
        f"machine: {machine_text(ROOT)}.  ",
        f"Load average at start {load[0]:.2f}, at end {load[1]:.2f} (other jobs share the "
        f"2 cores: wall times are inflated, CPU times are the workers' own). Run time "
        f"{elapsed:.0f} s.",
        "",
        f"The palm centre (the centre of the `palm` collision box, {point.tolist()} in "
        f"the palm frame) of the shipped 15-joint IRB140 + Robotiq 3-finger model must "
        f"reach each of {total} samples drawn uniformly (seed {job.seed}) from the "
        f"{job.box_size:g} m cube centred at ({centre}) in the base frame: x from "
        f"{job.box_center[0] - job.box_size / 2:g} to {job.box_center[0] + job.box_size / 2:g}"
        f" m in front of the base, z from {job.box_center[2] - job.box_size / 2:g} to "
        f"{job.box_center[2] + job.box_size / 2:g} m. The cube straddles the outer "
        "workspace boundary (the palm centre reaches at most 0.97 m from the shoulder, "
        "0.352 m above the base). Only the arm joints move the palm, and joint6's axis "
        "passes 3e-7 m from the palm centre, so joint6 stays at 0 and out of the SDP: "
        "the SDP holds the maximal coordinates of joints 1-5 (5 PSD blocks of size <= 7) "
        f"and is built once per worker; {job.workers} worker processes. Before any SDP a "
        "target beyond the chain's reach bound (the link lengths from the circle joint1 "
        "sweeps joint2's origin along) is proved unreachable, and the target rows are "
        "polished in joint space from the rest posture; the loose first relaxation's "
        "point and draws about it seed the polish next, Algorithm 1 comes last. Green = "
        "`converged` and confirmed by yourdfpy forward kinematics to 1e-4 m within the "
        "joint limits; red = proved unreachable: by the reach bound, or the relaxed "
        "minimum distance to the target exceeds twice joint6's offset plus 1e-6 m (where "
        "no joint is left out, an infeasible relaxation with its Farkas certificate "
        "re-checked is proof enough); blue = undecided.",
        "",
        f"On this default path the reachable samples need no SDP, and Fig. 14's "
        f"statistic is trivial. The first {'/'.join(map(str, sorted(fig14_samples)))} "
        f"samples (same seed: the {total} above are the first of them) are therefore "
        "solved again, without the least-squares cross-check, on two more paths: "
        "*relaxation first* (`IkOptions(local_first=False)`, `--relaxation-first`: the "
        "paper's order, the relaxation before any local solve; the loose first "
        "relaxation's point then seeds the joint-space polish, Algorithm 1 comes last) "
        "and *Algorithm 1 alone* (`IkOptions(polish=False)`: no polish at all, the "
        "paper's method and the statistic its Fig. 14 counts; the reach bound still "
        "proves far targets without an SDP). The 'decided by' rows count "
        "`IkResult.method`.",
        "",
        "| quantity | this implementation | paper (MOSEK, Intel i7) | goal |",
        "|---|---|---|---|",
        f"| reachable (green) | {counts['converged']} ({percent(counts['converged'], total)})"
        " | - | |",
        f"| proved unreachable (red) | {counts['infeasible']} "
        f"({percent(counts['infeasible'], total)}) | - | |",
        f"| undecided (blue) | {counts['not_converged']} "
        f"({percent(counts['not_converged'], total)}) | a thin layer | < 2%: "
        f"{verdict[counts['not_converged'] < GOALS['undecided'] * total]} |",
        f"| default path: reachable solved within {FEW_SDP_CALLS} SDP calls (0 included) | "
        f"{percent(np.sum(calls <= FEW_SDP_CALLS), len(calls))} | - | |",
        f"| default path: decided by (`IkResult.method`) | {methods} | - | |",
        f"| reachable samples that needed no SDP / red samples proved without one | "
        f"{int(np.sum(calls == 0))} / "
        f"{int(np.sum((statuses == 'infeasible') & (reach_map.sdp_calls == 0)))} | - | |",
        f"| SDP calls of reachable samples: median / mean / max | "
        f"{np.median(calls):g} / {np.mean(calls):.2f} / {np.max(calls)} | - | |",
        f"| time per IK, wall: median / mean (ms) | {median_ms:.1f} / "
        f"{1e3 * summary['mean_ik_seconds']:.1f} | mean {1e3 * PAPER['seconds']:.0f} | "
        f"median < 25 ms: {verdict[median_ms < GOALS['median_ms']]} |",
        f"| time per IK, CPU: median / mean (ms) | "
        f"{1e3 * summary['median_ik_cpu_seconds']:.1f} / "
        f"{1e3 * np.mean(reach_map.cpu_seconds):.1f} | - | |",
        f"| wall ÷ CPU time of an IK: median / max (1.0 = never descheduled) | "
        f"{np.median(reach_map.seconds / reach_map.cpu_seconds):.2f} / "
        f"{np.max(reach_map.seconds / reach_map.cpu_seconds):.2f} | - | |",
        f"| wall time of all {total} samples, {job.workers} workers (s) | "
        f"{summary['wall_seconds']:.1f} | - | 10000 in < 240 s: "
        f"{verdict[summary['wall_seconds'] * 10000 / total < GOALS['wall_s']]} |",
        f"| red samples a least-squares IK ({args.starts} starts) gets closer to than "
        f"proved (than {CERTIFICATE_CONTRADICTED:g} m for a certificate) | "
        f"{contradicted} of {len(red_distances)} | - | 0: {verdict[contradicted == 0]} |",
        f"| red samples' least-squares distance: min / median (m) | "
        f"{np.min(red_distances, initial=np.inf):.2e} / "
        f"{np.median(red_distances) if len(red_distances) else float('nan'):.2e} | - | |",
        f"| red samples within {REACHED:g} m of a least-squares posture | {red_within} | - "
        "| |",
        f"| proved distance ÷ least-squares distance, {len(tightness)} red samples with a "
        f"distance proof: min / median / max | "
        f"{spread} | - "
        "| <= 1 |",
        f"| blue samples a least-squares IK reaches | {blue_reached} of {counts['not_converged']}"
        " | - | |",
        *fig14_rows(fig14),
        "",
        "![Fig. 13](bench/out/fig13_reachability.png) "
        "![Fig. 14, Algorithm 1 alone](bench/out/fig14_sdp_calls.png) "
        "![Fig. 14, relaxation first](bench/out/fig14_relaxation_first.png)",
    ]
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10000)
    parser.add_argument("--fig14-samples", type=int,
                        help="samples of the Fig. 14 paths (default: --samples)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--starts", type=int, default=8,
                        help="least-squares starts per cross-checked sample")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"),
                        help="markdown file whose section is rewritten; '-' prints only")
    parser.add_argument("--figures", default=str(ROOT / "bench" / "out"),
                        help="directory of the PNGs; '-' writes none")
    args = parser.parse_args()
    job = ReachabilityJob(samples=args.samples, box_center=BOX_CENTER, box_size=BOX_SIZE,
                          seed=args.seed, workers=args.workers)
    load_start, start = os.getloadavg()[0], time.perf_counter()
    reach_map = run_reachability(job, ProgressBar())
    print(reach_map.summary(), file=sys.stderr)
    fig14 = {}
    for name, options in FIG14_PATHS.items():
        print(f"Fig. 14 path: {name}", file=sys.stderr)
        fig14[name] = run_reachability(
            dataclasses.replace(job, samples=args.fig14_samples or args.samples,
                                options=options), ProgressBar())
    unsolved = np.array(reach_map.statuses) != "converged"
    robot = load_robot(job.robot)
    link, point, _ = resolve_link(robot, job.link, job.point)
    print(f"cross-checking {int(np.sum(unsolved))} samples by least squares",
          file=sys.stderr)
    distances = cross_check(reach_map.targets[unsolved], contradiction(reach_map)[unsolved],
                            job.robot, link, point, args.starts, args.workers)
    section = report(args, job, point, reach_map, distances, fig14,
                     (load_start, os.getloadavg()[0]), time.perf_counter() - start)
    print(section)
    if args.figures != "-":
        figures = Path(args.figures)
        figures.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as scratch:
            write_outputs(reach_map, job, scratch)
            shutil.copy(Path(scratch) / SCATTER_NAME, figures / "fig13_reachability.png")
            for name, png in [("Algorithm 1 alone", "fig14_sdp_calls.png"),
                              ("relaxation first", "fig14_relaxation_first.png")]:
                write_outputs(fig14[name], job, scratch)
                shutil.copy(Path(scratch) / HISTOGRAM_NAME, figures / png)
    if args.out != "-":
        write_section(args.out, "reachability", section)


if __name__ == "__main__":
    main()
