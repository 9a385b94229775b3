#!/usr/bin/env python3
"""Measured objects: non-convex meshes, large meshes and noisy point clouds.

For each object, plans with seeds 0..SEEDS-1 and checks every contact against the TRUE
mesh with trimesh's proximity query (not the planner's own check): a contact is on the
surface when within 1e-3 of the object's size of it with its normal within 1e-2 rad of the
face normal there (for clouds: within 2 mm, no normal). Each object runs in its own
process, so that its peak memory (ru_maxrss) is its own; the baseline is the same process
after the imports. Rewrites its section of BENCHMARKS.md.

    PYTHONPATH=. .venv/bin/python bench/bench_objects.py [--seeds 3] [--out BENCHMARKS.md]
"""

import argparse
import json
import resource
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# The objects shared with the tests (config/meshes/procedural_objects.py).
sys.path.insert(0, str(ROOT / "config" / "meshes"))
from procedural_objects import bowl, l_bracket, mug, torus  # noqa: E402, I100
SEEDS = 3
CLOUD_NOISE = 0.0005
CLOUD_POINTS = 20000
CLOUD_TOLERANCE = 0.002


def annulus():
    import trimesh

    return trimesh.creation.annulus(0.02, 0.05, 0.02)


def t_shape():
    import trimesh

    bar = trimesh.creation.box(extents=[0.12, 0.03, 0.03])
    post = trimesh.creation.cylinder(radius=0.012, height=0.1, sections=24)
    post.apply_translation([0, 0, -0.05])
    return trimesh.boolean.union([bar, post])


def dumbbell():
    import trimesh

    ends = [trimesh.creation.icosphere(subdivisions=2, radius=0.025) for _ in range(2)]
    ends[0].apply_translation([-0.05, 0, 0])
    ends[1].apply_translation([0.05, 0, 0])
    bar = trimesh.creation.cylinder(radius=0.008, height=0.1, sections=16)
    bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    return trimesh.boolean.union(ends + [bar])


def capsule():
    import trimesh

    return trimesh.creation.capsule(height=0.08, radius=0.02)


def icosphere(subdivisions):
    def make():
        import trimesh

        return trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.05)
    return make


# name -> (maker, object type, surface): the hull rows show what `surface: hull` does.
OBJECTS = {
    "torus": (torus, "mesh", "real"),
    "mug": (mug, "mesh", "real"),
    "L-bracket": (l_bracket, "mesh", "real"),
    "bowl": (bowl, "mesh", "real"),
    "annulus": (annulus, "mesh", "real"),
    "T (box + cylinder)": (t_shape, "mesh", "real"),
    "dumbbell (2 spheres + bar)": (dumbbell, "mesh", "real"),
    "capsule (convex)": (capsule, "mesh", "real"),
    "icosphere 2562 vertices": (icosphere(4), "mesh", "real"),
    "icosphere 10242 vertices": (icosphere(5), "mesh", "real"),
    "L-bracket cloud, 0.5 mm noise": (l_bracket, "point_cloud", None),
    "mug cloud, 0.5 mm noise": (mug, "point_cloud", None),
    "torus, surface: hull": (torus, "mesh", "hull"),
    "L-bracket, surface: hull": (l_bracket, "mesh", "hull"),
    "annulus, surface: hull": (annulus, "mesh", "hull"),
    "bowl, surface: hull": (bowl, "mesh", "hull"),
}


