"""Algorithm 1: sequential SDP for the feasibility (or optimisation) of a BMI.

Step 0 minimises the trace of the lifted blocks (the trace heuristic). If that SDP is
infeasible, so is the BMI: status ``infeasible``, with Clarabel's Farkas certificate
re-checked in ``relaxation``. Each later step minimises the linearisation
trace(X) - 2 x_lin' x, whose value t_k (Lemma 1) is >= trace(X) - x'x >= 0 and is 0
exactly when every block has rank one, i.e. when x solves the BMI.

Two additions of Section 2.3 and of our own prototype: x_lin is drawn from
N(x_k, X_k - x_k x_k') (the randomisation step), and when t_k stalls the linearisation
restarts from a fresh draw around the first relaxation's solution. A caller that holds a
near-solution (``SequentialSdpOptions.start``) may linearise the first step there instead.

Without a cost, x_k is also polished (``polish``) once the rank gap is below
``polish_gap``: Gauss-Newton steps on the BMI itself from x_k and from a point drawn about
it. A polished point that satisfies the program and the caller's ``accept`` check ends the
run as ``converged`` (``polished`` set); otherwise the iterations go on as above. Where
most polishes fail, the next waits for the rank gap to halve (``polish_backoff``).

Without a cost, the SDPs whose points only seed a polish or the next step (the first
relaxation too, unless ``loose_first_relaxation`` is off) are solved to
``intermediate_tolerance`` (the first to ``first_relaxation_tolerance``, and where its
polish does not end the run, again to ``iteration_start_tolerance``). A loose
solve's word is never final: one that fails, or is infeasible without a certificate that
verifies, is solved again tightly, and a run that ends without converging from a loose
first relaxation solves it tightly once more, so that an infeasibility within the loose
tolerance is still proved.

With a cost (Section 2.3, "it is also possible to optimize"), every step minimises
cost + w_k (trace(X) - 2 x_lin' x) and w_k grows while the rank gap does not close; the
step-0 value of the cost alone is a certified lower bound of the BMI's optimum.
"""

from __future__ import annotations

from collections.abc import Callable
import time
from dataclasses import dataclass, field

import numpy as np

from .polish import polisher_for
from .polynomial import evaluate
from .program import BilinearProgram
from .relaxation import SemidefiniteRelaxation
from ..status import Status

_TIGHT_BELOW_GAP = 1e-3


