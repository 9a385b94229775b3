#!/usr/bin/env python3
"""Force-closure synthesis timings: Fig. 10-12 of Dai, Majumdar, Tedrake 2015 (Section 4.1).

Sweeps, each row a fresh problem structure planned with several seeds:

* Fig. 10-11: 3..12 contacts on a 30-facet convex polyhedron (the hull of 17 Fibonacci
  points on a 5 cm sphere: 17 vertices, 30 triangles), nonlinear and linearized cones.
* Fig. 12: 4 contacts on such hulls with 8..60 facets (2n - 4 facets for n points).
* Headline: 4 contacts on a 5 cm sphere, nonlinear cones, many seeds in one warm planner.

Timing is measured from the outside, without changing the library: ``clarabel.DefaultSolver``
is wrapped so every Clarabel setup, ``update`` and ``solve`` is timed by wall clock, and the
planner's BMI build, SDP assembly, Algorithm 1 and verification calls are timed the same
way. Clarabel's own ``solve_time`` (what ``GraspResult.solve_seconds`` adds up) is kept too,
to compare with the wall clock.

    PYTHONPATH=. .venv/bin/python bench/bench_synthesis.py [--repeats N] [--quick] [--out FILE]
"""

import argparse
import datetime
import gc
import os
import shlex
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from benchmarks_file import machine_text, write_section
import clarabel
import numpy as np

import grasp_bmi_ros.bmi.polish as polish_module
import grasp_bmi_ros.bmi.relaxation as relaxation_module
import grasp_bmi_ros.planner.synthesis as synthesis
from grasp_bmi_ros.grasp.geometry import Polyhedron
from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict

ROOT = Path(__file__).resolve().parents[1]
RADIUS = 0.05
REFERENCE_SDP_MS = 6.3  # pydrake + Clarabel, one 4-contact relaxation SDP
HEADLINE_GOAL_MS = 30.0
OVERHEAD_GOAL = 0.10  # building and updating the SDP: under 10% of the time in Clarabel
PNG_LIMIT = 150 * 1024


# -- instrumentation -------------------------------------------------------------------

class Recorder:
    """Wall-clock totals of the instrumented calls during one plan()."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.inside = False
        self.seconds = defaultdict(float)
        self.ipm_iterations = []
        self.sdp_size = None

    def add(self, key, seconds):
        self.seconds[key] += seconds


RECORD = Recorder()
_DefaultSolver = clarabel.DefaultSolver


class TimedSolver:
    """clarabel.DefaultSolver with its setup, update and solve timed by wall clock."""

    def __init__(self, *args, **kwargs):
        start = time.perf_counter()
        self._inner = _DefaultSolver(*args, **kwargs)
        # The polish's QPs (bmi.polish, a nonzero P) are not SDPs: kept apart, their time
        # falls under 'other'.
        P = args[0] if args else kwargs["P"]
        self._prefix = "polish_" if P.nnz else ""
        RECORD.add(self._prefix + "clarabel_setup", time.perf_counter() - start)
        A = args[2] if len(args) > 2 else kwargs["A"]
        cones = args[4] if len(args) > 4 else kwargs["cones"]
        if not self._prefix:
            RECORD.sdp_size = _sdp_size(A, cones)

    def update(self, **kwargs):
        start = time.perf_counter()
        out = self._inner.update(**kwargs)
        RECORD.add(self._prefix + "clarabel_update", time.perf_counter() - start)
        return out

    def solve(self):
        start, cpu = time.perf_counter(), time.process_time()
        result = self._inner.solve()
        RECORD.add(self._prefix + "clarabel", time.perf_counter() - start)
        RECORD.add(self._prefix + "clarabel_cpu", time.process_time() - cpu)
        RECORD.add(self._prefix + "clarabel_reported", result.solve_time)
        if not self._prefix:
            RECORD.ipm_iterations.append(result.iterations)
        return result

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _inside(function):
    def wrapper(*args, **kwargs):
        RECORD.inside = True
        try:
            return function(*args, **kwargs)
        finally:
            RECORD.inside = False
    return wrapper


def _timed(function, key):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            RECORD.add(key, time.perf_counter() - start)
    wrapper.__wrapped__ = function
    return wrapper


def instrument():
    """Wrap the calls to time; behaviour is unchanged (same arguments, same results)."""
    clarabel.DefaultSolver = TimedSolver
    synthesis.force_closure_program = _timed(synthesis.force_closure_program, "bmi_build")
    synthesis.SemidefiniteRelaxation = _timed(synthesis.SemidefiniteRelaxation, "sdp_build")
    synthesis.solve_bmi = _inside(_timed(synthesis.solve_bmi, "algorithm1"))
    # A polished point is checked (snapped and verified) inside solve_bmi: kept apart.
    accept = synthesis._accept
    synthesis._accept = lambda *args: _timed(
        accept, "accept_inside" if RECORD.inside else "accept_outside")(*args)
    polish_module.Polisher.polish = _timed(polish_module.Polisher.polish, "polish")
    synthesis.verify_grasp = _timed(synthesis.verify_grasp, "verify")
    cls = relaxation_module.SemidefiniteRelaxation
    cls.solve = _timed(cls.solve, "sdp_call")


def _sdp_size(A, cones):
    kinds = defaultdict(list)
    for cone in cones:
        kinds[type(cone).__name__.replace("Py", "").replace("ConeT", "")].append(cone.dim)
    return {"rows": A.shape[0], "columns": A.shape[1], "nnz": A.nnz,
            "zero": sum(kinds["Zero"]), "nonnegative": sum(kinds["Nonnegative"]),
            "soc": len(kinds["SecondOrder"]), "psd": sorted(kinds["PSDTriangle"], reverse=True)}


# -- objects ---------------------------------------------------------------------------

def fibonacci_sphere(n, radius=RADIUS):
    """Return n nearly even points on a sphere (golden-angle spiral); deterministic."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / n)
    azimuth = np.pi * (1.0 + 5.0**0.5) * i
    return radius * np.column_stack([np.cos(azimuth) * np.sin(polar),
                                     np.sin(azimuth) * np.sin(polar), np.cos(polar)])