def run_one(name, seeds):
    """Plan ``name`` with each seed in this process; return its row as a dict."""
    import trimesh

    from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict

    baseline = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    maker, kind, surface = OBJECTS[name]
    mesh = maker()
    start = time.perf_counter()
    if kind == "point_cloud":
        rng = np.random.default_rng(0)
        points = trimesh.sample.sample_surface(mesh, CLOUD_POINTS, seed=0)[0]
        data = {"type": kind, "points": points + rng.normal(0, CLOUD_NOISE, points.shape),
                "noise": CLOUD_NOISE}
    else:
        data = {"type": kind, "vertices": mesh.vertices, "faces": mesh.faces,
                "surface": surface}
    problem = problem_from_dict({"object": data})
    parse = time.perf_counter() - start
    shape = problem.object.shape
    size = shape.size
    times, statuses, sdp, distances, on = [], [], [], [], 0
    for seed in range(seeds):
        problem = problem_from_dict({"object": data, "seed": seed})
        planner = GraspPlanner()
        start = time.perf_counter()
        result = planner.plan(problem)
        times.append(time.perf_counter() - start)
        statuses.append(result.status)
        sdp.append(result.sdp_calls)
        if not result.contacts:
            continue
        points = np.array([c.position for c in result.contacts])
        normals = np.array([c.normal for c in result.contacts])
        _, distance, triangle = trimesh.proximity.closest_point(mesh, points)
        angle = np.arccos(np.clip(np.abs(np.sum(mesh.face_normals[triangle] * normals,
                                                axis=1)), 0, 1))
        distances.extend(distance.tolist())
        if kind == "point_cloud":
            on += int(np.sum(distance <= CLOUD_TOLERANCE))
        else:
            on += int(np.sum((distance <= 1e-3 * size) & (angle <= 1e-2)))
    facets = len(shape.facets)
    rows = len(shape.vertices)
    return {"name": name, "vertices": len(mesh.vertices), "hull_facets": _hull_facets(mesh),
            "facets": facets, "eq16": rows, "parse": parse, "times": times,
            "statuses": statuses, "sdp": sdp, "on": on, "contacts": len(distances),
            "max_distance": max(distances) if distances else None, "size": size,
            "baseline_mb": baseline,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _hull_facets(mesh):
    from scipy.spatial import ConvexHull

    return len(ConvexHull(mesh.vertices).simplices)


def table(rows, seeds):
    """Markdown table of the rows."""
    lines = ["| object | vertices | hull triangles | admissible facets | eq. 16 rows | "
             f"converged / {seeds} | contacts on the real surface | max distance (mm) | "
             "parse s | plan s median (max) | SDP calls median | peak MB (after imports) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        converged = sum(s == "converged" for s in r["statuses"])
        share = f"{r['on']}/{r['contacts']}" + (
            f" ({100 * r['on'] / r['contacts']:.0f}%)" if r["contacts"] else "")
        distance = "-" if r["max_distance"] is None else f"{1e3 * r['max_distance']:.3g}"
        lines.append(
            f"| {r['name']} | {r['vertices']} | {r['hull_facets']} | {r['facets']} | "
            f"{r['eq16']} | {converged} | {share} | {distance} | {r['parse']:.2f} | "
            f"{statistics.median(r['times']):.2f} ({max(r['times']):.2f}) | "
            f"{statistics.median(r['sdp']):.0f} | {r['peak_mb']:.0f} "
            f"({r['baseline_mb']:.0f}) |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=SEEDS)
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(args.one, args.seeds)))
        return
    sys.path.insert(0, str(Path(__file__).parent))
    from benchmarks_file import machine_text, write_section

    rows = []
    for name in OBJECTS:
        done = subprocess.run([sys.executable, __file__, "--one", name, "--seeds",
                               str(args.seeds)], capture_output=True, text=True, check=True)
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(table(rows[-1:], args.seeds).splitlines()[-1], flush=True)
    command = "PYTHONPATH=. .venv/bin/python bench/bench_objects.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:])
    body = f"""## Measured objects: meshes on their real surface, large meshes, point clouds

`{command.strip()}`, on {machine_text(ROOT)}.

Each object is planned with seeds 0..{args.seeds - 1} (4 contacts, mu 0.5, nonlinear cones,
defaults otherwise), each plan by a fresh GraspPlanner (so the SDP is built each time, in
'plan s'; 'parse s' reads the object and builds its contact regions). Every contact is
checked against the true mesh with trimesh's proximity query, independently of the
planner: on the surface = within 1e-3 of the object's size, normal within 1e-2 rad of the
face normal there (clouds: within {1e3 * CLOUD_TOLERANCE:g} mm of the true mesh, no normal;
{CLOUD_POINTS} points sampled on the mesh with {1e3 * CLOUD_NOISE:g} mm Gaussian noise).
'eq. 16 rows' = vertices of the polytope Q of eq. 16 (per contact). Peak MB is the
process's maximum resident set, the number in brackets the same after the imports. The
`surface: hull` rows are the old behaviour (contacts on the convex hull) for comparison.

{table(rows, args.seeds)}
"""
    write_section(args.out, "bench_objects", body)


if __name__ == "__main__":
    main()
