#!/usr/bin/env python3
"""Grasp optimisation, Section 4.3 of Dai, Majumdar, Tedrake 2015 (Fig. 15-23).

* Fig. 15-17: 3 contacts on a unit sphere (mu = 0.5, 4-edge cones), bilinear alternation
  (Algorithm 2). The best 3-contact grasp of that sphere is worked out independently: the
  symmetric candidate (120 degrees apart on a great circle, one edge of each pyramid across
  the circle) and a differential-evolution search of the exact Q1 (qhull) over all nine
  contact angles, polished by Nelder-Mead.
* Fig. 18-20: 3 contacts on a diamond (a brilliant-cut polyhedron, 25 facets), binary
  search (Algorithm 3) and alternation from several start seeds and problem seeds; the
  facets the contacts lie on are listed before and after.
* The same on config/pebble.yaml (24 facets, no symmetry) and on the torus mesh of
  config/torus.yaml (64 facets, 4 contacts, here on 4-edge pyramids), whose reference
  grasps come from bench/reference_q1.py (stored in bench/references/).
* Fig. 21-23: the IRB140 + 3-finger hand on the 4 cm can of
  config/robot_cylinder_linearized.yaml (its wrench weights, and the identity), both
  algorithms from a grasp near its +y tip: plan() on the same can cut to its tip half
  (y in [0, 0.1]), then optimize() on the whole can from that grasp. Where the contacts
  sit along the can's axis is listed. Its own section (optimization-robot markers).
* The same hand on config/robot_box.yaml: plan() (facets first), then both algorithms
  from its grasp, against robot-free differential-evolution references
  (``robot_box_reference``). Its own section (optimization-robot-box markers).

Writes the grasp pictures and Q1 histories to bench/out/ and the tables to BENCHMARKS.md
between the optimization and optimization-robot markers. ``--only robot`` runs (and
rewrites) the robot's sections alone, ``--only robot-box`` the box's, ``--only objects``
the rest.

    PYTHONPATH=. .venv/bin/python bench/bench_optimization.py [--only robot|robot-box|objects]
        [--out FILE]
"""

import argparse
import json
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
from grasp_bmi_ros.planner import facet_search, plan, problem_from_dict
from grasp_bmi_ros.planner.optimization import optimize
from grasp_bmi_ros.plot_history import plot_q1_history
from grasp_bmi_ros.plotting import plot_grasp

ROOT = Path(__file__).resolve().parents[1]
MU, EDGES = 0.5, 4
SPHERE = {"object": {"type": "sphere", "radius": 1.0}, "contacts": 3,
          "friction_coefficient": MU, "cone": "linearized", "cone_edges": EDGES}


def diamond():
    """Return config/diamond.yaml: a brilliant-like cut (girdle, turned table, culet)."""
    return yaml.safe_load((ROOT / "config" / "diamond.yaml").read_text())


# The best 3-contact grasp of the diamond we know of, on facets 0, 9, 11: found by a
# differential-evolution search of the exact Q1 (qhull, no SOS) over all facet triples
# (33 minutes, not rerun here), independently of the optimiser. Points in the diamond's
# frame; spin of each pyramid about its normal.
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


def pebble():
    """Return config/pebble.yaml: 24 triangular facets, no symmetry."""
    return yaml.safe_load((ROOT / "config" / "pebble.yaml").read_text())


def torus():
    """Return config/torus.yaml on 4-edge pyramids (the facet search's cones)."""
    data = yaml.safe_load((ROOT / "config" / "torus.yaml").read_text())
    return {**data, "cone": "linearized", "cone_edges": 4}


def stored_reference(name, data):
    """Exact Q1 (quality.exact_q1) of bench/references/NAME.json, and the file's record.

    The grasps of bench/reference_q1.py (run outside this bench, independently of the
    optimiser): world points and cone edges; the Q1 is recomputed here by the package.
    """
    record = json.loads((ROOT / "bench" / "references" / f"{name}.json").read_text())
    problem = problem_from_dict(data, base_dir=ROOT / "config")
    wrenches = primitive_wrenches(np.array(record["points"]),
                                  [np.array(e) for e in record["edges"]],
                                  problem.object.pose.position)
    return exact_q1(wrenches, problem.wrench_weights).value, record


