#!/usr/bin/env python3
"""Best-known grasps of faceted objects, found independently of the optimiser.

bench/bench_optimization.py compares optimize() with these references. Nothing here uses
the package's optimiser, facet search, SOS or quality code: the problem file is read by
the package (its admissible contact polygons are the problem's definition, eq. 17), and
everything else is this file's own.

* A contact is (facet, z): its point is sum_i softmax(z)_i p_i over the corners p_i of the
  facet's shrunk admissible polygon (always inside it, smooth in z); its pyramid has
  ``cone_edges`` unit edges at atan(mu) from the outward normal's opposite, turned by a
  spin s about the normal. Q1 is that of the wrenches [e; (x - o) x e] (o the object's
  position, world frame, identity weight): the least offset of a facet of their convex
  hull (qhull), negative without force closure.
* ``exhaustive``: every multiset of facets for the contacts, each optimised by
  Nelder-Mead from the corners' mean (SCREEN evaluations); the best TOP by that score are
  optimised again from RESTARTS random starts each (REFINE evaluations), and the best
  of all kept. For the pebble (24 facets, 3 contacts: 2600 multisets).
* ``descent``: too many multisets to try (the torus: 64 facets, 4 contacts, 766480).
  From each of STARTS random facet sets with force closure, each contact in turn is tried
  on every facet (a short Nelder-Mead over all contacts' places from the current ones),
  the best move kept, until a sweep over the contacts moves none; then a long
  Nelder-Mead. The best over the starts.

    PYTHONPATH=. .venv/bin/python bench/reference_q1.py pebble|torus [--seconds S]

prints the best Q1, its facets and the grasp (points, spins) as JSON, with the run time.
"""

import argparse
import functools
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

from grasp_bmi_ros.planner import problem_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCREEN, TOP, RESTARTS, REFINE = 100, 60, 4, 2000
STARTS, MOVE, FINAL = 12, 60, 4000


class Surface:
    """The object's admissible polygons in the world frame, and Q1 of grasps on them."""

    def __init__(self, data):
        problem = problem_from_dict(data, base_dir=ROOT / "config")
        if problem.wrench_weights is not None:
            raise SystemExit("reference_q1: identity wrench weights only")
        pose = problem.object.pose
        self.contacts = problem.contacts
        self.origin = np.asarray(pose.position, dtype=float)
        self.corners = [pose.to_world(np.asarray(f.shrunk_polygon)) for f in
                        problem.object.shape.facets]
        self.normals = [pose.vector_to_world(np.asarray(f.normal)) for f in
                        problem.object.shape.facets]
        mu, count = problem.friction_coefficient, problem.cone_edges
        self.spin_period = 2 * np.pi / count
        angles = 2 * np.pi * np.arange(count) / count
        # Edges in a frame whose z is the inward normal: atan(mu) off it.
        self.base = np.column_stack([mu * np.cos(angles), mu * np.sin(angles),
                                     np.ones(count)]) / np.sqrt(1 + mu**2)
        self.frames = [self._frame(-n) for n in self.normals]

    @staticmethod
    def _frame(axis):
        """Columns t1, t2, axis: a right-handed frame with the given third axis."""
        helper = np.eye(3)[np.argmin(np.abs(axis))]
        first = np.cross(axis, helper)
        first /= np.linalg.norm(first)
        return np.column_stack([first, np.cross(axis, first), axis])

    def sizes(self, facets):
        """Parameters per contact: one weight per corner and a spin."""
        return [len(self.corners[k]) + 1 for k in facets]

    def grasp(self, facets, parameters):
        """(points, edges per contact) of the parameters on ``facets``."""
        points, edges, start = [], [], 0
        for k, size in zip(facets, self.sizes(facets)):
            z = parameters[start:start + size - 1]
            spin = parameters[start + size - 1]
            start += size
            weights = np.exp(z - z.max())
            points.append(weights @ self.corners[k] / weights.sum())
            c, s = np.cos(spin), np.sin(spin)
            turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            edges.append(self.base @ turn.T @ self.frames[k].T)
        return np.array(points), edges

    def q1(self, facets, parameters):
        """Q1 of the grasp (identity weight); -1 when the wrenches span less than 6D."""
        points, edges = self.grasp(facets, parameters)
        wrenches = np.vstack([np.hstack([e, np.cross(p - self.origin, e)])
                              for p, e in zip(points, edges)])
        try:  # without pre-merging first (2.7x faster), with it where that fails
            hull = ConvexHull(wrenches, qhull_options="Q0")
        except QhullError:
            try:
                hull = ConvexHull(wrenches)
            except QhullError:
                return -1.0
        return float(np.min(-hull.equations[:, -1]))

    def start(self, facets, rng=None):
        """Corners' mean and spin 0, or random weights and spin."""
        rows = []
        for size in self.sizes(facets):
            if rng is None:
                rows.append(np.zeros(size))
            else:
                rows.append(np.concatenate([rng.normal(scale=1.5, size=size - 1),
                                            [rng.uniform(0, self.spin_period)]]))
        return np.concatenate(rows)

    def local(self, facets, start, evaluations):
        """Nelder-Mead on -Q1 from ``start``; return (Q1, parameters)."""
        found = minimize(lambda z: -self.q1(facets, z), start, method="Nelder-Mead",
                         options={"maxfev": evaluations, "xatol": 1e-7, "fatol": 1e-10,
                                  "adaptive": True})
        return -found.fun, found.x


