"""Algorithms 2 and 3 of Section 3.3 on a ``optimization.Search``.

Both move a grasp on the unit-size object; the search certifies every grasp they
produce (step 1 of Algorithm 2) and keeps the history and the best. They use the search
through a narrow interface only: ``current``, ``weight_inverse``, ``new_program``,
``point_of``, ``grasp_values``, ``grasp_at``, ``evaluate``, ``solve_sdp``, ``solve``,
``record``, ``cancelled``, ``posture`` (and ``facet_search`` its ``faceted``, ``shape``,
``problem``, ``base``, ``weight``, ``stop_requested``, and it sets ``facet_counts``).
"""

import itertools
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from ..bmi import SemidefiniteRelaxation, SequentialSdpOptions, dot
from ..bmi.linearization import linearize, variable_indices
from ..grasp.sos import add_certificate, set_radius
from .facet_search import best_on_facets
from .robot_facets import climb_on_facets
from ..status import Status

if TYPE_CHECKING:  # names used in annotations only
    from ..bmi import BilinearProgram
    from ..grasp.sos import Certificate, GraspGeometry
    from .optimization import Evaluation, Search

# Algorithm 2, step 2: a trust-region step on the first-order model of the BMI. The
# region's radius over the contacts, cone axes and edges (on the unit-size object) starts
# at TRUST_START, grows after a step that raised the certified bound and shrinks after one
# that did not; the multipliers H_k get the same radius relative to their size. The
# alternation ends when the region is below TRUST_END, or after STALLED accepted steps
# that each raised the bound by less than STEADY (relative).
TRUST_START, TRUST_GROWTH, TRUST_SHRINK, TRUST_MAX, TRUST_END = 0.3, 1.5, 0.5, 1.0, 2e-3
STEADY = 1e-4
STALLED = 3
# With a robot, each step costs ~1 s (its SDP carries the kinematics): on the Fig. 21 can
# from its tip the climb gains 0.1-0.3% a step after ~20 steps, for 1-2% more in 40.
ROBOT_STEADY = 1e-3
# A grasp of the facet search (facet_search) is climbed this many steps, and with a robot
# on a faceted object each other assignment's planned grasp (robot_facets).
CLIMB_STEPS = 8
# Algorithm 3: a BMI at r counts as feasible at this rank gap; the grasp is re-certified
# exactly anyway, so nothing rests on it. Its cost pulls the BMI towards the best grasp
# found (the bisection's r changes little between steps), with this weight. Algorithm 1
# runs without its random draws there: each row copy of a vertex (sos._row_copies)
# would draw its own, and the copies' linearisation points would disagree.
SEARCH_RANK_TOLERANCE = 1e-4
SEARCH_ITERATIONS = 15
ANCHOR_WEIGHT = 0.1
BRACKET_GROWTH = 1.25


def bilinear_alternation(search: "Search", iterations: int) -> None:
    """Algorithm 2: step 1 certifies V (search.evaluate), step 2 moves V.

    The paper's step 2 fixes the multipliers L2 of step 1 and solves the BMI in V. We
    measured that this stalls short of the optimum (the sphere of Fig. 15-17 at 93-97% of
    the best Q1, both with Algorithm 1 and with V linearised): at a grasp where several
    hull facets are equally near, the fixed L2 weigh them as step 1 chose, and no move of
    V alone raises the bound those weights certify. So step 2 moves V and L2 together
    (``TrustRegionStep``). On a faceted object, where the steps cannot take a contact off
    its facet, ``facet_search.best_on_facets`` chooses the facets and climbs its grasps
    (one iteration); with a robot on a faceted object ``robot_facets.climb_on_facets``
    does, with the robot's reachable set. Where it returns nothing (none certified,
    cancelled) the climb runs as on other objects.
    """
    if search.robot_on_facets:
        climb_on_facets(search, iterations)
        return
    step = TrustRegionStep(search)
    found = best_on_facets(search, lambda evaluation: _climb(step, evaluation)) \
        if search.faceted else None
    if found is not None:
        # The search climbs its grasps itself and polishes them on the exact Q1; a further
        # climb would only trade exact Q1 for bound, and the result is by exact Q1 there.
        if found.q1 > search.current.q1:
            search.record(found)
        return
    record_climb(search, step, iterations)


def record_climb(search: "Search", step: "TrustRegionStep", steps: int) -> None:
    """Record up to ``steps`` steps of the climb from ``search.current``, one entry each.

    The climb ends early after STALLED accepted steps that each raised the bound by less
    than STEADY (ROBOT_STEADY with a robot, whose steps cost ~1 s each).
    """
    stalled = 0
    steady = ROBOT_STEADY if search.posture is not None else STEADY
    for evaluation in itertools.islice(step.climb(search.current), steps):
        previous = search.current
        if evaluation is not previous:
            gain = (evaluation.radius - previous.radius) / abs(previous.radius)
            stalled = stalled + 1 if gain < steady else 0
        search.record(evaluation)
        if stalled >= STALLED:
            return