def robot_can(config="robot_cylinder_linearized.yaml"):
    """Return the Fig. 21 can (linearized cones), and the can cut to its +y tip half."""
    data = yaml.safe_load((ROOT / "config" / config).read_text())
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

def run(name, data, method, iterations, figures, seed=0, problem_seed=None):
    """Optimise from plan()'s grasp of ``data`` with ``seed`` (or the next that converges).

    ``problem_seed``: the problem's own seed during optimize() (default: the file's).
    Returns (problem, start, result, wall seconds, start seed, CPU seconds).
    """
    problem = problem_from_dict(data if problem_seed is None else {**data, "seed": problem_seed},
                                base_dir=ROOT / "config")
    initial = None
    for attempt in range(seed, seed + 6):
        initial = plan(problem_from_dict({**data, "seed": attempt},
                                         base_dir=ROOT / "config"))
        if initial.status == "converged":
            break
    start, cpu = time.perf_counter(), time.process_time()
    result = optimize(problem, method, iterations, start=initial)
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    if figures:
        figures.mkdir(parents=True, exist_ok=True)
        plot_grasp(problem, initial, figures / f"optimization_{name}_initial.png")
        plot_grasp(problem, result, figures / f"optimization_{name}_optimized.png")
        plot_q1_history(result.history, figures / f"optimization_{name}_q1.png",
                        title=f"{name}, {method}: Q1 per iteration")
    return problem, initial, result, seconds, attempt, cpu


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


