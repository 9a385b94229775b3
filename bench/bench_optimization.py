#!/usr/bin/env python3
"""Grasp optimisation, Section 4.3 of Dai, Majumdar, Tedrake 2015 (Fig. 15-23).

* Fig. 15-17: 3 contacts on a unit sphere (mu = 0.5, 4-edge cones), bilinear alternation
  (Algorithm 2). The best 3-contact grasp of that sphere is worked out independently: the
  symmetric candidate (120 degrees apart on a great circle, one edge of each pyramid across
  the circle) and a differential-evolution search of the exact Q1 (qhull) over all nine
  contact angles, polished by Nelder-Mead.
* Fig. 18-20: 3 contacts on a diamond (a brilliant-cut polyhedron, 25 facets), binary
  search (Algorithm 3); the facets the contacts lie on are listed before and after.
* Fig. 21-23: the IRB140 + 3-finger hand on the 4 cm can of
  config/robot_cylinder_linearized.yaml, bilinear alternation from a grasp near its +y tip:
  plan() on the same can cut to its tip half (y in [0, 0.1]), then optimize() on the
  whole can from that grasp. Where the contacts sit along the can's axis is listed.

Writes the grasp pictures and Q1 histories to bench/out/ and the table to BENCHMARKS.md
between the optimization markers.

    PYTHONPATH=. .venv/bin/python bench/bench_optimization.py [--iterations N] [--out FILE]
"""

import argparse
import os
import shlex
import sys
import time
import copy
from pathlib import Path

from benchmarks_file import cpu_model, write_section
import numpy as np
import yaml
from scipy.optimize import differential_evolution, minimize
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.grasp.quality import (canonical_cone_edges, exact_q1, linearized_cone_edges,
                                         primitive_wrenches)
from grasp_bmi_ros.planner import plan, problem_from_dict
from grasp_bmi_ros.planner.optimization import optimize
from grasp_bmi_ros.plot_history import plot_q1_history
from grasp_bmi_ros.plotting import plot_grasp

ROOT = Path(__file__).resolve().parents[1]
MU, EDGES = 0.5, 4
SPHERE = {"object": {"type": "sphere", "radius": 1.0}, "contacts": 3,
          "friction_coefficient": MU, "cone": "linearized", "cone_edges": EDGES}
PAPER_SPHERE_SECONDS, PAPER_DIAMOND_SECONDS, PAPER_ROBOT_SECONDS = 172.0, 3600.0, 1200.0
GOAL_SPHERE_SECONDS, GOAL_DIAMOND_SECONDS, GOAL_ROBOT_SECONDS = 17.0, 360.0, 120.0


def diamond():
    """Return config/diamond.yaml: a brilliant-like cut (girdle, turned table, culet)."""
    return yaml.safe_load((ROOT / "config" / "diamond.yaml").read_text())


# The best 3-contact grasp of the diamond we know of, on facets 0, 9, 11: found by a
# differential-evolution search of the exact Q1 over all facet triples (33 minutes, not
# rerun here). Points in the diamond's frame; spin of each pyramid about its normal.
DIAMOND_REFERENCE_POINTS = [[-0.15838, -0.06621, -0.73277], [0.69593, -0.58333, 0.05401],
                            [0.07989, 0.90420, 0.05423]]
DIAMOND_REFERENCE_SPINS = [0.3936, 1.5134, 0.8443]


def diamond_reference_q1(problem):
    """Exact Q1 of DIAMOND_REFERENCE_*, snapped onto the facets: the edges R_n Rz(s) e_0."""
    points, normals = problem.object.shape.project(np.array(DIAMOND_REFERENCE_POINTS))
    base = canonical_cone_edges(MU, EDGES)
    edges = [(Rotation.align_vectors([n], [[0.0, 0.0, 1.0]])[0]
              * Rotation.from_euler("z", s)).apply(base)
             for n, s in zip(normals, DIAMOND_REFERENCE_SPINS)]
    return exact_q1(primitive_wrenches(points, edges, np.zeros(3))).value


def robot_can():
    """Return the Fig. 21 can (linearized cones), and the can cut to its +y tip half."""
    data = yaml.safe_load((ROOT / "config" / "robot_cylinder_linearized.yaml").read_text())
    tip = copy.deepcopy(data)
    centre = tip["object"]["position"]
    tip["object"].update(height=0.5 * data["object"]["height"],
                         position=[centre[0], centre[1] + 0.25 * data["object"]["height"],
                                   centre[2]])
    tip["attempts"] = 3
    return data, tip


def axial_positions(problem, result):
    """Each contact's coordinate along the can's axis (its local z), in metres."""
    return problem.object.pose.to_local([c.position for c in result.contacts])[:, 2]