@dataclass
class SequentialSdpOptions:
    """Knobs of Algorithm 1; the defaults suit problems scaled to unit size."""

    max_iterations: int = 60
    rank_tolerance: float = 1e-6
    # Without it, symmetric problems (any grasp of a sphere) sit at x = 0 forever.
    randomize: bool = True
    # Draw at every step (True) or linearise at x_k itself and draw only at the first
    # point after a restart (False). Grasp postures need False: a draw from the wide
    # first relaxation of the kinematic blocks never settles (0/6 seeds vs 6/6).
    randomize_every_step: bool = True
    # Restart from the first relaxation when t_k has not halved in this many iterations.
    stall_iterations: int = 5
    # Below this t_k the iterations are closing in, however slowly: never restart there.
    restart_floor: float = 1e-3
    seed: int = 0
    # Optimisation only: initial weight of the rank term and its growth per stalled step.
    rank_weight: float = 1.0
    rank_weight_growth: float = 2.0
    # Feasibility only: polish the BMI from x_k (bmi.polish) once the rank gap is below
    # this, and stop if the polished point satisfies the program and the caller's check.
    # Measured on unit-size grasps: the first relaxation of linearised cones has gaps of
    # 20-25 and polishes from it failed 59/60 times, those of nonlinear cones 8-9 (most
    # succeed); after one iteration gaps are 5-10 and polishes mostly succeed.
    polish_gap: float = 12.0
    polish_tolerance: float = 1e-7
    # Besides x_k itself, polish this many points drawn about it, while at least
    # polish_draw_rate of this run's polishes have succeeded. Measured: on
    # polyhedra and meshes 1 in 5 polishes succeeds, and the failed draws cost more QPs
    # than the SDPs they save; on smooth shapes most succeed.
    polish_draws: int = 2
    polish_draw_rate: float = 0.3
    # Below that rate, the next polish waits for the rank gap to fall below this fraction
    # of the last failed one's. Measured: on config/torus.yaml 57 polishes in 58 failed,
    # one per step of a slow descent, 60% of the plan's time; with the wait 7 were
    # tried (1.4 s of CPU instead of 3.1 s; 61 SDPs instead of 57). On the peers' cube and mesh
    # (24 seeds) 40% and 18% fewer QPs for 0.6 more SDPs.
    polish_backoff: float = 0.5
    # Feasibility only: Clarabel's gap and feasibility tolerances on the first SDP and
    # those after it while the rank gap is above 1e-3 (their points only seed a polish and
    # the next linearisation); tight again below, where Algorithm 1 may converge on rank
    # alone. Measured: the first relaxation loose takes 5-7 interior-point iterations
    # instead of 10 on nonlinear cones; 1e-4 gave no fewer SDP iterations over 24 seeds.
    intermediate_tolerance: float = 1e-5
    # Feasibility only: the first relaxation's tolerance when loose (below): its point
    # seeds the first polish's draws and the restarts. Measured against 1e-5: 4
    # interior-point iterations instead of 6 on the nonlinear sphere (0.4 ms of 1.3), 5
    # instead of 6 on the ellipsoid and cylinder; every plan of the peers' problems still
    # converges, SDPs per plan on the cube and the mesh 1.28 and 1.20 -> 1.17 and 1.17 (64
    # seeds; over 16 the mesh 1.12 -> 1.19, the cube 1.06 -> 1.00), 248 SDPs instead of
    # 264 on 128 plans of the Fig. 10-12 polyhedra, 193 instead of 359 on 8 of the torus
    # mesh (test_surfaces). 1e-3 failed the torus' seed 0 (restarts about a cruder point),
    # hence iteration_start_tolerance below: a looser first relaxation (the planner's on
    # smooth objects) seeds only the first polish.
    first_relaxation_tolerance: float = 3e-4
    # Feasibility only: where the first polish does not end the run, a first relaxation
    # looser than this is solved again to it, and Algorithm 1 linearises and restarts about
    # that point, as from a first relaxation of this tolerance. Measured with a 3e-3 first
    # relaxation on the torus (config/torus.yaml, seeds 0-7): the same SDPs as 3e-4 plus
    # this one per attempt; linearised and restarted about the 3e-3 point instead, 509
    # SDPs instead of 416 (seed 0: 62 instead of 22).
    iteration_start_tolerance: float = 3e-4
    # Feasibility only: the first relaxation loose too (first_relaxation_tolerance). Off
    # for grasp postures, which linearise at the first relaxation's x_k itself and
    # restart from its moments: measured, a loose one there turned
    # config/robot_cylinder_linearized.yaml from converged (in 208 SDPs) to not converged.
    loose_first_relaxation: bool = True
    # A warm start: a point of the program's variables (a near-solution, such as the last
    # x of a neighbouring program) at which the first step is linearised instead of the
    # first relaxation's solution. It only moves where the iterations start: the first
    # relaxation is still solved (its infeasibility still decides) and restarts return
    # to it.
    start: np.ndarray | None = None


@dataclass
class IterationReport:
    """What a progress callback sees after every SDP call (iteration 0: the first relaxation)."""

    iteration: int
    sdp_calls: int
    rank_residual: float
    cost: float
    elapsed_seconds: float


