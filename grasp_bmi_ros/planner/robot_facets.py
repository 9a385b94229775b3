"""A robot on a faceted object: the contacts' facets are chosen first, then planned.

With a robot, eq. 15-17 leave Algorithm 1 to choose each finger's facet and the posture
together, and it does not settle: the IRB140 and Robotiq hand on a 5 x 12 x 5 cm box
(config/robot_box.yaml) ended at a rank gap of 11.6 after 100 SDPs. With the facet of
every contact fixed (``facet_pins``: linear rows, c_i = n_k) the same plan converged in
41 SDPs. So the facets are chosen here, over ordered assignments (contact i is finger i,
so (0, 0, 5) and (5, 0, 0) differ). First, where steps 1-2 leave anything to plan, the
BMI with eq. 15-17 runs BMI_FIRST_ITERATIONS SDPs: a grasp it converges to, or its
certified infeasibility (every assignment at once), is the result, as before. Then:

1. What is proved before any plan. An assignment whose facet search bound
   (``facet_search.FacetSearch.upper_bounds``, sound for point contacts) is <= 0 has no
   force-closure grasp. A finger face farther from a facet's polygon than its chain
   reaches (``point_chain.ReachBound``, the sum of its link lengths, as ``grasp-bmi
   ik`` proves) never touches it, and no assignment with the pair is planned. (A
   relaxation of that one finger on that polygon, its face against the facet, was
   feasible for every pair we tried, out to a box 3 m away, and is not used.)
2. An order, which proves nothing. The hand's finger faces at the middle of their joint
   ranges (forward kinematics) have outward normals p_i; the contacts need them against
   the facets, -n_{k_i}, turned by one rotation of the hand. Assignments are planned by
   that rotation's misfit (``Rotation.align_vectors``'s root sum of squares, in steps of
   ALIGN_STEP: on the box 1.04 for two fingers on one face and the third opposite, 1.10
   for three faces) and then by the bound, highest first. On the box the facet search's best
   bounds put three different faces under the three fingers, which that hand cannot
   grasp (rank gap 15.9 after 100 SDPs); the first by this order converges.
3. Each assignment's plan (``GraspPlanner.plan`` with ``facets``) runs at most
   ASSIGNMENT_ITERATIONS SDPs per attempt, one attempt; the first verified grasp is the
   result. A plan whose relaxation is infeasible (certified) proves that no posture puts
   those fingers on those facets with G G' >= eps D, and no more.

The result says no grasp exists only when every assignment is ruled out by 1 or 3 (or
by the first BMI's relaxation).
"""

import dataclasses
import itertools
import time
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from ..grasp.finger_contacts import FaceGeometry, finger_geometry
from ..grasp.kinematics import PostureCheck
from ..grasp.point_chain import ReachBound
from ..grasp.quality import canonical_cone_edges
from ..grasp.unit_frame import UnitFrame
from .facet_search import SHORT_POLISH, Assignment, FacetSearch
from .ik import PROOF_DISTANCE
from ..status import Status

if TYPE_CHECKING:  # names used in annotations only
    from .optimization import Search
    from .result import GraspResult, Progress
    from .schema import Problem
    from .synthesis import GraspPlanner

ALIGN_STEP = 0.05
ASSIGNMENT_ITERATIONS = 50
# Iterations of the BMI with eq. 15-17 (the facets left to it) before they are chosen.
BMI_FIRST_ITERATIONS = 10
# Optimisation: other assignments planned and climbed (search.CLIMB_STEPS steps) after
# the start's.
ROBOT_KEEP = 2
# Assignments planned per call; the rest are counted as not tried.
MAX_PLANNED = 8
# More ordered assignments than this (facets^contacts) are not enumerated.
MAX_ORDERED = 20000


@dataclasses.dataclass
class FacetChoice:
    """The ordered assignments of a robot problem and what rules the others out."""

    frame: UnitFrame
    finder: FacetSearch
    ordered: list  # facet tuples to plan, in order
    bounds: dict  # facet tuple -> its Q1 upper bound (unit frame, the problem's weight)
    no_closure: int  # assignments whose bound is <= 0
    unreachable: dict  # (contact, facet) -> (link, why it cannot reach that facet)
    ruled_out: int  # assignments with such a pair
    complete: bool  # False: too many to enumerate (MAX_ORDERED), none ranked
    misfits: dict  # facet tuple -> the hand's misfit, in ALIGN_STEP steps