def polyhedron_with_facets(facets):
    """Vertices of the hull of (facets + 4) / 2 Fibonacci points: exactly ``facets`` triangles."""
    if facets % 2 or facets < 4:
        raise ValueError("a simplicial hull of n points has 2n - 4 facets: use an even count")
    vertices = fibonacci_sphere((facets + 4) // 2)
    shape = Polyhedron(vertices)
    if len(shape.facets) != facets:
        raise RuntimeError(f"hull has {len(shape.facets)} facets, wanted {facets}")
    return vertices.tolist(), shape


def polyhedron_problem(vertices, contacts, cone, seed):
    edges = {"cone_edges": 4} if cone == "linearized" else {}  # nonlinear cones have none
    return problem_from_dict({"object": {"type": "polyhedron", "vertices": vertices},
                              "contacts": contacts, "cone": cone, **edges, "seed": seed})


def sphere_problem(seed, contacts=4):
    return problem_from_dict({"object": {"type": "sphere", "radius": RADIUS},
                              "contacts": contacts, "cone": "nonlinear", "seed": seed})


# -- running ---------------------------------------------------------------------------

@dataclass
class Run:
    status: str
    sdp_calls: int
    attempts: int
    total: float
    build: float
    seconds: dict
    ipm_iterations: list
    cold: bool
    cpu: float = 0.0

    def get(self, key):
        return self.seconds.get(key, 0.0)

    @property
    def clarabel(self):
        return self.get("clarabel")

    @property
    def iteration_overhead(self):
        """Inside Algorithm 1 but outside Clarabel, the polish and the check of its points."""
        return (self.get("algorithm1") - self.clarabel - self.get("polish")
                - self.get("accept_inside"))


@dataclass
class Row:
    label: str
    x: float
    runs: list
    info: dict = field(default_factory=dict)
    sdp_size: dict = None

    def cold(self):
        return next((r for r in self.runs if r.cold), None)

    def warm(self):
        return [r for r in self.runs if not r.cold] or self.runs

    def per_sdp(self, value):
        return _median([value(r) / r.sdp_calls for r in self.runs if r.sdp_calls])

    def summary(self):
        runs = self.runs
        cold = self.cold()
        warm = self.warm()
        return {
            "n": len(runs),
            "ok": sum(r.status == "converged" for r in runs),
            "sdp_median": _median([r.sdp_calls for r in runs]),
            "sdp_max": max(r.sdp_calls for r in runs),
            "total": _median([r.total for r in runs]),
            "total_max": max(r.total for r in runs),
            "total_cpu": _median([r.cpu for r in runs]),
            "clarabel_per_sdp": self.per_sdp(lambda r: r.clarabel),
            "clarabel_cpu_per_sdp": self.per_sdp(lambda r: r.get("clarabel_cpu")),
            "other_per_sdp": self.per_sdp(lambda r: r.total - r.clarabel),
            "call_per_sdp": self.per_sdp(lambda r: r.get("sdp_call")),
            "ipm_per_sdp": _median([np.mean(r.ipm_iterations) for r in runs if r.ipm_iterations]),
            "cold_build": cold.build if cold else float("nan"),
            "cold_ratio": cold.build / cold.clarabel if cold and cold.clarabel else float("nan"),
            "cold_setup": cold.get("clarabel_setup") if cold else float("nan"),
            "cold_one_sdp": (cold.clarabel / cold.sdp_calls if cold and cold.sdp_calls
                             else float("nan")),
            "iter_ratio": _median([r.iteration_overhead / r.clarabel for r in warm if r.clarabel]),
            "iter_overhead_per_sdp": _median([r.iteration_overhead / r.sdp_calls
                                              for r in warm if r.sdp_calls]),
            "warm_clarabel_per_sdp": _median([r.clarabel / r.sdp_calls
                                              for r in warm if r.sdp_calls]),
            "nonclarabel_ratio": _median([(r.total - r.clarabel) / r.clarabel
                                          for r in warm if r.clarabel]),
            "warm_build": _median([r.build for r in warm]),
            "verify": _median([r.get("verify") for r in warm]),
            "reported_excess": _median([(r.get("clarabel_reported") - r.clarabel) / r.sdp_calls
                                        for r in runs if r.sdp_calls]),
        }


def plan_once(planner, problem):
    gc.collect()  # outside the timed call: fewer full collections landing inside it
    RECORD.reset()
    cpu = time.process_time()
    result = planner.plan(problem)
    cpu = time.process_time() - cpu
    seconds = dict(RECORD.seconds)
    return Run(result.status, result.sdp_calls, result.attempts, result.total_seconds,
               result.build_seconds, seconds, list(RECORD.ipm_iterations),
               cold=seconds.get("clarabel_setup", 0.0) > 0.0, cpu=cpu), RECORD.sdp_size


def run_row(label, x, make_problem, seeds, info=None, planner=None):
    """Plan ``make_problem(seed)`` for every seed with one planner: the first call is cold."""
    planner = planner or GraspPlanner()
    row = Row(label, x, [], info or {})
    for seed in seeds:
        run, size = plan_once(planner, make_problem(seed))
        row.sdp_size = row.sdp_size or size
        row.runs.append(run)
    return row


def warm_up():
    """Load lazily imported modules (HiGHS, qhull, ...) so the first row's build is fair."""
    planner = GraspPlanner()
    for seed in range(2):
        planner.plan(sphere_problem(seed, contacts=3))


# -- statistics ------------------------------------------------------------------------

def _median(values):
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def per_ipm(row):
    """Median wall time of one Clarabel interior-point iteration in the row's plans."""
    return _median([r.clarabel / sum(r.ipm_iterations) for r in row.runs if r.ipm_iterations])


def line_fit(xs, ys):
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    slope, intercept = np.polyfit(xs, ys, 1)
    residual = ys - (slope * xs + intercept)
    spread = np.sum((ys - ys.mean()) ** 2)
    r2 = 1.0 - np.sum(residual**2) / spread if spread > 0 else 1.0
    change = slope * (xs.max() - xs.min()) / ys.mean() if ys.mean() else float("nan")
    return slope, intercept, r2, change


def verdict(kind, r2, change):
    if kind == "linear":
        if r2 >= 0.9 and change > 0:
            return "linear (R^2 >= 0.9)"
        return "not clearly linear" if change > 0 else "not increasing"
    if abs(change) <= 0.25:
        return "flat (within 25% over the range)"
    return f"not flat: {'+' if change > 0 else ''}{100 * change:.0f}% over the range"


# -- reporting -------------------------------------------------------------------------

def ms(seconds, digits=1):
    return "nan" if not np.isfinite(seconds) else f"{1e3 * seconds:.{digits}f}"


def pct(ratio):
    return "nan" if not np.isfinite(ratio) else f"{100 * ratio:.0f}%"


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def size_text(size):
    if not size:
        return "?"
    psd = size["psd"]
    blocks = ", ".join(f"{psd.count(d)}x{d}" for d in sorted(set(psd), reverse=True))
    soc = f", {size['soc']} SOC" if size["soc"] else ""
    return f"PSD {blocks}{soc}; {size['nonnegative']} LP rows; {size['rows']}x{size['columns']}"


SWEEP_HEADER = ["success", "SDP calls med/max", "total med (max) ms", "CPU med ms",
                "Clarabel ms/SDP (CPU)",
                "other ms/SDP", "IPM it/SDP", "1st-call build ms (÷Clarabel)",
                "warm iter overhead ÷Clarabel", "SDP (cones; rows x cols)"]


def sweep_cells(row):
    s = row.summary()
    return [f"{s['ok']}/{s['n']}", f"{s['sdp_median']:g}/{s['sdp_max']}",
            f"{ms(s['total'])} ({ms(s['total_max'])})", ms(s["total_cpu"]),
            f"{ms(s['clarabel_per_sdp'], 2)} ({ms(s['clarabel_cpu_per_sdp'], 2)})",
            ms(s["other_per_sdp"], 2), f"{s['ipm_per_sdp']:.1f}",
            f"{ms(s['cold_build'])} ({pct(s['cold_ratio'])})", pct(s["iter_ratio"]),
            size_text(row.sdp_size)]


def fit_rows(series, kind):
    out = []
    for name, rows, xlabel in series:
        xs = [r.x for r in rows]
        for quantity, getter, unit in (
                ("median total time", lambda s: 1e3 * s["total"], "ms"),
                ("Clarabel time per SDP", lambda s: 1e3 * s["clarabel_per_sdp"], "ms"),
                ("Clarabel CPU time per SDP", lambda s: 1e3 * s["clarabel_cpu_per_sdp"], "ms"),
                ("median SDP calls", lambda s: s["sdp_median"], "calls")):
            ys = [getter(r.summary()) for r in rows]
            slope, intercept, r2, change = line_fit(xs, ys)
            judged = verdict("flat" if quantity == "median SDP calls" else kind, r2, change)
            out.append([name, quantity, f"{slope:.3g} {unit}/{xlabel}", f"{intercept:.3g}",
                        f"{r2:.2f}", f"{100 * change:+.0f}%", judged])
    return out


FIT_HEADER = ["series", "quantity", "slope", "intercept", "R^2", "change over range", "verdict"]


def versus(seconds):
    ratio = REFERENCE_SDP_MS / (1e3 * seconds)
    return f"{ratio:.1f}x faster" if ratio >= 1 else f"{1 / ratio:.1f}x slower"


def headline_section(row, cold_row):
    runs = row.runs
    s = row.summary()
    totals = np.array([r.total for r in runs])
    ok = s["ok"]
    verdicts = ["met" if t < HEADLINE_GOAL_MS / 1e3 else "MISSED"
                for t in (s["total"], s["total_cpu"])]
    goal = f"{verdicts[0]} (by CPU time: {verdicts[1]})"
    parts = [
        f"Headline: 4 contacts, sphere r = {RADIUS} m, nonlinear cones, one warm GraspPlanner, "
        f"seeds 0..{len(runs) - 1} (after one cold plan, seed 1000, not counted).",
        "",
        table(["success", "SDP calls med/max", "total median ms", "p90 ms", "max ms",
               "CPU median ms", f"goal < {HEADLINE_GOAL_MS:g} ms"],
              [[f"{ok}/{len(runs)}", f"{s['sdp_median']:g}/{s['sdp_max']}", ms(s["total"]),
                ms(float(np.percentile(totals, 90))), ms(float(totals.max())),
                ms(s["total_cpu"]), goal]]),
        "",
        "Where the time of one warm plan goes (medians over the seeds):",
        "",
    ]
    split = [("Clarabel solve (wall clock)", "clarabel"),
             ("Clarabel update(q)", "clarabel_update"),
             ("Algorithm 1 outside Clarabel (moments, eigh draws, extraction, update)", None),
             ("polish (bmi.polish: Newton steps, Clarabel QPs where they stop short)", "polish"),
             ("verification (qhull hull, Q1 or its bracket; the LP near the boundary)", "verify"),
             ("cache lookup (build_seconds when warm)", "build")]
    cells = []
    for label, key in split:
        if key == "build":
            value = _median([r.build for r in runs])
        elif key is None:
            value = _median([r.iteration_overhead for r in runs])
        else:
            value = _median([r.get(key) for r in runs])
        cells.append([label, ms(value, 2), pct(value / s["total"])])
    rest = _median([r.total - (r.get("algorithm1") - r.get("accept_inside")) - r.get("verify")
                    - r.build for r in runs])
    cells.append(["rest (projection, result assembly)", ms(rest, 2), pct(rest / s["total"])])
    cells.append(["**total**", ms(s["total"], 2), "100%"])
    parts += [table(["part", "ms", "share"], cells), ""]
    cold = cold_row.runs[0]
    whole = s["clarabel_per_sdp"] + s["other_per_sdp"]
    first_sdp = cold.build + cold.clarabel / max(cold.sdp_calls, 1)
    parts += [
        f"One SDP against the pydrake + Clarabel reference ({REFERENCE_SDP_MS} ms per 4-contact "
        "relaxation SDP):",
        "",
        table(["ours, per SDP", "ms", f"vs {REFERENCE_SDP_MS} ms"], [
            ["Clarabel solve only (warm)", ms(s["clarabel_per_sdp"], 2),
             versus(s["clarabel_per_sdp"])],
            ["Clarabel solve only (warm), CPU time", ms(s["clarabel_cpu_per_sdp"], 2),
             versus(s["clarabel_cpu_per_sdp"])],
            ["SDP call: update(q) + solve + read z (warm)", ms(s["call_per_sdp"], 2),
             versus(s["call_per_sdp"])],
            ["whole plan ÷ SDP calls (incl. verification)", ms(whole, 2), versus(whole)],
            ["first SDP of a new structure: BMI + SDP build + one solve", ms(first_sdp, 2),
             versus(first_sdp)],
        ]),
        "",
        f"Everything but Clarabel per SDP (warm): {ms(s['other_per_sdp'], 2)} ms, i.e. "
        f"{pct(s['nonclarabel_ratio'])} of the Clarabel time; Algorithm 1's own overhead "
        f"(outside Clarabel) alone is {pct(s['iter_ratio'])} of it.",
    ]
    return "\n".join(parts), s


def overhead_section(pairs):
    """Table the goal 'building and updating the SDP under 10% of the time in Clarabel'.

    ``pairs``: (label, row whose first run is cold, row of warm runs of that structure).
    """
    rows = []
    for label, cold_row, warm_row in pairs:
        c, w = cold_row.summary(), warm_row.summary()
        cold = cold_row.cold()
        split = " / ".join(ms(cold.get(k)) for k in ("bmi_build", "sdp_build", "clarabel_setup"))
        ok = c["cold_ratio"] < OVERHEAD_GOAL and w["iter_ratio"] < OVERHEAD_GOAL
        rows.append([
            label, f"{ms(c['cold_build'])} ({split})", ms(cold.clarabel), pct(c["cold_ratio"]),
            pct(c["cold_build"] / c["cold_one_sdp"]), ms(w["warm_build"], 2),
            ms(w["iter_overhead_per_sdp"], 2), ms(w["warm_clarabel_per_sdp"], 2),
            pct(w["iter_ratio"]), ms(w["verify"], 1), pct(w["nonclarabel_ratio"]),
            "yes" if ok else "**no**"])
    return table(["structure", "1st-call build ms (BMI / SDP incl. setup / Clarabel setup)",
                  "1st-call Clarabel ms", "build ÷ its Clarabel", "build ÷ one SDP",
                  "warm cache lookup ms", "warm Alg. 1 overhead ms/iter",
                  "warm Clarabel ms/iter", "overhead ÷ Clarabel", "warm verify ms/plan",
                  "all non-Clarabel ÷ Clarabel", "both < 10%?"], rows)


# -- figures ---------------------------------------------------------------------------

def draw_figures(out_dir, contact_rows, facet_rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    style = {"nonlinear": ("tab:blue", "o"), "linearized": ("tab:orange", "s")}

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=80)
        plt.close(fig)
        written.append(path)

    def band(ax, rows, getter, color, marker, label):
        xs = [r.x for r in rows]
        med = [_median([getter(run) for run in r.runs]) for r in rows]
        lo = [min(getter(run) for run in r.runs) for r in rows]
        hi = [max(getter(run) for run in r.runs) for r in rows]
        ax.plot(xs, med, marker=marker, color=color, label=label)
        ax.fill_between(xs, lo, hi, color=color, alpha=0.15)

    # Fig. 10: total time and SDP calls against contacts.
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2))
    for cone, rows in contact_rows.items():
        color, marker = style[cone]
        band(a, rows, lambda r: 1e3 * r.total, color, marker, cone)
        band(b, rows, lambda r: r.sdp_calls, color, marker, cone)
    a.set(xlabel="contacts", ylabel="total time (ms)",
          title="30-facet polyhedron (median, min-max)")
    a.set_ylim(bottom=0)
    b.set(xlabel="contacts", ylabel="SDP calls", title="SDP calls (median, min-max)")
    a.legend()
    save(fig, "fig10_contacts.png")

    # Fig. 11: time per SDP against contacts, Clarabel and the rest, with line fits.
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for cone, rows in contact_rows.items():
        color, marker = style[cone]
        xs = np.array([r.x for r in rows])
        solver = np.array([1e3 * r.summary()["clarabel_per_sdp"] for r in rows])
        other = np.array([1e3 * r.summary()["other_per_sdp"] for r in rows])
        slope, intercept, r2, _ = line_fit(xs, solver)
        ax.plot(xs, solver, marker=marker, color=color, label=f"{cone}: Clarabel")
        ax.plot(xs, slope * xs + intercept, color=color, lw=0.8, alpha=0.6,
                label=f"fit {slope:.2g} ms/contact, R²={r2:.2f}")
        ax.plot(xs, other, marker=marker, color=color, ls="--", mfc="none",
                label=f"{cone}: everything else")
    ax.set(xlabel="contacts", ylabel="time per SDP (ms)", title="Time per SDP, 30 facets")
    ax.legend(fontsize=6)
    save(fig, "fig11_time_per_sdp.png")

    # Fig. 12: time and SDP calls against facets, 4 contacts.
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2))
    for cone, rows in facet_rows.items():
        color, marker = style[cone]
        band(a, rows, lambda r: 1e3 * r.total, color, marker, f"{cone}: total")
        xs = [r.x for r in rows]
        a.plot(xs, [1e3 * r.summary()["clarabel_per_sdp"] for r in rows], marker=marker,
               color=color, ls=":", mfc="none", label=f"{cone}: Clarabel per SDP")
        band(b, rows, lambda r: r.sdp_calls, color, marker, cone)
    a.set(xlabel="facets", ylabel="time (ms)", title="4 contacts (median, min-max)")
    a.set_ylim(0, a.get_ylim()[1] * 1.35)
    b.set(xlabel="facets", ylabel="SDP calls", title="SDP calls (median, min-max)")
    a.legend(fontsize=6, loc="upper left", ncol=2)
    save(fig, "fig12_facets.png")
    return written