@dataclass
class BmiResult:
    """Status, solution and solver details of one run of Algorithm 1.

    status: ``converged`` (t_k below tolerance: x solves the BMI to that tolerance),
    ``infeasible`` (the rank relaxation is infeasible: no solution exists),
    ``not_converged`` (nothing can be inferred), ``cancelled`` or ``solver_failed``.
    """

    status: Status
    x: np.ndarray | None = None
    rank_residuals: list[float] = field(default_factory=list)
    sdp_calls: int = 0
    build_seconds: float = 0.0
    solver_seconds: float = 0.0
    total_seconds: float = 0.0
    solver_iterations: list[int] = field(default_factory=list)
    solver_status: str = ""
    infeasibility_certified: bool = False
    relaxation_lower_bound: float | None = None
    cost: float | None = None
    restarts: int = 0
    # Converged by polishing x_k (and accepted by the caller's check), not by rank gap.
    polished: bool = False
    residual: float | None = None  # the program's largest violation at a polished x
    polish_attempts: int = 0
    polish_seconds: float = 0.0
    # trace(X) - x'x per iteration, summed over blocks: what convergence is judged on
    # (t_k also counts the distance to the randomised linearisation point).
    rank_gaps: list[float] = field(default_factory=list)

    @property
    def rank_residual(self) -> float | None:
        return self.rank_residuals[-1] if self.rank_residuals else None

    @property
    def rank_gap(self) -> float | None:
        return self.rank_gaps[-1] if self.rank_gaps else None

    def value(self, expressions) -> np.ndarray:
        """Evaluate polynomials of the program's variables at the solution."""
        return evaluate(expressions, self.x)


def solve_bmi(problem: BilinearProgram | SemidefiniteRelaxation,
              options: SequentialSdpOptions | None = None,
              progress: Callable[[IterationReport], None] | None = None,
              should_stop: Callable[[], bool] | None = None,
              accept: Callable[[np.ndarray], bool] | None = None) -> BmiResult:
    """Run Algorithm 1 on a ``BilinearProgram`` or an already built relaxation.

    Passing a ``SemidefiniteRelaxation`` reuses its SDP (only costs change), which is
    how callers solve many instances of one problem structure cheaply. ``should_stop``
    is polled before every SDP and after every interior-point iteration inside one;
    once it says stop, the status is ``cancelled``. ``accept(x)`` is the caller's own
    check of a polished point: one it refuses does not end the run (Algorithm 1 goes
    on), one it takes ends it as ``converged`` with ``polished`` set. Without ``accept``
    a polished point is taken on the program's residuals alone.
    """
    options = options or SequentialSdpOptions()
    start = time.perf_counter()
    if isinstance(problem, SemidefiniteRelaxation):
        relaxation, build_seconds = problem, 0.0
    else:
        relaxation = SemidefiniteRelaxation(problem)
        build_seconds = relaxation.build_seconds
    run = _Run(relaxation, options, progress, should_stop, start, accept)
    result = run.execute()
    result.build_seconds = build_seconds
    result.total_seconds = time.perf_counter() - start
    return result