def table(runs, reference, searched, stored, command):
    """Return the section's markdown.

    ``runs``: (experiment, method, problem seed, reference, ``run()``'s tuple);
    ``stored``: name -> ``stored_reference()``.
    """
    best, angles = searched
    lines = [
        "## Grasp optimization (Section 4.3, Fig. 15-20)", "",
        f"`{command}` on {machine()}. Paper: MOSEK on an Intel i7 (sphere 172 s, diamond "
        "~1 h, robot ~20 min).", "",
        "Each row starts from plan()'s grasp with the given start seed; 'problem seed' is "
        "the problem's own seed during optimize(). 'reference' is the best grasp an "
        "independent search found (below); '% ref' is the end Q1 over it. With nonlinear "
        "cones Q1 is the bracket [q1, q1_upper] of the true circular cones. Times: wall and "
        "CPU (process) of optimize() alone.", "",
        "| experiment | method | problem seed | start seed | iterations | SDP calls | wall "
        "| CPU | Q1 start -> end | SOS bound (end) | reference | % ref |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, method, problem_seed, ref, (_, _, result, seconds, seed, cpu) in runs:
        end = f"{result.q1:.4f}"
        if result.q1_upper is not None:
            end = f"[{result.q1:.4f}, {result.q1_upper:.4f}]"
        share = "-" if ref is None else f"{100 * result.q1 / ref:.1f}%"
        lines.append(f"| {name} | {method} | {problem_seed} | {seed} "
                     f"| {len(result.history) - 1} | {result.sdp_calls} | {seconds:.1f} s "
                     f"| {cpu:.1f} s | {result.initial_q1:.4f} -> {end} "
                     f"| {result.q1_lower_bound:.4f} | {'-' if ref is None else f'{ref:.4f}'} "
                     f"| {share} |")
    diamond_runs = [run for name, _, _, _, run in runs if "diamond" in name]
    d_problem = diamond_runs[0][0]
    facets = "; ".join(f"start seed {seed}: {facets_of(problem, initial)} -> "
                       f"{facets_of(problem, result)}"
                       for problem, initial, result, _, seed, _ in diamond_runs)
    searches = sorted({run[2].message.split("facet search: ")[-1]
                       for _, _, _, _, run in runs if "facet search" in run[2].message})
    lines += [
        "",
        "References, each from a search independent of the optimiser (exact Q1 by qhull, "
        "no SOS, no BMI):",
        f"- Sphere (mu {MU}, {EDGES}-edge cones): the symmetric candidate (120 degrees apart "
        f"on a great circle, an edge of each pyramid across it) has exact Q1 {reference:.6f}; "
        "differential evolution of the exact Q1 over all nine contact angles, polished by "
        f"Nelder-Mead (run here), finds {best:.6f} with the contacts "
        f"{', '.join(f'{a:.2f}' for a in angles)} degrees apart. The nonlinear-cone sphere "
        "has the same reference: the best 4-edge-pyramid grasp, a lower bound of the best "
        "circular-cone grasp.",
        f"- Diamond: {diamond_reference_q1(d_problem):.4f}, on facets 0, 9, 11: a "
        "differential-evolution search of the exact Q1 (scipy, points on each facet and "
        "the pyramids' spins as its variables) over every facet triple, 33 minutes, "
        "run once outside this bench; its grasp is stored in the bench "
        "(DIAMOND_REFERENCE_*) and its exact Q1 recomputed here.",
        *[_reference_text(name, value, record) for name, (value, record)
          in stored.items()],
        "- An earlier pebble reference, differential evolution of the exact Q1 over the "
        "whole surface (each contact a ray from the centre moved onto the nearest "
        "admissible point; seeds 0 and 1, 120 generations, ~5 min), found 0.00837: below "
        "what the optimiser finds, so it showed nothing.", "",
        "End Q1 against the reference: " + "; ".join(_against(runs)) + ".", "",
        f"Diamond contact facets, start -> end: {facets}.", "",
        "On faceted objects both methods first run the facet search "
        "(grasp_bmi_ros/planner/facet_search.py: a branch and bound over groups of facets "
        "yields the facet assignments by a sound upper bound of their Q1; those whose bound "
        "is above the best so far are scored by Nelder-Mead on the exact Q1, at most "
        f"{facet_search.MAX_ASSIGNMENTS}; the best are climbed by Algorithm 2's steps and "
        "polished; binary search then bisects with climbs alone, no Algorithm 1) and return "
        "the verified grasp of best exact Q1 with its own SOS bound. The search never sees "
        "the start. Its counts ('highest bound left': no grasp on an unscored assignment "
        f"has a higher Q1): {'; '.join(searches)}.", "",
        "Times are optimize() alone, from the start grasp (its plan() is not counted). "
        "Pictures: "
        "bench/out/optimization_{sphere,diamond}_{initial,optimized,q1}.png. The robot's "
        "can (Fig. 21-23): the next section.",
    ]
    return "\n".join(lines)


def _against(runs):
    """Per experiment: its end Q1s over the reference, above or below it, said plainly."""
    ends = {}
    for name, _, _, ref, run in runs:
        ends.setdefault((name, ref), []).append(run[2].q1)
    lines = []
    for (name, ref), values in ends.items():
        low, high = (100 * (v / ref - 1) for v in (min(values), max(values)))
        where = "above" if low > 0 else "below" if high < 0 else "around"
        lines.append(f"{name}: {where} it ({low:+.1f}% to {high:+.1f}%)")
    return lines


def _reference_text(name, value, record):
    """Return the line on a reference of bench/reference_q1.py."""
    how = {"exhaustive": "every facet multiset optimised by Nelder-Mead from the corners' "
                         "mean, the best by that score again from random starts",
           "descent": "from random facet sets, each contact moved to the facet that "
                      "raises the Nelder-Mead optimum most, until no move helps"}
    return (f"- {name.capitalize()} ({record['config']}): {value:.5f} on facets "
            f"{record['facets']}: bench/reference_q1.py {name} ({how[record['method']]}; "
            f"its own contact parametrisation, pyramids and qhull Q1, no package optimiser "
            f"code; {record['tried']} {record['unit']}, {record['cpu_seconds'] / 60:.0f} min "
            "CPU), run once outside this bench; its grasp is stored in "
            f"bench/references/{name}.json and its exact Q1 recomputed here.")


def robot_start(tip, seed, tries=12):
    """plan() on the can's tip half from ``seed``; the next seeds while it does not converge."""
    for attempt in range(seed, seed + tries):
        initial = plan(problem_from_dict({**tip, "seed": attempt}, base_dir=ROOT / "config"))
        if initial.status == "converged":
            return initial, attempt
    raise SystemExit(f"no tip plan converged with seeds {seed}-{seed + tries - 1}")


def robot_run(data, initial, method, iterations, figures, name):
    """Optimise the can ``data`` from ``initial``; return (problem, initial, result, s, CPU s)."""
    problem = problem_from_dict(data, base_dir=ROOT / "config")
    wall, cpu = time.perf_counter(), time.process_time()
    result = optimize(problem, method, iterations, start=initial.to_dict())
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    if figures:
        figures.mkdir(parents=True, exist_ok=True)
        (figures / f"optimization_{name}.json").write_text(json.dumps(result.to_dict()))
        plot_grasp(problem, result, figures / f"optimization_{name}_optimized.png")
        plot_q1_history(result.history, figures / f"optimization_{name}_q1.png",
                        title=f"robot's can, {method}: Q1 per iteration")
    return problem, initial, result, wall, cpu


def robot_table(rows, seeds, command):
    """Return the robot section's markdown; ``rows``: (cones, weights, method, robot_run())."""
    lines = [
        "## Grasp optimization with the robot (Section 4.3, Fig. 21-23)", "",
        f"`{command}` on {machine()}. Paper: MOSEK on an Intel i7, ~20 min.", "",
        "The IRB140 + 3-finger hand on the 4 cm can of config/robot_cylinder_linearized.yaml "
        "(linearized cones) and config/robot_cylinder.yaml (nonlinear; its Q1 is the bracket "
        "[q1, q1_upper] of the circular cones); the can spans +-100 mm along its axis. "
        f"Start: plan() (seed {seeds[0]} linearized, {seeds[1]} nonlinear) on the can cut to "
        "its +y half, as the paper's Fig. 21 grasps the tip; re-verified on the whole can, "
        "whose Q1 (torques about its middle) is the start's. 'weights': 1/r^2 is "
        "wrench_weights [1, 1, 1, 2500, 2500, 2500] (torques against the can's radius r, "
        "robot_cylinder_linearized.yaml's), or the identity. Times: optimize() alone, wall "
        "and CPU (the machine is shared). "
        "'verified': force closure (LP/qhull) and the posture by forward kinematics "
        "(yourdfpy) with every link clear of the object and of the other links (FCL), as "
        "for plans; the SOS bound is never above the exact Q1.", "",
        "| cones | weights | method | iterations | SDP calls | time wall (CPU) "
        "| Q1 start -> end | SOS bound (end) | contacts along the axis, start -> end (mm) "
        "| centroid start -> end (mm) | verified |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cones, weights, method, (problem, initial, result, wall, cpu) in rows:
        start_axial = axial_positions(problem, initial)
        end_axial = axial_positions(problem, result)
        verified = bool(result.verification.get("posture")) and \
            not result.verification.get("reasons")
        end = f"{result.q1:.4f}"
        if result.q1_upper is not None:
            end = f"[{result.q1:.4f}, {result.q1_upper:.4f}]"
        lines.append(
            f"| {cones} | {weights} | {method} | {len(result.history) - 1} "
            f"| {result.sdp_calls} | {wall:.1f} s ({cpu:.1f} s) "
            f"| {result.initial_q1:.4f} -> {end} "
            f"| {result.q1_lower_bound:.4f} | {_millimetres(start_axial)} -> "
            f"{_millimetres(end_axial)} | {1e3 * np.mean(start_axial):.0f} -> "
            f"{1e3 * np.mean(end_axial):.0f} | {'yes' if verified else 'NO'} "
            f"(least clearance {1e3 * result.min_clearance:.2f} mm; FCL, to 0.1 mm) |")
    lines += [
        "",
        "The paper's Fig. 22 grasps the can's middle. With the identity a torque of 1 N m "
        "weighs like a force of 1 N, which no fingertip force on a 2 cm radius gives "
        "except through a long lever along the axis: that optimum spreads the contacts "
        "along the can. Results and pictures: "
        "bench/out/optimization_robot_{alternation,binary_search,identity,nonlinear}"
        "{.json,_optimized.png,_q1.png}.",
    ]
    return "\n".join(lines)


def surface_reference(data, seeds=(0, 1, 2), maxiter=150):
    """Best exact Q1 of differential evolution over the whole surface, then Nelder-Mead.

    The robot box's whole-surface reference. Independent of the optimiser and of its
    facet search: no facets are chosen and no SOS or BMI is used. Contact i is the ray
    from the object's centre at polar/azimuth (t, p) where it leaves the hull, moved to
    the nearest admissible point (``shape.project``), its pyramid turned by s about the
    normal; exact Q1 by qhull in the world frame. Returns (best Q1, its angles (t, p, s)
    per contact).
    """
    negative_q1 = _surface_q1(data)
    problem = problem_from_dict(data, base_dir=ROOT / "config")
    spin = 2 * np.pi / problem.cone_edges
    bounds = [(0.0, np.pi), (0.0, 2 * np.pi), (0.0, spin)] * problem.contacts
    best = None
    for seed in seeds:
        rough = differential_evolution(negative_q1, bounds, seed=seed, maxiter=maxiter,
                                       popsize=15, tol=1e-10, polish=False)
        fine = minimize(negative_q1, rough.x, method="Nelder-Mead",
                        options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 5000})
        if best is None or fine.fun < best.fun:
            best = fine
    return -best.fun, best.x.reshape(-1, 3)


def _surface_q1(data):
    """-Q1 of ``surface_reference``'s angles (t, p, s) per contact."""
    problem = problem_from_dict(data, base_dir=ROOT / "config")
    shape, pose = problem.object.shape, problem.object.pose
    planes, offsets = shape.halfspaces
    centre = shape.center
    base = canonical_cone_edges(problem.friction_coefficient, problem.cone_edges)

    def grasp(angles):
        t, p, s = angles.reshape(-1, 3).T
        rays = np.column_stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
        along = rays @ planes.T
        reach = np.where(along > 1e-12, (offsets - planes @ centre) / np.maximum(along, 1e-12),
                         np.inf).min(axis=1)
        points, normals = shape.project(centre + reach[:, None] * rays)
        edges = [(Rotation.align_vectors([n], [[0.0, 0.0, 1.0]])[0]
                  * Rotation.from_euler("z", spin)).apply(base) for n, spin in zip(normals, s)]
        return points, normals, edges

    def negative_q1(angles):
        points, _, edges = grasp(angles)
        wrenches = primitive_wrenches(pose.to_world(points),
                                      [pose.vector_to_world(e) for e in edges], pose.position)
        return -exact_q1(wrenches, problem.wrench_weights).value

    return negative_q1


def robot_box_reference(data, facets=None, seeds=(0, 1), maxiter=150):
    """Best robot-free exact Q1 on the box: differential evolution, then Nelder-Mead.

    Independent of the optimiser, its facet search and any SOS or BMI. Over the whole
    surface (``surface_reference``) when ``facets`` is None, or with contact i on facet
    ``facets[i]``: (a, b) in [-1, 1]^2 across the facet's box about its centroid, snapped
    into its admissible polygon, and a spin s. No posture can do better than the
    robot-free best over the admissible region (the same contacts and cones).
    """
    free = {key: value for key, value in data.items() if key != "robot"}
    if facets is None:
        return surface_reference(free, seeds, maxiter)[0]
    problem = problem_from_dict(free, base_dir=ROOT / "config")
    shape, pose = problem.object.shape, problem.object.pose
    base = canonical_cone_edges(problem.friction_coefficient, problem.cone_edges)
    frames = [Rotation.align_vectors([shape.facets[k].normal], [[0.0, 0.0, 1.0]])[0]
              for k in facets]
    spans = [np.abs((shape.facets[k].shrunk_polygon - shape.facets[k].centroid)
                    @ f.as_matrix()[:, :2]).max(axis=0) for k, f in zip(facets, frames)]

    def negative_q1(z):
        points, edges = [], []
        for (a, b, spin), k, frame, span in zip(z.reshape(-1, 3), facets, frames, spans):
            facet = shape.facets[k]
            guess = facet.centroid + frame.as_matrix()[:, :2] @ (np.array([a, b]) * span)
            points.append(shape.nearest_on_facet(k, guess))
            edges.append((frame * Rotation.from_euler("z", spin)).apply(base))
        wrenches = primitive_wrenches(pose.to_world(np.array(points)),
                                      [pose.vector_to_world(e) for e in edges], pose.position)
        return -exact_q1(wrenches, problem.wrench_weights).value

    bounds = [(-1.0, 1.0), (-1.0, 1.0), (0.0, 2 * np.pi / problem.cone_edges)] * len(facets)
    best = np.inf
    for seed in seeds:
        rough = differential_evolution(negative_q1, bounds, seed=seed, maxiter=maxiter,
                                       popsize=15, tol=1e-10, polish=False)
        fine = minimize(negative_q1, rough.x, method="Nelder-Mead",
                        options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 5000})
        best = min(best, fine.fun)
    return -best