def facet_choice(problem: "Problem") -> FacetChoice:
    """Rank the ordered assignments of ``problem`` (module docstring, steps 1-2)."""
    from .optimization import _unit_weight  # optimization imports this module's users

    frame = UnitFrame(problem.object.shape, problem.object.pose)
    shape = frame.unit
    finder = FacetSearch(shape, problem.contacts,
                         canonical_cone_edges(problem.friction_coefficient, problem.cone_edges),
                         _unit_weight(problem.wrench_weights, frame),
                         problem.friction_coefficient)
    count = len(shape.facets)
    if count ** problem.contacts > MAX_ORDERED:
        return FacetChoice(frame, finder, [], {}, 0, {}, 0, False, {})
    rows = np.array(list(itertools.product(range(count), repeat=problem.contacts)))
    # The bound counts point contacts' wrenches only: a soft finger's torsion may close
    # a grasp it rules out, so with soft contacts no assignment is ruled out by it.
    # The bound is a max over the contacts: one per multiset of facets, not per order.
    if problem.contact_model == "point":
        multisets, order = np.unique(np.sort(rows, axis=1), axis=0, return_inverse=True)
        bounds = finder.upper_bounds(multisets)[order.ravel()]
    else:
        bounds = np.full(len(rows), np.inf)
    unreachable = _unreachable_pairs(problem, frame)
    misfit = _misfits(problem, frame, rows)
    ordered, kept, misfits, ruled_out = [], {}, {}, 0
    for row, bound, miss in zip(rows, bounds, misfit):
        facets = tuple(int(k) for k in row)
        if not bound > 0:
            continue
        if any((i, k) in unreachable for i, k in enumerate(facets)):
            ruled_out += 1
            continue
        kept[facets] = float(bound)
        misfits[facets] = round(miss / ALIGN_STEP)
        ordered.append((misfits[facets], -bound, facets))
    ordered.sort()
    return FacetChoice(frame, finder, [facets for *_, facets in ordered], kept,
                       int(np.sum(~(bounds > 0))), unreachable, ruled_out, True,
                       misfits)


def _unreachable_pairs(problem, frame):
    """(contact, facet) -> (link, why) for each finger face proved off a facet (step 1)."""
    robot = problem.robot
    found = {}
    for i, (link, spec) in enumerate(robot.contact_faces):
        reach = _face_reach(robot, link, spec)
        if reach is None:
            continue
        bound, radius = reach
        for k, facet in enumerate(frame.unit.facets):
            polygon = frame.to_world(facet.shrunk_polygon)
            centre = polygon.mean(axis=0)
            gap = bound.distance(centre) - radius \
                - np.linalg.norm(polygon - centre, axis=1).max()
            if gap > PROOF_DISTANCE:
                found[(i, k)] = (link, f"every posture keeps the face {gap:.3g} m or more off "
                                       "the polygon (its chain's link lengths)")
    return found


def _face_reach(robot, link, spec):
    """(ReachBound of the face's centre, the face's radius about it), or None.

    Only for a planar face: another finger geometry has no one centre here.
    """
    geometry = finger_geometry(robot.model, link, spec)
    if not isinstance(geometry, FaceGeometry):
        return None
    corners = np.asarray(geometry.face.vertices, dtype=float)
    centre = corners.mean(axis=0)
    return (ReachBound.of(robot.model, link, centre, robot.limits),
            float(np.linalg.norm(corners - centre, axis=1).max()))