# -- the best 3-contact grasp of the sphere, independently of the SOS machinery ----------

def symmetric_q1():
    """Exact Q1 of 3 contacts 120 degrees apart on the equator, an edge along z each."""
    angles = 2 * np.pi * np.arange(3) / 3
    points = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(3)])
    edges = [linearized_cone_edges(p, MU, EDGES, first_tangent=[0.0, 0.0, 1.0])
             for p in points]
    return exact_q1(primitive_wrenches(points, edges, np.zeros(3))).value


def _sphere_grasp(angles):
    """Contact i at polar/azimuth (t, p), its pyramid turned by s about the normal."""
    base = canonical_cone_edges(MU, EDGES)
    points, edges = [], []
    for t, p, s in angles.reshape(3, 3):
        rotation = Rotation.from_euler("ZYZ", [p, t, s])  # takes +z to the contact
        points.append(rotation.apply([0.0, 0.0, 1.0]))
        edges.append(rotation.apply(base))
    return np.array(points), edges


def searched_q1(seed=0):
    """Differential evolution of the exact Q1 over all 9 angles, then Nelder-Mead."""
    def negative_q1(angles):
        points, edges = _sphere_grasp(angles)
        return -exact_q1(primitive_wrenches(points, edges, np.zeros(3))).value

    bounds = [(0.0, np.pi), (0.0, 2 * np.pi), (0.0, 2 * np.pi)] * 3
    rough = differential_evolution(negative_q1, bounds, seed=seed, maxiter=200, popsize=15,
                                   tol=1e-10, polish=False)
    fine = minimize(negative_q1, rough.x, method="Nelder-Mead",
                    options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
    return -fine.fun, _angles_between(_sphere_grasp(fine.x)[0])


def _angles_between(points):
    unit = points / np.linalg.norm(points, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip([unit[i] @ unit[(i + 1) % 3] for i in range(3)],
                                        -1, 1)))


# -- runs ----------------------------------------------------------------------------------

def run(name, data, method, iterations, figures, start_data=None):
    """Optimise; the start is plan()'s grasp of ``start_data`` (default: of ``data``)."""
    problem = problem_from_dict(data, base_dir=ROOT / "config")
    start_problem = problem if start_data is None else problem_from_dict(
        start_data, base_dir=ROOT / "config")
    initial = plan(start_problem)
    start = time.perf_counter()
    result = optimize(problem, method, iterations, start=initial)
    seconds = time.perf_counter() - start
    if figures:
        figures.mkdir(parents=True, exist_ok=True)
        plot_grasp(problem, initial, figures / f"optimization_{name}_initial.png")
        plot_grasp(problem, result, figures / f"optimization_{name}_optimized.png")
        plot_q1_history(result.history, figures / f"optimization_{name}_q1.png",
                        title=f"{name}, {method}: Q1 per iteration")
    return problem, initial, result, seconds


def facets_of(problem, result):
    """Index of the facet each contact lies on (its normal matches the facet's)."""
    normals = problem.object.pose.vector_to_local([c.normal for c in result.contacts])
    facet_normals = np.array([f.normal for f in problem.object.shape.facets])
    return [int(np.argmax(facet_normals @ n)) for n in normals]


def machine():
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{cpu_model()}, {os.cpu_count()} CPUs, load average {load:.1f} at the end of the run"


def _millimetres(values):
    return ", ".join(f"{1e3 * v:.0f}" for v in values)


def _degrees(result):
    return ", ".join(f"{a:.1f}" for a in _angles_between(
        np.array([c.position for c in result.contacts])))