def robot_box_rows(iterations, search_iterations, figures):
    """plan() and both algorithms on config/robot_box.yaml; return the table's rows."""
    data = yaml.safe_load((ROOT / "config" / "robot_box.yaml").read_text())
    problem = problem_from_dict(data, base_dir=ROOT / "config")
    wall, cpu = time.perf_counter(), time.process_time()
    planned = plan(problem)
    plan_times = (time.perf_counter() - wall, time.process_time() - cpu)
    if planned.status != "converged":
        raise SystemExit(f"plan on the box: {planned.status}: {planned.message}")
    rows = []
    for method, count in (("alternation", iterations), ("binary-search", search_iterations)):
        wall, cpu = time.perf_counter(), time.process_time()
        result = optimize(problem, method, count, start=planned.to_dict())
        times = (time.perf_counter() - wall, time.process_time() - cpu)
        if figures:
            name = f"robot_box_{method.replace('-', '_')}"
            figures.mkdir(parents=True, exist_ok=True)
            (figures / f"optimization_{name}.json").write_text(json.dumps(result.to_dict()))
            plot_grasp(problem, result, figures / f"optimization_{name}_optimized.png")
        rows.append((method, result, times))
    return data, problem, planned, plan_times, rows


def robot_box_table(data, problem, planned, plan_times, rows, command):
    """Return the box section's markdown (optimization-robot-box markers)."""
    surface = robot_box_reference(data)
    on_facets = {}
    lines = [
        "## Grasp optimization with the robot on a polyhedron (issue 14)", "",
        f"`{command}` on {machine()}.", "",
        "The IRB140 + 3-finger hand on the 5 x 12 x 5 cm box of config/robot_box.yaml "
        "(linearized cones, wrench_weights 1/0.025^2 on torques). plan() picks the "
        "fingers' facets first (README, 'A robot on a polyhedron'); optimize() starts "
        "from that plan. 'reference': the best robot-free grasp found by differential "
        "evolution and Nelder-Mead on the exact Q1 (qhull), no SOS, BMI or facet search: "
        "over the whole surface, and with the contacts on the result's facets. No posture "
        "can beat a robot-free grasp on the same region, so these are upper references "
        "(if the search found the optimum); what the hand reaches is below them. Times: "
        "wall and CPU (the machine is shared).", "",
        f"plan(): {planned.status} on facets {planned.contact_facets}, "
        f"{len(planned.facet_assignments)} assignments planned, {planned.sdp_calls} SDP "
        f"calls, {plan_times[0]:.1f} s ({plan_times[1]:.1f} s CPU), Q1 {planned.q1:.4f}.", "",
        "| method | iterations | SDP calls | time wall (CPU), optimize alone | plan + optimize "
        "CPU | Q1 start -> end | SOS bound (end) | facets start -> end | reference on those "
        "facets / whole surface | verified |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method, result, (wall, cpu) in rows:
        facets = tuple(facets_of(problem, result))
        if facets not in on_facets:
            on_facets[facets] = robot_box_reference(data, facets)
        verified = bool(result.verification.get("posture")) and \
            not result.verification.get("reasons")
        lines.append(
            f"| {method} | {len(result.history) - 1} | {result.sdp_calls} | {wall:.1f} s "
            f"({cpu:.1f} s) | {plan_times[1] + cpu:.1f} s | {result.initial_q1:.4f} -> "
            f"{result.q1:.4f} | {result.q1_lower_bound:.4f} | "
            f"{facets_of(problem, planned)} -> {list(facets)} | {on_facets[facets]:.4f} / "
            f"{surface:.4f} | {'yes' if verified else 'NO'} (least clearance "
            f"{1e3 * result.min_clearance:.2f} mm) |")
    searched = rows[0][1].message.split("facet search: ")[-1].split(";")[0]
    lines += ["", f"The alternation's facet search: {searched} (assignments its start's "
              "plan tried without a grasp are not planned again). Results and pictures: "
              "bench/out/optimization_robot_box_{alternation,binary_search}"
              "{.json,_optimized.png}."]
    return "\n".join(lines)


def main_robot_box(args, figures, command):
    """Run the box rows and rewrite their section."""
    body = robot_box_table(*robot_box_rows(args.robot_iterations,
                                           args.robot_search_iterations, figures), command)
    print(body)
    if args.out != "-":
        write_section(args.out, "optimization-robot-box", body)


def _seeds(text):
    """'plan:problem,...' pairs (problem seed optional, default 0)."""
    pairs = []
    for item in text.split(","):
        plan_seed, _, problem_seed = item.partition(":")
        pairs.append((int(plan_seed), int(problem_seed or 0)))
    return pairs


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20,
                        help="alternation iterations on the sphere (default %(default)s)")
    parser.add_argument("--search-iterations", type=int, default=2,
                        help="bisection steps on the polyhedra (default %(default)s)")
    parser.add_argument("--diamond-iterations", type=int, default=30,
                        help="alternation iterations on the polyhedra (default %(default)s)")
    parser.add_argument("--diamond-seeds", default="0,1,2,0:2",
                        help="start seed[:problem seed] of the polyhedra's alternation runs "
                             "(default %(default)s)")
    parser.add_argument("--search-seeds", default="0,1:2",
                        help="the same for binary search (default %(default)s)")
    parser.add_argument("--mesh-seeds", default="0,1,2",
                        help="the same for the torus mesh's alternation (default %(default)s)")
    parser.add_argument("--mesh-search-seeds", default="0",
                        help="the same for the torus mesh's binary search (default %(default)s)")
    parser.add_argument("--robot-iterations", type=int, default=40,
                        help="alternation iterations on the robot's can (default %(default)s)")
    parser.add_argument("--robot-search-iterations", type=int, default=3,
                        help="bisection steps on the robot's can (default %(default)s)")
    parser.add_argument("--robot-seed", type=int, default=6,
                        help="first plan() seed of the robot's tip start (default %(default)s)")
    parser.add_argument("--only", choices=("robot", "robot-box", "objects"),
                        help="run (and rewrite the sections of) the robot's can and box, the "
                             "box alone, or the rest")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"),
                        help="markdown file whose optimization section is rewritten ('-': none)")
    parser.add_argument("--figures", default=str(ROOT / "bench" / "out"),
                        help="folder for the pictures ('-': none)")
    args = parser.parse_args(argv)
    figures = None if args.figures == "-" else Path(args.figures)
    command = "PYTHONPATH=. .venv/bin/python bench/bench_optimization.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    if args.only not in ("objects", "robot-box"):
        main_robot(args, figures, command.strip())
    if args.only != "objects":
        main_robot_box(args, figures, command.strip())
    if args.only in ("robot", "robot-box"):
        return
    reference, searched = symmetric_q1(), searched_q1()
    sphere_best = max(reference, searched[0])
    nonlinear = {k: v for k, v in SPHERE.items() if k != "cone_edges"}
    nonlinear["cone"] = "nonlinear"
    runs = [("3 contacts, unit sphere (Fig. 15-17)", "alternation", 0, sphere_best,
             run("sphere", SPHERE, "alternation", args.iterations, figures)),
            ("the same sphere, nonlinear cones", "alternation", 0, sphere_best,
             run("sphere_nonlinear", nonlinear, "alternation", args.iterations, None))]
    objects = [("3 contacts, diamond, 25 facets (Fig. 18-20)", "diamond", diamond(),
                args.search_seeds, args.diamond_seeds),
               ("3 contacts, pebble, 24 facets", "pebble", pebble(), args.search_seeds,
                args.diamond_seeds),
               ("4 contacts, torus mesh, 64 facets, 4-edge pyramids", "torus", torus(),
                args.mesh_search_seeds, args.mesh_seeds)]
    faceted = []
    for title, name, data, search_seeds, seeds in objects:
        for index, (seed, problem_seed) in enumerate(_seeds(search_seeds)):
            faceted.append((title, "binary search", problem_seed, name,
                            run(name, data, "binary-search", args.search_iterations,
                                figures if index == 0 and name == "diamond" else None,
                                seed=seed, problem_seed=problem_seed)))
        for seed, problem_seed in _seeds(seeds):
            faceted.append((title, "alternation", problem_seed, name,
                            run(name, data, "alternation", args.diamond_iterations, None,
                                seed=seed, problem_seed=problem_seed)))
    # Read after the runs: bench/reference_q1.py may still be writing them meanwhile.
    stored = {name: stored_reference(name, data()) for name, data in
              (("pebble", pebble), ("torus", torus))}
    references = {"diamond": diamond_reference_q1(problem_from_dict(diamond())),
                  **{name: value for name, (value, _) in stored.items()}}
    runs += [(title, method, problem_seed, references[name], result)
             for title, method, problem_seed, name, result in faceted]
    body = table(runs, reference, searched, stored, command.strip())
    print(body)
    if args.out != "-":
        write_section(args.out, "optimization", body)