# -- output file -----------------------------------------------------------------------

def command_text(argv):
    python = os.path.relpath(sys.executable) if sys.executable.startswith(str(ROOT)) \
        else sys.executable
    return "PYTHONPATH=. " + shlex.join([python] + argv)


# -- main ------------------------------------------------------------------------------

def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=None,
                        help="seeds per sweep row (default 5, or 2 with --quick)")
    parser.add_argument("--quick", action="store_true",
                        help="fewer rows and seeds, nonlinear cones only (about a minute)")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"),
                        help="markdown file whose synthesis section is rewritten ('-': none)")
    parser.add_argument("--figures", default=str(ROOT / "bench" / "out"),
                        help="folder for the Fig. 10-12 style PNGs ('-': none)")
    parser.add_argument("--budget", type=float, default=240.0,
                        help="seconds after which the remaining sweep rows use 2 seeds only, "
                             "to keep a run on a busy machine near 5 minutes (default 240)")
    parser.add_argument("--headline-seeds", type=int, default=None,
                        help="seeds for the 4-contact sphere headline (default 50, quick 20)")
    args = parser.parse_args(argv)
    repeats = args.repeats or (2 if args.quick else 8)
    headline_seeds = args.headline_seeds or (20 if args.quick else 50)
    cones = ["nonlinear"] if args.quick else ["nonlinear", "linearized"]
    contact_counts = [3, 4, 6, 8, 10, 12] if args.quick else list(range(3, 13))
    facet_counts = ([8, 16, 30, 44, 60] if args.quick
                    else [8, 12, 16, 20, 24, 30, 36, 40, 44, 50, 56, 60])
    facet_cones = ["nonlinear"] if args.quick else ["nonlinear", "linearized"]
    # Linearized rows take ~5x longer (more SDP calls): fewer facet counts keep ~5 minutes.
    facet_counts_for = {"nonlinear": facet_counts, "linearized": [8, 16, 30, 44, 60]}
    trimmed = []

    def seeds(label):
        if time.perf_counter() - started < args.budget or repeats <= 2:
            return range(repeats)
        trimmed.append(label)
        return range(2)

    started = time.perf_counter()
    load_before = os.getloadavg()
    date = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    instrument()
    warm_up()

    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    # The headline first, then nonlinear before linearized: what matters most runs first
    # (and with all its seeds, should the budget run out later).
    planner = GraspPlanner()
    headline_cold = run_row("sphere cold", 4, sphere_problem, [1000], planner=planner)
    headline = run_row("sphere warm", 4, sphere_problem, range(headline_seeds), planner=planner)
    log(f"[{time.perf_counter() - started:6.1f}s] headline")
    vertices30, shape30 = polyhedron_with_facets(30)
    contact_rows, facet_rows = {}, {}
    for cone in cones:
        contact_rows[cone] = []
        for k in contact_counts:
            label = f"30 facets, {k} contacts, {cone}"
            contact_rows[cone].append(run_row(
                label, k, lambda s, k=k, cone=cone: polyhedron_problem(vertices30, k, cone, s),
                seeds(label)))
            log(f"[{time.perf_counter() - started:6.1f}s] {label}")
        if cone not in facet_cones:
            continue
        facet_rows[cone] = []
        for f in facet_counts_for[cone]:
            vertices, shape = polyhedron_with_facets(f)
            label = f"{f} facets, 4 contacts, {cone}"
            facet_rows[cone].append(run_row(
                label, f, lambda s, v=vertices, cone=cone: polyhedron_problem(v, 4, cone, s),
                seeds(label),
                info={"vertices": len(shape.vertices), "eq16": len(shape.vertices),
                      "eq17": len(shape.shrunk_halfspaces[0])}))
            log(f"[{time.perf_counter() - started:6.1f}s] {label}")

    # -- tables
    out = []
    out.append("## Force-closure synthesis: Fig. 10-12 (Section 4.1)\n")
    out.append(f"Command: `{command_text(['bench/bench_synthesis.py'] + argv)}`  ")
    out.append(f"Date: {date}; machine: {machine_text(ROOT)}.  ")
    every_run = [r for rows in list(contact_rows.values()) + list(facet_rows.values())
                 for row in rows for r in row.runs] + headline.runs
    stretch = [r.total / r.cpu for r in every_run if r.cpu > 0]
    out.append(f"Load average at start {load_before[0]:.2f}, at end {os.getloadavg()[0]:.2f}; "
               f"wall ÷ CPU time of a plan: median {_median(stretch):.2f}, max "
               f"{max(stretch):.2f} (1.0 = never descheduled; other jobs may share the 2 "
               "cores, so timings are noisy: medians are used). "
               f"Run time {time.perf_counter() - started:.0f} s.\n")
    out.append(
        "Object of Fig. 10-11: the convex hull of 17 Fibonacci (golden-angle) points on a "
        f"sphere of radius {RADIUS} m: 17 vertices, exactly 30 triangular facets "
        f"(`Polyhedron(...).facets` = {len(shape30.facets)}), facet_shrink 0.8, which gives "
        f"{len(shape30.shrunk_halfspaces[0])} half-spaces of the shrunk polyhedron (eq. 17). "
        "Fig. 12 uses the hulls of n such points (2n - 4 facets). Defaults otherwise: "
        "mu 0.5, epsilon 0.01, 4 cone edges (linearized), up to 60 iterations x 3 attempts. "
        f"Each row plans seeds 0..{repeats - 1} with one fresh GraspPlanner, so the first "
        "plan of a row builds the SDP (cold) and the others reuse it (warm). "
        "Success = `converged` (verified by qhull, and the LP near the boundary). Times are "
        "medians over the row's runs; 'Clarabel' is the wall clock of "
        "`DefaultSolver.solve()`, 'other' is everything else in plan() (build or cache "
        "lookup, update, Algorithm 1 bookkeeping, verification) per SDP call. 'IPM it' = "
        "Clarabel interior-point iterations.\n")
    if trimmed:
        out.append(f"**Time budget ({args.budget:g} s) reached**: these rows used seeds 0..1 "
                   f"only: {', '.join(trimmed)}.\n")
    for cone, rows in contact_rows.items():
        out.append(f"### Fig. 10-11: contacts, 30-facet polyhedron, {cone} cone\n")
        out.append(table(["contacts"] + SWEEP_HEADER,
                         [[r.x] + sweep_cells(r) for r in rows]) + "\n")
    for cone, rows in facet_rows.items():
        out.append(f"### Fig. 12: facets, 4 contacts, {cone} cone\n")
        out.append(table(["facets", "vertices", "eq. 16 + 17 (all LP) rows/contact"]
                         + SWEEP_HEADER,
                         [[r.x, r.info["vertices"], f"{r.info['eq16']} + {r.info['eq17']} "
                           f"({r.sdp_size['nonnegative'] / 4:g})"]
                          + sweep_cells(r) for r in rows]) + "\n")
    out.append("### Shape of the curves (least-squares line over the row medians)\n")
    series = [(f"contacts, {cone}", rows, "contact") for cone, rows in contact_rows.items()]
    fits = fit_rows(series, "linear")
    fits += fit_rows([(f"facets, {cone}", rows, "facet") for cone, rows in facet_rows.items()],
                     "flat")
    out.append(table(FIT_HEADER, fits) + "\n")
    for cone, rows in facet_rows.items():
        xs = [r.sdp_size["nonnegative"] / 4 for r in rows]
        ys = [1e3 * r.summary()["clarabel_per_sdp"] for r in rows]
        slope, intercept, r2, _ = line_fit(xs, ys)
        first, last = rows[0], rows[-1]
        out.append(f"Clarabel time per SDP against LP (nonnegative-cone) rows per contact "
                   f"({cone}): "
                   f"{100 * slope:.3g} ms per 100 rows, R^2 {r2:.2f}; per interior-point "
                   f"iteration {ms(per_ipm(first), 2)} ms at {first.x} facets and "
                   f"{ms(per_ipm(last), 2)} ms at {last.x} ({xs[0]:g} -> {xs[-1]:g} rows "
                   "per contact).  ")
    if "nonlinear" in contact_rows:
        poly4 = next(r for r in contact_rows["nonlinear"] if r.x == 4)
        out.append(f"Same 4 contacts and cones, sphere ({size_text(headline_cold.sdp_size)}): "
                   f"{ms(headline.summary()['clarabel_per_sdp'], 2)} ms of Clarabel per SDP, "
                   f"{ms(per_ipm(headline), 2)} ms per IPM iteration; 30-facet polyhedron "
                   f"({size_text(poly4.sdp_size)}): "
                   f"{ms(poly4.summary()['clarabel_per_sdp'], 2)} ms, "
                   f"{ms(per_ipm(poly4), 2)} ms per IPM iteration.")
    out.append("")
    text, head = headline_section(headline, headline_cold)
    out.append("### Headline: 4-contact sphere\n")
    out.append(text + "\n")
    out.append("### Goal: building and updating the SDP under 10% of the time in Clarabel\n")
    out.append("First call: `build_seconds` of the cold plan (BMI, SDP assembly, Clarabel "
               "setup) against the Clarabel time of that same plan. Steady state: per warm "
               "iteration, the time inside `solve_bmi` outside `DefaultSolver.solve()` "
               "(update(q), reading z, moments, randomised linearisation point) against the "
               "Clarabel time; the last ratio also counts verification and the cache "
               "lookup.\n")
    all_rows = [r for rows in contact_rows.values() for r in rows] + \
               [r for rows in facet_rows.values() for r in rows]
    pairs = [("sphere, 4 contacts, nonlinear", headline_cold, headline)]
    pairs += [(r.label, r, r) for r in all_rows]
    out.append(overhead_section(pairs) + "\n")
    met_cold = [p for p in pairs if p[1].summary()["cold_ratio"] < OVERHEAD_GOAL]
    met_iter = [p for p in pairs if p[2].summary()["iter_ratio"] < OVERHEAD_GOAL]
    excess = _median([r.summary()["reported_excess"] for r in all_rows + [headline]])
    out.append(
        f"Goal met on first call for {len(met_cold)}/{len(pairs)} structures and in steady "
        f"state for {len(met_iter)}/{len(pairs)}"
        + (": goal MISSED where marked **no**." if min(len(met_cold), len(met_iter)) < len(pairs)
           else "."))
    every = all_rows + [headline]
    setup = _median([p[1].cold().get("clarabel_setup") for p in pairs])
    over_total = sum(r.get("clarabel_reported") > r.total for row in every for r in row.runs)
    out.append(
        f"\nClarabel's own `solve_time` (what `GraspResult.solve_seconds` adds up) exceeds the "
        f"wall clock of `solve()` by a median {ms(excess, 2)} ms per call; the median Clarabel "
        f"setup (constructor) time of these structures is {ms(setup, 2)} ms. So `solve_time` "
        "seems to include the one-time setup in every call, and `solve_seconds` over-states "
        f"the solver time ({over_total} of {sum(len(r.runs) for r in every)} plans report "
        "more solver seconds than `total_seconds`). The tables here use the wall clock.\n")
    figures = []
    if args.figures != "-":
        figures = draw_figures(Path(args.figures), contact_rows, facet_rows)
        base = Path(args.out).resolve().parent if args.out != "-" else ROOT
        out.append("Figures: " + ", ".join(
            f"[{p.stem}]({os.path.relpath(p.resolve(), base)})" for p in figures) + "\n")
        for p in figures:
            if p.stat().st_size > PNG_LIMIT:
                log(f"warning: {p} is {p.stat().st_size // 1024} KB (> 150 KB)")
    body = "\n".join(out)
    print(body)
    if args.out != "-":
        write_section(args.out, "synthesis", body)
        log(f"wrote the synthesis section of {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