def _misfits(problem, frame, rows):
    """Return the hand's misfit to each assignment's facet normals (step 2)."""
    robot = problem.robot
    middle = {name: 0.0 if lower is None or upper is None else 0.5 * (lower + upper)
              for name, (lower, upper) in robot.limits.items()}
    poses = PostureCheck(robot.model, robot.limits).poses(middle)
    outward, weights = [], []
    for link, spec in robot.contact_faces:
        geometry = finger_geometry(robot.model, link, spec)
        face = isinstance(geometry, FaceGeometry)  # other fingers have no one direction
        outward.append(poses[link][:3, :3] @ geometry.face.normal if face else np.eye(3)[0])
        weights.append(1.0 if face else 0.0)
    if sum(weights) < 2:
        return np.zeros(len(rows))
    normals = frame.pose.vector_to_world(np.array([f.normal for f in frame.unit.facets]))
    with warnings.catch_warnings():  # two fingers on one facet: the turn about it is free
        warnings.simplefilter("ignore", UserWarning)
        return np.array([Rotation.align_vectors(-normals[row], outward, weights)[1]
                         for row in rows])


def plan_on_facets(planner: "GraspPlanner | None", problem: "Problem",
                   progress: Callable[["Progress"], None] | None = None,
                   should_stop: Callable[[], bool] | None = None,
                   choice: FacetChoice | None = None) -> "GraspResult":
    """Plan a robot's grasp of a faceted object, facets first (module docstring).

    ``planner``: as for ``synthesis.plan``. ``choice``: ``facet_choice(problem)``, when
    the caller has it (optimize climbs on the same). An ``infeasible`` is the object's
    only where its certificate covers the whole object (``synthesis.proof_for_object``).
    """
    from .synthesis import proof_for_object  # synthesis imports this

    result = _plan_assignments(planner, problem, progress, should_stop, choice)
    proof_for_object(result, problem.object.shape)
    return result


def _plan_assignments(planner, problem, progress, should_stop, choice):
    """``plan_on_facets`` before its answer is weighed against the whole object."""
    from .synthesis import new_result, plan  # synthesis imports this

    start = time.perf_counter()
    if choice is None:
        choice = facet_choice(problem)
    if not choice.complete:  # a mesh of many facets: the BMI chooses them, as before
        result = plan(problem, progress, should_stop, planner, facets=())
        result.message = (f"more than {MAX_ORDERED} ordered facet assignments, none "
                          "chosen first: " + result.message)
        return result
    # The BMI with eq. 15-17 first, briefly: where it settles (the two-finger pinches of
    # config/arm7_cube_table.yaml and scenario_pinch.yaml, 4-5 SDPs) it is the plan as
    # before, and its relaxation's certificate covers every assignment at once (the
    # pinch's off-parallel sides: one SDP, where 7 of 16 assignments' were needed).
    # Not when steps 1-2 left nothing to plan (a box beyond reach: no SDP at all).
    first = None
    if choice.ordered:
        first = plan(dataclasses.replace(problem, attempts=1, max_iterations=min(
            problem.max_iterations, BMI_FIRST_ITERATIONS)), progress, should_stop, planner,
            facets=())
        if first.status in (Status.CONVERGED, Status.INFEASIBLE, Status.CANCELLED):
            return first
    pinned = dataclasses.replace(problem, attempts=1,
                                 max_iterations=min(problem.max_iterations,
                                                    ASSIGNMENT_ITERATIONS))
    tried, proved, result = [], 0, None
    sdp_calls, solve_seconds = (first.sdp_calls, first.solve_seconds) if first else (0, 0.0)
    cancelled = False
    for facets in choice.ordered[:MAX_PLANNED]:
        if should_stop is not None and should_stop():
            cancelled = True
            break
        result = plan(pinned, progress, should_stop, planner, facets)
        sdp_calls += result.sdp_calls
        solve_seconds += result.solve_seconds
        if result.status == Status.INFEASIBLE:
            proved += 1
            result.message = assignment_proof(problem, facets, result.message)
        elif result.status == Status.CONVERGED:
            found = contact_facets(choice.frame, result)
            if found != facets:
                result.status = Status.NOT_CONVERGED
                result.message = f"the grasp left facets {list(facets)} (found on {list(found)})"
        tried.append({"facets": list(facets), "status": str(result.status),
                      "message": result.message})
        if result.status in (Status.CONVERGED, Status.CANCELLED):
            break
    if result is None:
        result = new_result(problem)
    if cancelled:  # between two assignments: the last one's result is not the answer
        result.status, result.message = Status.CANCELLED, "cancelled on request"
    result.sdp_calls, result.solve_seconds = int(sdp_calls), solve_seconds
    result.facet_assignments = tried
    summary = _summary(choice, tried, proved, result)
    if first is not None:
        summary = (f"the BMI choosing the facets itself: {first.status} after "
                   f"{len(first.rank_gaps)} iterations; {summary}")
    result.message = summary + result.message
    if result.status == Status.CONVERGED:
        result.contact_facets = list(found)  # the loop's last assignment, the one planned
    elif proved == len(choice.ordered) and result.status != Status.CANCELLED:
        result.status = Status.INFEASIBLE
    else:
        result.status = Status.CANCELLED if result.status == Status.CANCELLED \
            else Status.NOT_CONVERGED
    if result.status in (Status.INFEASIBLE, Status.CANCELLED):
        result.forget_grasp()
    result.total_seconds = time.perf_counter() - start
    return result