class TrustRegionStep:
    """Step 2 of Algorithm 2 as a trust-region step on the BMI of Algorithm 3.

    It maximises r on the first-order expansion (``bmi.linearize``) of that BMI about a
    certified grasp and its multipliers, within ``radius`` over the grasp's (and a
    robot's) variables and ``radius`` relative over the multipliers H_k. The move is
    snapped onto the contact region and certified by step 1 again.
    """

    def __init__(self, search: "Search"):
        self.search = search
        self.program, self.geometry, self.certificate = quality_program(
            search, for_relaxation=False)
        self.program.set_cost(-self.certificate.radius)
        self.moving = range(self.certificate.first_variable)
        self.multipliers = variable_indices(
            self.certificate.multipliers[:, *np.triu_indices(7)])

    def climb(self, evaluation: "Evaluation") -> Iterator["Evaluation"]:
        """Yield the current grasp after each step from ``evaluation``; stop if cancelled.

        The region grows after a step that raised the certified bound and shrinks after
        one that did not; the climb ends once it is below TRUST_END. With a robot it
        starts again at TRUST_START if it gained more than ROBOT_STEADY since it last
        did: near a poor start (the nonlinear can's tip, a contact on the rim, Q1 8e-4)
        long steps fail to restore onto the kinematics, the region collapses while the
        bound still rises sevenfold, and a fresh region from there takes long steps again.
        """
        radius, since = TRUST_START, evaluation.radius
        while True:
            if radius < TRUST_END:
                if self.search.posture is None or \
                        not evaluation.radius > since + ROBOT_STEADY * abs(since):
                    return
                radius, since = TRUST_START, evaluation.radius
            candidate = self.take(evaluation, radius)
            if self.search.cancelled:
                return
            if candidate is not None:
                evaluation, radius = candidate, min(TRUST_MAX, TRUST_GROWTH * radius)
            else:
                radius *= TRUST_SHRINK
            yield evaluation

    def take(self, current: "Evaluation", radius: float) -> "Evaluation | None":
        """Return the certified grasp one step reaches if it beats ``current``, else None."""
        search = self.search
        point = search.point_of(current, self.program, self.geometry, self.certificate)
        if point is None:
            return None
        size = np.linalg.norm(point[self.multipliers])
        expanded = linearize(self.program, point,
                             [(self.moving, radius), (self.multipliers, radius * size)])
        if search.posture is not None and search.posture.separations:
            expanded.add_inequality_constraint(search.posture.separation_rows(point))
        solution = search.solve_sdp(SemidefiniteRelaxation(expanded))
        if solution is None or solution.status != Status.FEASIBLE:
            return None
        candidate = search.evaluate(search.grasp_at(solution.z, self.geometry),
                                    floor=current.radius)
        if candidate is None or not candidate.radius > current.radius:
            return None
        return candidate


def quality_program(search: "Search", radius: float | None = None, for_relaxation: bool = True
                    ) -> tuple["BilinearProgram", "GraspGeometry", "Certificate"]:
    """Build the BMI of Algorithm 3: the search's grasp program under eq. 28's certificate.

    Returns (program, geometry, certificate); ``radius`` and ``for_relaxation`` as in
    ``sos.add_certificate``.
    """
    program, geometry = search.new_program()
    certificate = add_certificate(program, geometry.vertices(), search.weight_inverse, radius,
                                  for_relaxation)
    return program, geometry, certificate


def _climb(step, evaluation):
    """Run up to CLIMB_STEPS trust-region steps from a certified grasp; return the last."""
    for evaluation in itertools.islice(step.climb(evaluation), CLIMB_STEPS):
        pass
    return evaluation


