"""The reachability map of Fig. 13 and 14: classify sample targets in a box by IK.

Every worker (a local process, or a Ray actor with ``ray_address``) builds one
``IkSolver`` and works through chunks of samples; the SDP is built once per worker.
Outputs: a CSV of every sample, the 3-D scatter of the three classes (Fig. 13) and the
histogram of SDP calls of the reachable samples (Fig. 14).
"""

import concurrent.futures
import importlib.util
import csv
import signal
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..errors import InputError
from ..grasp.geometry import vector
from .ik import IkMethod, IkSolver, RobotPoint
from ..status import Status

# The paper's colours: reachable, proved unreachable, undecided.
RAY_MISSING = "needs Ray, which is an extra: pip install 'grasp_bmi_ros[ray]'"
CLASS_COLOURS = {Status.CONVERGED: "green", Status.INFEASIBLE: "red", Status.NOT_CONVERGED: "blue"}
# Marker areas: visible at 10000 samples; the rare undecided samples must stand out.
CLASS_SIZES = {Status.CONVERGED: 4, Status.INFEASIBLE: 4, Status.NOT_CONVERGED: 16}
CSV_NAME, SCATTER_NAME, HISTOGRAM_NAME = "samples.csv", "reachability.png", "sdp_calls.png"
# The paper's Fig. 14 statistic: reachable samples solved within this many SDP calls.
FEW_SDP_CALLS = 5


