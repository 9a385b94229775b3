"""Algorithms 2 and 3 of Section 3.3 on a ``optimization.Search``.

Both move a grasp on the unit-size object; the search certifies every grasp they
produce (step 1 of Algorithm 2) and keeps the history and the best.
"""

import numpy as np

from ..bmi import SemidefiniteRelaxation, SequentialSdpOptions, dot
from ..grasp.sos import quality_program, set_radius

# Step 2 of Algorithm 2: the r a step may end at, as a fraction below the current bound
# (see sos.backed_off_multipliers), and the weight of -r against Algorithm 1's rank term.
BACKOFF = 0.1
RADIUS_WEIGHT = 10.0
# After step 2 the move is tried 2, 4, ... times as long while the certified r grows.
LONGEST_STRIDE = 8
# Algorithm 2 has converged when the bound has moved less than this (relative) for
# STALLED iterations; Algorithm 3 when its bracket is that narrow.
STEADY = 1e-4
STALLED = 3
# Algorithm 3: a BMI at r counts as feasible at this rank gap; the grasp is re-certified
# exactly anyway, so nothing rests on it. Its cost pulls the BMI towards the best grasp
# found (the bisection's r changes little between steps), with this weight. Algorithm 1
# runs without its random draws there: each row copy of a vertex (sos._row_copies)
# would draw its own, and the copies' linearisation points would disagree.
SEARCH_RANK_TOLERANCE = 1e-4
SEARCH_ITERATIONS = 15
ANCHOR_WEIGHT = 0.1


def bilinear_alternation(search, iterations):
    """Algorithm 2: step 1 certifies V (search.evaluate), step 2 moves V with L2 fixed.

    Step 2 maximises r over the contacts, cone axes and edges subject to (28a) with the
    multipliers of step 1 (backed off by BACKOFF), r no lower than they certify: a BMI,
    bilinear through x x e. The move it finds is then stretched while that pays
    (a line search; each stretched grasp is a real grasp, snapped and certified).
    """
    problem = search.problem
    steady = 0
    for iteration in range(1, iterations + 1):
        current = search.current
        multipliers = search.backed_off(current, BACKOFF)
        if multipliers is None:
            return
        program, geometry, certificate = quality_program(
            search.shape, problem.contacts, problem.friction_coefficient, problem.cone_edges,
            search.weight_inverse, multipliers=multipliers)
        program.add_inequality_constraint([certificate.radius
                                           - (1.0 - BACKOFF) * current.radius])
        program.set_cost(-RADIUS_WEIGHT * certificate.radius)
        bmi = search.solve(program, iteration, SequentialSdpOptions(seed=iteration))
        if search.cancelled:
            return
        moved = current
        if bmi.status == "converged":
            moved = _line_search(search, current, search.grasp_from(bmi, geometry))
            if moved is None:
                return
        search.record(iteration, moved)
        steady = steady + 1 if abs(moved.radius - current.radius) <= STEADY * abs(
            current.radius) else 0
        if steady >= STALLED:
            return


def _line_search(search, current, stepped):
    """Return the best certified grasp along current -> stepped, up to LONGEST_STRIDE."""
    best = search.evaluate(stepped)
    stride = 2.0
    while best is not None and stride <= LONGEST_STRIDE:
        candidate = search.evaluate(search.extrapolate(current.grasp, stepped, stride))
        if candidate is None or candidate.radius <= best.radius:
            break
        best, stride = candidate, 2.0 * stride
    return best


def binary_search(search, iterations):
    """Algorithm 3: bisect r; at each r one BMI over L1, L2, V, x, e, c together.

    The BMI is built once with r as a replaceable constant. r starts between the start's
    certified bound and ``_radius_ceiling``.
    """
    problem = search.problem
    best = search.current
    program, geometry, certificate = quality_program(
        search.shape, problem.contacts, problem.friction_coefficient, problem.cone_edges,
        search.weight_inverse, radius=best.radius)
    relaxation = SemidefiniteRelaxation(program)
    lower, upper = best.radius, _radius_ceiling(search.weight_inverse)
    options = SequentialSdpOptions(max_iterations=SEARCH_ITERATIONS,
                                   rank_tolerance=SEARCH_RANK_TOLERANCE, randomize=False)
    for iteration in range(1, iterations + 1):
        radius = 0.5 * (lower + upper)
        set_radius(relaxation, radius)
        program.set_cost(_anchor(search, best, geometry, certificate))
        bmi = search.solve(relaxation, iteration, options)
        if search.cancelled:
            return
        if bmi.status == "converged":
            lower = radius
            candidate = search.evaluate(search.grasp_from(bmi, geometry))
            if candidate is None:
                return
            if candidate.radius > best.radius:
                best = candidate
        else:
            upper = radius
        search.record(iteration, best)
        if upper - lower <= STEADY * upper:
            return


def _radius_ceiling(weight_inverse):
    """Return an r that no grasp on a unit-size object reaches.

    The ball's support in a direction a with a'Q^-1 a = 1 is r, the hull's is max_k V_k'a,
    and |e| = 1, |x x e| <= 1 bound the latter along pure forces and pure torques.
    """
    return min(1.0 / np.sqrt(np.linalg.eigvalsh(weight_inverse[:3, :3])[-1]),
               1.0 / np.sqrt(np.linalg.eigvalsh(weight_inverse[3:, 3:])[-1]))


def _anchor(search, evaluation, geometry, certificate):
    """ANCHOR_WEIGHT |y - y_best|^2 over the grasp's variables and the multipliers."""
    grasp = evaluation.grasp
    pairs = [(geometry.points, grasp.points), (geometry.axes, grasp.normals),
             (geometry.quaternions, grasp.quaternions(search.base)),
             (geometry.edges, grasp.edges)]
    upper = np.triu_indices(certificate.multipliers.shape[1])
    pairs += [(h[upper], v[upper]) for h, v in zip(certificate.multipliers,
                                                   evaluation.bound.multipliers)]
    gaps = [e - v for expressions, values in pairs
            for e, v in zip(np.ravel(expressions), np.ravel(values))]
    return ANCHOR_WEIGHT * dot(gaps, gaps)


ALGORITHMS = {"alternation": bilinear_alternation, "binary-search": binary_search}