class _Run:
    def __init__(self, relaxation, options, progress, should_stop, start, accept):
        self.relaxation = relaxation
        self.accept = accept
        self.options = options
        self.progress = progress
        self.should_stop = should_stop or (lambda: False)
        self.start = start
        self.rng = np.random.default_rng(options.seed)
        self.polish_rng = np.random.default_rng([options.seed, 1])
        self.polish_successes = 0
        self.polish_below = np.inf  # no polish above this rank gap (_polish)
        self.trace = relaxation.trace_cost()
        # The variables in some block, whose squares trace(X) - x'x subtracts.
        self.lifted_x = np.concatenate([[]] + list(relaxation.components)).astype(int)
        self.cost_vector, self.cost_constant = relaxation.lifted_cost()
        self.has_cost = bool(np.any(self.cost_vector))
        self.result = BmiResult(status=Status.NOT_CONVERGED)

    def execute(self):
        result = self.result
        if self.has_cost:
            first = self._call(self.cost_vector)
            if first is None or first.status != Status.FEASIBLE:
                return self._finish_first(first)
            result.relaxation_lower_bound = self._cost_at(first.z)
        weight = self.options.rank_weight
        first_cost = self.cost_vector * self.has_cost + weight * self.trace
        # Feasibility: the first relaxation is solved loosely too (its point only seeds
        # the polish and the linearisation); _call re-solves it tightly unless Clarabel
        # calls it solved, and _confirm_infeasibility does at the end of a failed run.
        loose_first = not self.has_cost and self.options.loose_first_relaxation
        first = self._call(first_cost,
                           self.options.first_relaxation_tolerance if loose_first else None)
        if first is None or first.status != Status.FEASIBLE:
            return self._finish_first(first)
        # Iteration 0 is the first relaxation; a polish may end the run right after it.
        self._report(0, self._rank_gap(first.z))
        if not self.has_cost and self._rank_gap(first.z) <= self.options.polish_gap \
                and self._polish(first.z, self.options.polish_draws, first=True):
            return result
        if loose_first and self.options.first_relaxation_tolerance \
                > self.options.iteration_start_tolerance:
            first = self._call(first_cost, self.options.iteration_start_tolerance)
            if first is None or first.status != Status.FEASIBLE:
                return self._finish_first(first)
        if self.options.start is None:
            x_lin = self._linearization_point(first.z, self.options.randomize_every_step)
        else:
            x_lin = [np.asarray(self.options.start, dtype=float)[members]
                     for members in self.relaxation.components]
        z = first.z
        best, best_at = np.inf, 0
        gap = self._rank_gap(first.z)
        for iteration in range(1, self.options.max_iterations + 1):
            spread = self._spread(x_lin)
            linearized_rank = self.trace - 2.0 * spread
            q = self.cost_vector * self.has_cost + weight * linearized_rank
            loose = not self.has_cost and gap > _TIGHT_BELOW_GAP
            solution = self._call(q, self.options.intermediate_tolerance if loose else None)
            if solution is None:
                return result
            if solution.status != Status.FEASIBLE:
                result.status = Status.SOLVER_FAILED
                break
            z = solution.z
            around = z  # the point the next x_lin is drawn about
            # t_k of Lemma 1, summed over blocks: trace(X) - 2 x_lin'x + x_lin'x_lin.
            t = float(linearized_rank @ z + spread @ spread)
            result.rank_residuals.append(t)
            result.x = self.relaxation.variables(z)
            result.cost = self._cost_at(z) if self.has_cost else None
            self._report(iteration, t)
            # t_k >= trace(X) - x'x: the latter is what must vanish for rank one.
            gap = self._rank_gap(z)
            result.rank_gaps.append(gap)
            if gap <= self.options.rank_tolerance:
                result.status = Status.CONVERGED
                return result
            if not self.has_cost and gap <= min(self.options.polish_gap, self.polish_below) \
                    and self._polish(z, self.options.polish_draws, gap=gap):
                return result
            if t < 0.5 * best:
                best, best_at = t, iteration
            elif iteration - best_at >= self.options.stall_iterations \
                    and t > self.options.restart_floor:
                # Stuck at a rank gap: start over around the first relaxation's solution.
                around = first.z
                best, best_at = np.inf, iteration
                result.restarts += 1
                weight *= self.options.rank_weight_growth if self.has_cost else 1.0
            restarted = around is first.z
            x_lin = self._linearization_point(
                around, restarted or self.options.randomize_every_step)
        result.x = self.relaxation.variables(z)
        if loose_first:
            self._confirm_infeasibility(first_cost)
        return result

    def _confirm_infeasibility(self, first_cost):
        """Solve the first relaxation tightly after a run that failed from a loose one.

        A loose solve may call a relaxation solved that is infeasible by less than its
        tolerance; the tight one then gives the Farkas certificate a tight first solve
        would have given (the feasible set is the same for every cost).
        """
        solution = self._call(first_cost)
        if solution is not None and solution.status == Status.INFEASIBLE:
            self.result.status = Status.INFEASIBLE
            self.result.infeasibility_certified = solution.infeasibility_certified

    def _polish(self, z, draws, first=False, gap=np.inf):
        """Polish x_k, then ``draws`` points drawn about it; True once one is accepted.

        ``first``: z is the first relaxation's, whose x_k itself is not polished (below).
        The draws come from N(x_k, X_k - x_k x_k') like the randomisation step, but from
        their own generator, so Algorithm 1's own sequence is the same with or without.
        Also True, with status ``cancelled``, if a stop is asked for before polishing.
        """
        result = self.result
        if self.should_stop():
            result.status = Status.CANCELLED
            return True
        polisher = polisher_for(self.relaxation.program)
        # Tagged constants may have been replaced in the relaxation since it was built.
        for tag, constants in self.relaxation.tagged_constants().items():
            polisher.update_constants(tag, constants)
        # Laplace's estimate of the chance that a polish succeeds, from this run only (so
        # that a seed gives the same grasp whatever was planned before).
        if (self.polish_successes + 1) / (result.polish_attempts + 2) \
                < self.options.polish_draw_rate:
            draws = 0  # most polishes of this problem fail: only x_k is worth its QPs
        # The first relaxation's x_k is the trace heuristic's centre (x = 0 on a sphere):
        # measured on the peers problems, its polish failed 48 times in 48 (its first QP
        # has no solution), while the draws about it succeed on smooth shapes.
        for k in range(1 if first else 0, draws + 1):
            start = time.perf_counter()
            candidate = (self.relaxation.draw_variables(z, self.polish_rng) if k
                         else self.relaxation.variables(z))
            result.polish_attempts += 1
            x, _ = polisher.polish(candidate, self.options.polish_tolerance)
            self.polish_successes += x is not None
            result.polish_seconds += time.perf_counter() - start
            if x is not None and (self.accept is None or self.accept(x)):
                result.x, result.status, result.polished = x, Status.CONVERGED, True
                result.residual = polisher.violation(x)
                return True
        if (self.polish_successes + 1) / (result.polish_attempts + 2) \
                < self.options.polish_draw_rate:
            self.polish_below = self.options.polish_backoff * gap
        return False

    def _finish_first(self, solution):
        result = self.result
        if solution is None:
            return result
        if solution.status == Status.INFEASIBLE:
            result.status = Status.INFEASIBLE
            result.infeasibility_certified = solution.infeasibility_certified
        else:
            result.status = Status.SOLVER_FAILED
        return result

    def _call(self, q, tolerance=None):
        """Solve the relaxation with cost q, again tightly if a loose solve did not end solved.

        A loose solve's infeasibility is kept only with a certificate that verifies
        (``relaxation`` checks it to its own tolerance, whatever Clarabel's): failure and
        unproved infeasibility are only ever a tight solve's word.
        """
        if self.should_stop():
            self.result.status = Status.CANCELLED
            return None
        solution = self.relaxation.solve(q, tolerance, self.should_stop)
        self._count(solution)
        if tolerance is not None and solution.status in (Status.INFEASIBLE, Status.FAILED) \
                and not solution.infeasibility_certified:
            solution = self.relaxation.solve(q, None, self.should_stop)
            self._count(solution)
        if solution.status == Status.CANCELLED:
            self.result.status = Status.CANCELLED
            return None
        return solution

    def _count(self, solution):
        result = self.result
        result.sdp_calls += 1
        result.solver_seconds += solution.solver_seconds
        result.solver_iterations.append(solution.solver_iterations)
        result.solver_status = solution.solver_status

    def _cost_at(self, z):
        return float(self.cost_vector @ z + self.cost_constant)

    def _linearization_point(self, z, draw=True):
        """x_k of z itself, or a draw from N(x_k, X_k - x_k x_k') per block (Section 2.3)."""
        x = self.relaxation.draw_variables(z, self.rng) \
            if self.options.randomize and draw else z
        return [x[members] for members in self.relaxation.components]

    def _spread(self, points):
        """Place per-block linearisation points into a vector over the lifted z."""
        q = np.zeros(self.relaxation.num_lifted)
        for members, point in zip(self.relaxation.components, points):
            q[members] = point
        return q

    def _rank_gap(self, z):
        """Sum over blocks of trace(X_k) - x_k'x_k at the lifted point z."""
        return float(self.trace @ z - z[self.lifted_x] @ z[self.lifted_x])

    def _report(self, iteration, t):
        if self.progress is not None:
            result = self.result
            self.progress(IterationReport(iteration, result.sdp_calls, t,
                                          result.cost if result.cost is not None else 0.0,
                                          time.perf_counter() - self.start))