@dataclass(frozen=True, kw_only=True)
class ReachabilityJob(RobotPoint):
    """Which ``RobotPoint`` to test, where (a cube in the base frame) and with what.

    Workers receive the job itself as their ``RobotPoint`` and build their own solver.
    """

    samples: int
    box_center: tuple[float, float, float]
    box_size: float
    seed: int = 0
    workers: int = 1
    ray_address: str | None = None

    def validate(self) -> None:
        """Raise InputError naming the first bad field, if any."""
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) \
                or self.samples < 1:
            raise InputError("samples", f"must be a positive integer, got {self.samples!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) \
                or self.workers < 1:
            raise InputError("workers", f"must be a positive integer, got {self.workers!r}")
        try:
            size = float(self.box_size)
        except (TypeError, ValueError):
            size = np.nan
        if not (np.isfinite(size) and size > 0):
            raise InputError("box_size", f"must be a positive number, got {self.box_size!r}")
        vector(self.box_center, 3, "box_center")
        # Ray is an extra (246 MB): found now, not once the robot is loaded.
        if self.ray_address and importlib.util.find_spec("ray") is None:
            raise InputError("ray_address", RAY_MISSING)


@dataclass
class ReachabilityMap:
    """Every sample's target, status, deciding method, SDP calls, wall and CPU seconds.

    CPU seconds are the worker process's own: other jobs on the machine inflate the wall
    clock of an IK, not its CPU time. ``distance_bounds`` are the proven distances of
    unreachable samples from every posture (``IkResult.distance_bound``), NaN if none;
    ``methods`` the ``IkMethod`` that decided each sample (None if undecided).
    """

    targets: np.ndarray
    statuses: list[Status]
    methods: list[IkMethod | None]
    sdp_calls: np.ndarray
    seconds: np.ndarray
    cpu_seconds: np.ndarray
    distance_bounds: np.ndarray
    wall_seconds: float

    def summary(self) -> dict:
        """Return counts and fractions of the classes, IK timing, the Fig. 14 statistic."""
        counts = {status: self.statuses.count(status) for status in CLASS_COLOURS}
        reachable = self.sdp_calls[np.array(self.statuses) == Status.CONVERGED]
        total = len(self.statuses)
        return {
            "samples": total,
            "counts": counts,
            "methods": {method: self.methods.count(method) for method in IkMethod},
            "fractions": {status: count / total for status, count in counts.items()},
            "median_ik_seconds": float(np.median(self.seconds)),
            "mean_ik_seconds": float(np.mean(self.seconds)),
            "median_ik_cpu_seconds": float(np.median(self.cpu_seconds)),
            "wall_seconds": self.wall_seconds,
            "reachable_within_few_sdp_calls": (
                float(np.mean(reachable <= FEW_SDP_CALLS)) if len(reachable) else None),
            "mean_sdp_calls_reachable": float(np.mean(reachable)) if len(reachable) else None,
        }


def sample_box(center: ArrayLike, size: float, count: int, seed: int) -> np.ndarray:
    """``count`` targets uniform in the cube of edge ``size`` about ``center``."""
    rng = np.random.default_rng(seed)
    return np.asarray(center, dtype=float) + size * (rng.random((count, 3)) - 0.5)


def _solve_chunk(solver: IkSolver, targets: np.ndarray) -> list[tuple]:
    rows = []
    for target in targets:
        cpu = time.process_time()
        result = solver.solve(target)
        bound = np.nan if result.distance_bound is None else result.distance_bound
        rows.append((result.status, result.method, result.sdp_calls, result.seconds,
                     time.process_time() - cpu, bound))
    return rows


_worker_solver = None


def _start_worker(spec: RobotPoint) -> None:
    global _worker_solver
    # Ctrl-C reaches the whole process group: the parent alone handles it (it cancels
    # the chunks not started), so a worker prints no traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _worker_solver = spec.build()


def _solve_in_worker(targets: np.ndarray) -> list[tuple]:
    return _solve_chunk(_worker_solver, targets)


class _RayWorker:
    """A Ray actor holding one IkSolver (made a remote class only when Ray is used)."""

    def __init__(self, spec: RobotPoint) -> None:
        self.solver = spec.build()

    def solve(self, targets: np.ndarray) -> list[tuple]:
        return _solve_chunk(self.solver, targets)


def run_reachability(job: ReachabilityJob,
                     progress: Callable[[int, int], None] | None = None) -> ReachabilityMap:
    """Classify ``job.samples`` targets; ``progress(done, total)`` after every chunk."""
    job.validate()
    # Fail on bad input here, with one clear error, rather than in every worker.
    solver = job.build()
    targets = sample_box(job.box_center, float(job.box_size), job.samples, job.seed)
    # Small chunks keep the workers balanced, the progress bar moving and Ctrl-C quick
    # (the chunks under way are finished first: 16 targets take about 0.4 s).
    size = max(1, min(16, job.samples // (8 * job.workers)))
    chunks = [targets[i:i + size] for i in range(0, job.samples, size)]
    start = time.perf_counter()
    if job.ray_address:
        rows = _run_on_ray(job, chunks, progress)
    elif job.workers == 1:
        rows = _run_here(solver, chunks, progress)
    else:
        rows = _run_in_processes(job, chunks, progress)
    wall = time.perf_counter() - start
    statuses, methods, calls, seconds, cpu, bounds = zip(*rows)
    return ReachabilityMap(targets, list(statuses), list(methods), np.array(calls),
                           np.array(seconds), np.array(cpu), np.array(bounds), wall)


def _collect(chunks: list[np.ndarray], total: int, progress: Callable[[int, int], None] | None,
             results_in_order: Iterable[tuple[int, list[tuple]]]) -> list[tuple]:
    rows, done = [None] * len(chunks), 0
    for index, chunk_rows in results_in_order:
        rows[index] = chunk_rows
        done += len(chunk_rows)
        if progress is not None:
            progress(done, total)
    return [row for chunk_rows in rows for row in chunk_rows]


def _run_here(solver: IkSolver, chunks: list[np.ndarray],
              progress: Callable[[int, int], None] | None) -> list[tuple]:
    total = sum(len(chunk) for chunk in chunks)
    return _collect(chunks, total, progress,
                    ((i, _solve_chunk(solver, chunk)) for i, chunk in enumerate(chunks)))


def _run_in_processes(job: ReachabilityJob, chunks: list[np.ndarray],
                      progress: Callable[[int, int], None] | None) -> list[tuple]:
    total = sum(len(chunk) for chunk in chunks)
    pool = concurrent.futures.ProcessPoolExecutor(job.workers, initializer=_start_worker,
                                                  initargs=(job,))
    cancel = False
    try:
        futures = {pool.submit(_solve_in_worker, chunk): i for i, chunk in enumerate(chunks)}
        finished = ((futures[f], f.result())
                    for f in concurrent.futures.as_completed(futures))
        return _collect(chunks, total, progress, finished)
    except KeyboardInterrupt:
        cancel = True  # wait for the chunks under way only, not for all the others
        raise
    finally:
        pool.shutdown(cancel_futures=cancel)


def _run_on_ray(job: ReachabilityJob, chunks: list[np.ndarray],
                progress: Callable[[int, int], None] | None) -> list[tuple]:
    try:
        import ray
    except ImportError:
        raise InputError("ray_address", RAY_MISSING) from None
    ray.init(address=job.ray_address, ignore_reinit_error=True, log_to_driver=False)
    actors = [ray.remote(_RayWorker).remote(job) for _ in range(job.workers)]
    total = sum(len(chunk) for chunk in chunks)

    def finished() -> Iterator[tuple[int, list[tuple]]]:
        # Every actor holds one chunk at a time; a finished actor takes the next.
        queue = list(enumerate(chunks))
        pending = {}
        for actor in actors:
            if queue:
                index, chunk = queue.pop(0)
                pending[actor.solve.remote(chunk)] = (index, actor)
        while pending:
            (ref,), _ = ray.wait(list(pending))
            index, actor = pending.pop(ref)
            yield index, ray.get(ref)
            if queue:
                next_index, chunk = queue.pop(0)
                pending[actor.solve.remote(chunk)] = (next_index, actor)

    return _collect(chunks, total, progress, finished())


def write_outputs(reach_map: ReachabilityMap, job: ReachabilityJob,
                  out_dir: str | Path) -> dict[str, Path]:
    """CSV, Fig. 13 scatter and Fig. 14 histogram in ``out_dir``: {kind: path}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / CSV_NAME, "scatter": out / SCATTER_NAME,
             "histogram": out / HISTOGRAM_NAME}
    with open(paths["csv"], "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["x", "y", "z", "status", "method", "sdp_calls", "seconds",
                         "cpu_seconds", "distance_bound"])
        for target, status, method, calls, seconds, cpu, bound in zip(
                reach_map.targets, reach_map.statuses, reach_map.methods,
                reach_map.sdp_calls, reach_map.seconds, reach_map.cpu_seconds,
                reach_map.distance_bounds):
            writer.writerow([*(f"{v:.6f}" for v in target), status, method or "", int(calls),
                             f"{seconds:.6f}", f"{cpu:.6f}",
                             "" if np.isnan(bound) else f"{bound:.3e}"])
    _plot_scatter(reach_map, job, paths["scatter"])
    _plot_histogram(reach_map, paths["histogram"])
    return paths


def _plot_scatter(reach_map: ReachabilityMap, job: ReachabilityJob, path: Path) -> None:
    figure = Figure(figsize=(7, 6))
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(projection="3d")
    statuses = np.array(reach_map.statuses)
    for status, colour in CLASS_COLOURS.items():
        chosen = reach_map.targets[statuses == status]
        if not len(chosen):
            continue  # no empty entries in the legend
        # Flat colours without edges: the PNG of 10000 points stays small.
        axes.scatter(*chosen.T, s=CLASS_SIZES[status], c=colour, linewidths=0,
                     depthshade=False,
                     label=f"{status} ({len(chosen)})")
    axes.scatter([0], [0], [0], marker="^", s=10, c="black", label="robot base")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_zlabel("z (m)")
    centre = ", ".join(f"{v:g}" for v in job.box_center)
    axes.set_title(f"Reachability of {len(statuses)} samples, {job.box_size:g} m box "
                   f"at ({centre})")
    axes.legend(loc="upper left", markerscale=2, fontsize=8, framealpha=0.8)
    figure.savefig(path, dpi=100)


def _plot_histogram(reach_map: ReachabilityMap, path: Path) -> None:
    figure = Figure(figsize=(6, 4))
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    calls = reach_map.sdp_calls[np.array(reach_map.statuses) == Status.CONVERGED]
    if len(calls):
        # From 0: most reachable samples need no SDP (the joint-space polish reaches them).
        axes.hist(calls, bins=np.arange(-0.5, calls.max() + 1.5), color="green")
        share = np.mean(calls <= FEW_SDP_CALLS)
        axes.axvline(FEW_SDP_CALLS + 0.5, color="black", linestyle="--", linewidth=1,
                     label=f"{FEW_SDP_CALLS} SDP calls (the paper's Fig. 14 mark)")
        axes.legend(fontsize=8)
        axes.set_title(f"{100 * share:.1f}% of {len(calls)} reachable samples within "
                       f"{FEW_SDP_CALLS} SDP calls")
    axes.set_xlabel("SDP calls")
    axes.set_ylabel("reachable samples")
    # Counts and calls are whole numbers: no half-integer ticks.
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes.yaxis.set_major_locator(MaxNLocator(integer=True))
    figure.tight_layout()
    figure.savefig(path, dpi=120)