def main_robot(args, figures, command):
    """Run the robot's rows: both algorithms with the config's weights, then the identity."""
    can, tip = robot_can()
    initial, seed = robot_start(tip, args.robot_seed)
    if figures:
        figures.mkdir(parents=True, exist_ok=True)
        plot_grasp(problem_from_dict(can, base_dir=ROOT / "config"), initial,
                   figures / "optimization_robot_initial.png")
    identity = {key: value for key, value in can.items() if key != "wrench_weights"}
    circular, circular_tip = robot_can("robot_cylinder.yaml")
    circular["wrench_weights"] = circular_tip["wrench_weights"] = can["wrench_weights"]
    circular_initial, circular_seed = robot_start(circular_tip, 0)
    rows = [("linearized", "1/r^2", "alternation",
             robot_run(can, initial, "alternation", args.robot_iterations, figures,
                       "robot_alternation")),
            ("linearized", "1/r^2", "binary search",
             robot_run(can, initial, "binary-search", args.robot_search_iterations, figures,
                       "robot_binary_search")),
            ("linearized", "identity", "alternation",
             robot_run(identity, initial, "alternation", args.robot_iterations, figures,
                       "robot_identity")),
            ("nonlinear", "1/r^2", "alternation",
             robot_run(circular, circular_initial, "alternation", args.robot_iterations,
                       figures, "robot_nonlinear"))]
    body = robot_table(rows, (seed, circular_seed), command)
    print(body)
    if args.out != "-":
        write_section(args.out, "optimization-robot", body)


if __name__ == "__main__":
    main()