def contact_facets(frame: UnitFrame, result: "GraspResult") -> tuple:
    """Return the facet each contact of a result lies on (nearest admissible polygon)."""
    local = frame.from_world([c.position for c in result.contacts])
    return tuple(int(k) for k in frame.unit.nearest_facets(local))


def assignment_proof(problem: "Problem", facets: tuple, certificate: str) -> str:
    """Say what a certified infeasible relaxation of one assignment's plan proves.

    ``certificate``: the pinned plan's own message, whose eps, D and torque centre are
    kept; its "admissible region" is these facets' polygons alone, so it is not kept.
    """
    fingers = ", ".join(f"{link} on facet {k}"
                        for (link, _), k in zip(problem.robot.contact_faces, facets))
    terms = certificate[certificate.find("eps = "):].split("; ")[0] \
        if "eps = " in certificate else f"eps = {problem.epsilon:g}"
    return (f"facets {list(facets)}: the rank relaxation is infeasible (Farkas certificate "
            f"verified): no posture within the joint limits puts {fingers} (admissible "
            f"polygons, normals against the facets') with G G' >= eps D (eq. 8a as posed, "
            f"{terms}); other facets, or a smaller G G', are not ruled out")


def _summary(choice, tried, proved, result):
    """Say which assignments were ruled out, by what, and which were planned."""
    total = len(choice.ordered) + choice.no_closure + choice.ruled_out
    pairs = "; ".join(f"{link} cannot reach facet {k}: {why}"
                      for (_, k), (link, why) in sorted(choice.unreachable.items()))
    parts = [f"{total} ordered facet assignments: {choice.no_closure} without force "
             f"closure (Q1 upper bound <= 0)",
             f"{choice.ruled_out} with a finger proved off its facet" + (
                 f" ({pairs})" if pairs else ""),
             f"{len(tried)} of the other {len(choice.ordered)} planned, {proved} ruled out "
             "by a certificate"]
    if result.status == Status.CONVERGED:
        parts.append(f"grasp on facets {tried[-1]['facets']}")
    if proved == len(choice.ordered):
        parts.append("so no posture within the joint limits puts these fingers on the "
                     "object's admissible polygons with G G' >= eps D (eq. 8a as posed)")
    return "; ".join(parts) + ": "