def binary_search(search: "Search", iterations: int) -> None:
    """Algorithm 3: bisect r; at each r one BMI over L1, L2, V, x, e, c together.

    The BMI is built once with r as a replaceable constant. The bracket starts at the
    start's certified bound: r grows by BRACKET_GROWTH per feasible r until one fails
    (or ``_radius_ceiling`` is reached), and is then bisected. Without that first phase
    the bisection would spend its costliest BMIs far above any grasp's Q1, where Algorithm
    1 cannot converge and can prove nothing either. r counts as feasible when Algorithm 1
    converges, or when trust-region steps from the best grasp (``TrustRegionStep``) reach
    a grasp certified at r: either way a grasp shows it. On a faceted object the facet
    search (``facet_search``) chooses the facets first. With a robot, and from the facet
    search's grasp, there is no Algorithm 1 step (see the code).
    """
    if search.robot_on_facets:
        # With a robot the step at r is a climb of CLIMB_STEPS (below), which on a faceted
        # object stays on one assignment: the facets are searched and climbed as in
        # Algorithm 2, with as many steps as the bisection's climbs would take.
        climb_on_facets(search, iterations * CLIMB_STEPS)
        return
    best = search.current
    step = found = None
    if search.faceted:
        # As in the alternation, the facet search first: the bracket then starts from the
        # best facets it finds rather than from the start's.
        step = TrustRegionStep(search)
        found = best_on_facets(search, lambda evaluation: _climb(step, evaluation))
        if search.cancelled:
            return
        if found is not None and found.q1 > best.q1:
            best = found
            search.record(best)
    # With a robot, Algorithm 1 on this BMI (kinematics and certificate together) took
    # ~30 s per r and never converged on the can of Fig. 21-23: there the step at r is
    # the climb alone: r then only brackets the climbs (a climb that falls short of r
    # lowers the bracket's top without proving anything about r). The same once the
    # facet search has returned a grasp (better than the start's or not): on the pebble
    # its SDPs took 2-6 s each and left rank gaps of 25-84 after 7 (the diamond: 15-18
    # after 15), 70 s per r for nothing.
    with_bmi = search.posture is None and found is None
    if with_bmi:
        program, geometry, certificate = quality_program(search, radius=best.radius)
        relaxation = SemidefiniteRelaxation(program)
    lower, upper, ceiling = best.radius, None, _radius_ceiling(search.weight_inverse)
    stuck = None  # the grasp a climb last left unmoved: a climb from it moves it no more
    options = SequentialSdpOptions(max_iterations=SEARCH_ITERATIONS,
                                   rank_tolerance=SEARCH_RANK_TOLERANCE, randomize=False)
    for _ in range(iterations):
        radius = min(BRACKET_GROWTH * lower, ceiling) if upper is None \
            else 0.5 * (lower + upper)
        bmi = None
        if with_bmi:
            set_radius(relaxation, radius)
            program.set_cost(_anchor(search, best, geometry, certificate))
            bmi = search.solve(relaxation, options)
            if search.cancelled:
                return
        converged = bmi is not None and bmi.status == Status.CONVERGED
        if converged:
            lower = radius
            candidate = search.evaluate(search.grasp_at(bmi.x, geometry))
            if candidate is not None and candidate.radius > best.radius:
                best = candidate
        elif best is not stuck:
            # The BMI decided nothing: a climb from the best grasp may still reach a grasp
            # certified at r.
            step = step or TrustRegionStep(search)
            learned = _separations(search)
            climbed = _climb(step, best)
            # A climb that learned collision planes (a robot's) climbs otherwise next time.
            stuck = best if climbed is best and _separations(search) == learned else None
            best = climbed
        if search.cancelled:
            return
        if best is stuck and not with_bmi:
            # The climb does not depend on r, and it learned nothing: at every later r it
            # would climb from this grasp as it just did, and end here again.
            return
        if best.radius >= radius:
            lower = best.radius
        elif not converged:
            upper = radius
        if upper is not None and lower >= upper:
            upper = None  # a climb went past the bracket: grow it again from there
        search.record(best)
        if upper is not None and upper - lower <= STEADY * upper:
            return


def _separations(search):
    """How many collision planes the search's posture has learned (0 without a robot)."""
    return 0 if search.posture is None else len(search.posture.separations)


def _radius_ceiling(weight_inverse):
    """Return an r that no grasp on a unit-size object reaches.

    The ball's support in a direction a with a'Q^-1 a = 1 is r, the hull's is max_k V_k'a,
    and |e| = 1, |x x e| <= 1 bound the latter along pure forces and pure torques.
    """
    return min(1.0 / np.sqrt(np.linalg.eigvalsh(weight_inverse[:3, :3])[-1]),
               1.0 / np.sqrt(np.linalg.eigvalsh(weight_inverse[3:, 3:])[-1]))


def _anchor(search, evaluation, geometry, certificate):
    """ANCHOR_WEIGHT |y - y_best|^2 over the grasp's variables and the multipliers."""
    pairs = search.grasp_values(evaluation.grasp, geometry)
    upper = np.triu_indices(certificate.multipliers.shape[1])
    pairs += [(h[upper], v[upper]) for h, v in zip(certificate.multipliers,
                                                   evaluation.bound.multipliers)]
    gaps = [e - v for expressions, values in pairs
            for e, v in zip(np.ravel(expressions), np.ravel(values))]
    return ANCHOR_WEIGHT * dot(gaps, gaps)


ALGORITHMS = {"alternation": bilinear_alternation, "binary-search": binary_search}