def table(sphere, diamond_run, diamond_alternation, robot, reference, searched, command):
    _, s_initial, s, s_seconds = sphere
    d_problem, d_initial, d, d_seconds = diamond_run
    _, _, a, a_seconds = diamond_alternation
    r_problem, r_initial, r, r_seconds = robot
    best, angles = searched
    gap = 1 - s.q1_lower_bound / s.q1
    rows = [("3 contacts, unit sphere (Fig. 15-17)", "alternation", s, s_seconds,
             f"{PAPER_SPHERE_SECONDS:.0f} s", f"< {GOAL_SPHERE_SECONDS:.0f} s"),
            ("3 contacts, diamond, 25 facets (Fig. 18-20)", "binary search", d, d_seconds,
             f"~{PAPER_DIAMOND_SECONDS / 60:.0f} min", f"< {GOAL_DIAMOND_SECONDS / 60:.0f} min"),
            ("the same diamond, for comparison", "alternation", a, a_seconds, "-", "-"),
            ("IRB140 + 3-finger hand, 4 cm can (Fig. 21-23)", "alternation", r, r_seconds,
             f"~{PAPER_ROBOT_SECONDS / 60:.0f} min", f"< {GOAL_ROBOT_SECONDS / 60:.0f} min")]
    lines = [
        "## Grasp optimization (Section 4.3, Fig. 15-23)", "",
        f"`{command}` on {machine()}. Paper: MOSEK on an Intel i7.", "",
        "| experiment | method | iterations | SDP calls | time | paper | goal "
        "| Q1 start -> end | SOS bound (end) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, method, result, seconds, paper, goal in rows:
        lines.append(f"| {name} | {method} | {len(result.history) - 1} | {result.sdp_calls} "
                     f"| {seconds:.1f} s | {paper} | {goal} "
                     f"| {result.initial_q1:.4f} -> {result.q1:.4f} "
                     f"| {result.q1_lower_bound:.4f} |")
    lines += [
        "",
        f"Best 3-contact grasp of the sphere (mu {MU}, {EDGES}-edge cones): the symmetric "
        f"candidate (120 degrees apart on a great circle, an edge of each pyramid across "
        f"it) has exact Q1 {reference:.6f}; differential evolution of the exact Q1 over all "
        f"nine contact angles, polished by Nelder-Mead, finds {best:.6f} with the contacts "
        f"{', '.join(f'{a:.2f}' for a in angles)} degrees apart.", "",
        f"Sphere: the final exact Q1 is {100 * s.q1 / max(reference, best):.1f}% of the best "
        f"(goal: within 2%); the SOS bound is {100 * gap:.1f}% below the exact Q1 (goal: "
        f"within 10%); the contacts are {_degrees(s)} degrees apart (start: "
        f"{_degrees(s_initial)}).", "",
        f"Diamond: contact facets {facets_of(d_problem, d_initial)} at the start, "
        f"{facets_of(d_problem, d)} at the end of the binary search, "
        f"{facets_of(d_problem, a)} at the end of the alternation. The best grasp we know "
        f"of (facets 0, 9, 11, from a 33-minute differential-evolution search over facet "
        f"triples, not rerun here) has exact Q1 {diamond_reference_q1(d_problem):.4f}: "
        f"the binary search ends at {100 * d.q1 / diamond_reference_q1(d_problem):.0f}% "
        f"of it, the alternation at {100 * a.q1 / diamond_reference_q1(d_problem):.0f}%.", "",
        f"Robot: the contacts sit at {_millimetres(axial_positions(r_problem, r_initial))} mm "
        f"along the can's axis at the start (centroid "
        f"{1e3 * np.mean(axial_positions(r_problem, r_initial)):.0f} mm from the middle) and "
        f"at {_millimetres(axial_positions(r_problem, r))} mm after optimisation (centroid "
        f"{1e3 * np.mean(axial_positions(r_problem, r)):.0f} mm); the can spans +-100 mm. "
        f"Posture verified by forward kinematics (yourdfpy): "
        f"{r.verification.get('posture')}.", "",
        "Times are optimize() alone, from the start grasp (its plan() is not counted). "
        "Pictures: bench/out/optimization_{sphere,diamond,robot}_{initial,optimized,q1}.png.",
    ]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20,
                        help="alternation iterations on the sphere (default %(default)s)")
    parser.add_argument("--search-iterations", type=int, default=8,
                        help="bisection steps on the diamond (default %(default)s)")
    parser.add_argument("--diamond-iterations", type=int, default=60,
                        help="alternation iterations on the diamond (default %(default)s)")
    parser.add_argument("--robot-iterations", type=int, default=40,
                        help="alternation iterations on the robot's can (default %(default)s)")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"),
                        help="markdown file whose optimization section is rewritten ('-': none)")
    parser.add_argument("--figures", default=str(ROOT / "bench" / "out"),
                        help="folder for the pictures ('-': none)")
    args = parser.parse_args(argv)
    figures = None if args.figures == "-" else Path(args.figures)
    command = "PYTHONPATH=. .venv/bin/python bench/bench_optimization.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    sphere = run("sphere", SPHERE, "alternation", args.iterations, figures)
    diamond_run = run("diamond", diamond(), "binary-search", args.search_iterations, figures)
    alternation = run("diamond_alternation", diamond(), "alternation",
                      args.diamond_iterations, None)
    can, tip = robot_can()
    robot = run("robot", can, "alternation", args.robot_iterations, figures, start_data=tip)
    body = table(sphere, diamond_run, alternation, robot, symmetric_q1(), searched_q1(),
                 command.strip())
    print(body)
    if args.out != "-":
        write_section(args.out, "optimization", body)


if __name__ == "__main__":
    main()