def exhaustive(surface, deadline, top=TOP, restarts=RESTARTS):
    """Run the exhaustive search (module docstring); return (Q1, facets, parameters, tried).

    ``top`` and ``restarts``: TOP and RESTARTS.
    """
    count = len(surface.corners)
    scored = []
    for facets in itertools.combinations_with_replacement(range(count), surface.contacts):
        if time.process_time() > deadline:
            break
        q1, x = surface.local(facets, surface.start(facets), SCREEN)
        scored.append((q1, facets, x))
    scored.sort(key=lambda row: -row[0])
    rng = np.random.default_rng(1)
    best = scored[0]
    print(f"screened {len(scored)}: {best[0]:.6f} on {best[1]}", file=sys.stderr, flush=True)
    for q1, facets, x in scored[:top]:
        for restart in range(restarts + 1):
            if time.process_time() > deadline:
                return (*best, len(scored))
            begin = x if restart == 0 else surface.start(facets, rng)
            found = surface.local(facets, begin, REFINE)
            if found[0] > best[0]:
                best = (found[0], facets, found[1])
                print(f"{best[0]:.6f} on {facets}", file=sys.stderr, flush=True)
    return (*best, len(scored))


def descent(surface, deadline):
    """Run the module docstring's descent over facets; return (Q1, facets, parameters, starts)."""
    rng = np.random.default_rng(2)
    count = len(surface.corners)
    best, starts = (-np.inf, None, None), 0
    while starts < STARTS and time.process_time() < deadline:
        facets = tuple(rng.choice(count, size=surface.contacts))
        x = surface.start(facets)
        q1 = surface.q1(facets, x)
        starts += 1
        moved = True
        while moved and time.process_time() < deadline:
            moved = False
            for i in range(surface.contacts):
                options = []
                for k in range(count):
                    trial = facets[:i] + (k,) + facets[i + 1:]
                    begin = _moved(surface, facets, x, i, k)
                    options.append((*surface.local(trial, begin, MOVE), trial))
                value, y, trial = max(options, key=lambda row: row[0])
                # A move changes a facet; staying only carries on the local search.
                if value > q1:
                    q1, x = value, y
                    moved = moved or trial != facets
                    facets = trial
        q1, x = surface.local(facets, x, FINAL)
        print(f"start {starts}: {q1:.6f} on {facets}", file=sys.stderr, flush=True)
        if q1 > best[0]:
            best = (q1, facets, x)
    return (*best, starts)


def _moved(surface, facets, x, i, k):
    """Parameters of ``facets`` with contact i moved to facet k's corners' mean."""
    sizes = surface.sizes(facets)
    pieces = np.split(x, np.cumsum(sizes)[:-1])
    pieces[i] = np.zeros(len(surface.corners[k]) + 1)
    return np.concatenate(pieces)


CASES = {"pebble": ("pebble.yaml", {}, exhaustive),
         # The torus on 4-edge pyramids (the facet search's and optimize()'s linearized cones).
         "torus": ("torus.yaml", {"cone": "linearized", "cone_edges": 4}, descent)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case", choices=sorted(CASES))
    parser.add_argument("--seconds", type=float, default=3600.0,
                        help="CPU-time budget (default %(default)s)")
    parser.add_argument("--top", type=int, default=TOP,
                        help="exhaustive: multisets refined (default %(default)s)")
    parser.add_argument("--restarts", type=int, default=RESTARTS,
                        help="exhaustive: random starts per refined one (default %(default)s)")
    args = parser.parse_args(argv)
    name, changes, method = CASES[args.case]
    if method is exhaustive:
        method = functools.partial(exhaustive, top=args.top, restarts=args.restarts)
    data = {**yaml.safe_load((ROOT / "config" / name).read_text()), **changes}
    surface = Surface(data)
    started = time.process_time()
    q1, facets, parameters, tried = method(surface, started + args.seconds)
    points, edges = surface.grasp(facets, parameters)
    exhaustively = CASES[args.case][2] is exhaustive
    unit = "multisets screened" if exhaustively else "starts"
    settings = {"top": args.top, "restarts": args.restarts} if exhaustively else {}
    print(json.dumps({"case": args.case, "config": f"config/{name}",
                      "method": CASES[args.case][2].__name__, **settings,
                      "changes": changes, "q1": q1, "facets": [int(k) for k in facets],
                      "points": points.tolist(), "edges": [e.tolist() for e in edges],
                      "tried": tried, "unit": unit,
                      "cpu_seconds": time.process_time() - started}))


if __name__ == "__main__":
    main()