def climb_on_facets(search: "Search", iterations: int) -> None:
    """Algorithms 2 and 3 with a robot on a faceted object: facets chosen, then climbed.

    The trust-region steps (``search.TrustRegionStep``) cannot take a contact off its
    facet, so each assignment is climbed on a search of its own whose contacts are
    pinned there (``Search(facets=...)``: eq. 15-17 left out, see ``facet_pins``). The
    start's assignment is climbed ``iterations`` steps. Then up to ROBOT_KEEP others:
    those whose Q1 upper bound is above the best exact Q1 found (none skipped could beat
    it), best first by the facet search's Nelder-Mead score without the robot
    (``FacetSearch.polish``), each planned with the robot on its facets and climbed
    CLIMB_STEPS steps. Assignments the start's plan tried without a grasp are not
    planned again (the same seed would fail the same way). Every grasp of every climb
    joins ``search.evaluations``; the result is the best by exact Q1 that verifies.
    """
    from .search import CLIMB_STEPS  # search imports this
    from .synthesis import plan

    choice = search.facet_choice or facet_choice(search.problem)  # optimize() sets it
    first = contact_facets(choice.frame, search.initial)
    climbed = _climb(search, search.initial, first, iterations)
    failed = _failed(search.initial.facet_assignments)
    pinned = dataclasses.replace(search.problem, attempts=1, max_iterations=min(
        search.problem.max_iterations, ASSIGNMENT_ITERATIONS))
    planned, grasped = [], []
    for facets in _by_score(choice, failed | {first}, climbed.q1 if climbed else -np.inf):
        if len(planned) >= ROBOT_KEEP or search.stop_requested():
            break
        planned.append(list(facets))
        grasp = plan(pinned, None, search.should_stop, search.planner, facets)
        search.sdp_calls += grasp.sdp_calls
        search.solve_seconds += grasp.solve_seconds
        if grasp.status != Status.CONVERGED or contact_facets(choice.frame, grasp) != facets:
            continue
        grasped.append(list(facets))
        _climb(search, grasp, facets, CLIMB_STEPS)
    search.stop_requested()  # a stop during the last climb ends the caller's run too
    search.facet_counts = {"ordered assignments": len(choice.ordered),
                           "start's facets": list(first), "planned": planned or "none",
                           "grasped": grasped or "none"}


def _failed(assignments):
    """Return the facets of the start's planned assignments that gave no grasp.

    Its plan's records, or a start's, checked when read (``start_grasp``).
    """
    return {tuple(entry["facets"]) for entry in assignments or ()
            if entry["status"] != Status.CONVERGED}


def _climb(search, initial, facets, steps):
    """Climb ``initial`` pinned to ``facets`` up to ``steps`` steps; its grasps join ``search``'s.

    It ends early as the alternation does with a robot (``search.record_climb``: on the
    box from its plan 0.157 -> 0.2064 in 14 steps, then 0.03% in six more). Returns its
    best by exact Q1.
    """
    from .optimization import Search  # optimization imports search, which imports this
    from .search import TrustRegionStep, record_climb

    # The pinned search counts its iterations and SDPs from its start alone: its
    # progress and history entries are shifted to the whole run's.
    done, offset = len(search.history) - 1, search.sdp_calls - initial.sdp_calls
    best = max(search.history, key=lambda entry: entry["lower_bound"])

    def report(progress):
        behind = progress.lower_bound is None or progress.lower_bound < best["lower_bound"]
        search.progress(dataclasses.replace(
            progress, iteration=progress.iteration + done,
            sdp_calls=progress.sdp_calls + offset,
            **({"lower_bound": best["lower_bound"], "q1": best["q1"]} if behind else {})))

    pinned = Search(search.problem, initial, search.progress and report, search.should_stop,
                    search.start, facets)
    if pinned.current is not None:
        record_climb(pinned, TrustRegionStep(pinned), steps)
    search.history.extend(dict(entry, sdp_calls=entry["sdp_calls"] + offset)
                          for entry in pinned.history[1:])
    search.sdp_calls += pinned.sdp_calls - pinned.initial.sdp_calls
    search.solve_seconds += pinned.solve_seconds - pinned.initial.solve_seconds
    search.cancelled = search.cancelled or pinned.cancelled
    search.evaluations.extend(pinned.evaluations)
    if pinned.history[1:]:
        # The history's last grasp; the result (best by exact Q1) ends it if another.
        search.current = pinned.current
    return max(pinned.evaluations, key=lambda e: e.q1, default=None)


def _by_score(choice, skip, floor):
    """Return those not in ``skip`` with a bound above ``floor``: by misfit, then score.

    The score is the facet search's Nelder-Mead Q1 without the robot, the same for every
    order of the fingers.
    """
    candidates = [f for f in choice.ordered if f not in skip and choice.bounds[f] > floor]
    scores = {}
    for facets in candidates:
        key = tuple(sorted(facets))
        if key not in scores:
            assignment = Assignment(key, choice.bounds[facets])
            choice.finder.polish(assignment, SHORT_POLISH)
            scores[key] = assignment.q1
    return sorted(candidates, key=lambda f: (choice.misfits[f], -scores[tuple(sorted(f))]))
