"""optimize(): raise a verified grasp's certified Q1 (Section 3.3, Algorithms 2 and 3).

Both algorithms start from a verified force-closure grasp (``plan()``'s, or the caller's)
and work on the object's unit frame (``UnitFrame``). World wrenches are w = M w_unit
(``UnitFrame.wrench_map``), so the weight Q_unit = M' Q_w M makes the unit-frame Q1 the
world Q1. Every grasp an iteration produces is snapped onto the
contact region with exact cone edges, certified by the SDP of step 1
(``sos.certified_radius``) and measured by the exact Q1 in the world frame
(``quality.exact_q1``, qhull): neither number depends on how well a BMI converged. The
result is the best of these grasps by exact Q1 that verifies (forces from an LP, then
``verification.verify_grasp``); the start is one of them. With a robot, the hand's posture
moves with the grasp, and every step's is checked by forward kinematics and the links'
exact distances before it is certified (``hand_posture``).

Nonlinear cones. The certificate is over the cone edges of eq. 22; for circular cones
it is over the ``cone_edges``-edge pyramids inscribed in them (the schema's default 4;
plan() does not use the key with these cones), unit edges at atan(mu) from the normal that turn
with the contact: their rotation z_i is a variable of the BMI like a linearized cone's.
Each pyramid's wrench hull lies inside its circular cone's, so a ball certified inside
the pyramids' hull lies inside the true cones' hull: the bound is a lower bound of the
true cones' Q1. The grasp's value reported beside it is the
exact Q1 of the union of those pyramids and the Q1_CONE_EDGES-edge pyramids that
verification inscribes for every nonlinear-cone plan (``quality.verify_force_closure``'s
``inscribed_edges``), and for the result also FINAL_PYRAMID_EDGES-edge pyramids about the
optimised edges: still a lower bound of the true Q1, never below what any of these
pyramids alone gives for the same contacts, and with ``q1_upper``
(``quality.disk_support``) it brackets the true Q1.
"""

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from ..bmi import evaluate, solve_bmi
from ..bmi.linearization import assign
from ..errors import InputError
from ..grasp.quality import (Q1_CONE_EDGES, balancing_weights, canonical_cone_edges, exact_q1,
                             linearized_cone_edges, nonlinear_q1_bounds, object_tangents,
                             primitive_wrenches)
from ..grasp.geometry import Polyhedron
from ..grasp.facet_pins import pinned_grasp_program
from ..grasp.sos import certified_radius, grasp_program
from ..grasp.surface_facets import FacetedSurface
from ..grasp.unit_frame import Contacts, UnitFrame
from .result import Progress
from .robot_facets import contact_facets, facet_choice, plan_on_facets
from .search import ALGORITHMS
from .hand_posture import HandPosture
from .start_grasp import verified_start
from .synthesis import edges_about, plan
from .verification import checked_by, posture_checked, verify_grasp, verify_posture
from ..status import Status

if TYPE_CHECKING:  # names used in annotations only
    from ..bmi import BilinearProgram, BmiResult, SemidefiniteRelaxation, SequentialSdpOptions
    from ..bmi.relaxation import SdpSolution
    from ..grasp.sos import Certificate, GraspGeometry, SosBound
    from .result import GraspResult
    from .schema import Problem
    from .synthesis import GraspPlanner

# Edges of the pyramids inscribed in the nonlinear cones about the final grasp's optimised
# edges, for its reported bracket (qhull: ~0.1 s for 3 contacts).
FINAL_PYRAMID_EDGES = 32


def optimize(problem: "Problem", method: str = "alternation", iterations: int = 20,
             progress: Callable[[Progress], None] | None = None,
             should_stop: Callable[[], bool] | None = None,
             start: "GraspResult | dict | None" = None,
             planner: "GraspPlanner | None" = None) -> "GraspResult":
    """Optimise the grasp of ``problem`` by Algorithm 2 (alternation) or 3 (binary search).

    Starts from ``start`` (a result of plan() or optimize(), or its JSON; verified for
    this problem) or else from plan()'s grasp. Returns the start's result with the best
    verified grasp, ``q1_lower_bound`` (its SOS bound, never above its exact Q1),
    ``initial_q1`` and ``history`` (the start, then one entry per iteration).
    ``should_stop`` is polled before every SDP. ``planner``: as for ``plan()``.
    """
    if method not in ALGORITHMS:
        raise InputError("method", f"must be one of {', '.join(ALGORITHMS)}, got {method!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) \
            or iterations < 1:
        raise InputError("iterations", f"must be an integer >= 1, got {iterations!r}")
    if problem.contact_model != "point":
        raise InputError("contact_model", "grasp optimisation supports point contacts only "
                                          "(the SOS certificate of eq. 28 has no torsion)")
    started = time.perf_counter()
    initial = None if start is None else verified_start(problem, start)
    # A robot on a faceted object: the facet assignments are ranked once, for plan()'s
    # start and the climbs' choice of other facets (robot_facets).
    choice = facet_choice(problem) if problem.robot is not None \
        and _faceted(problem.object.shape) else None
    if initial is None:
        initial = plan(problem, progress, should_stop, planner) if choice is None \
            else plan_on_facets(planner, problem, progress, should_stop, choice)
    if initial.status != Status.CONVERGED:
        initial.message = f"no force-closure grasp to optimise: {initial.message}"
        return initial
    search = Search(problem, initial, progress, should_stop, started)
    search.planner, search.facet_choice = planner, choice  # robot_facets plans with them
    if search.current is not None:
        ALGORITHMS[method](search, int(iterations))
    result = search.result()
    if search.robot_on_facets:  # the best grasp may be on other facets than the start's
        result.contact_facets = list(contact_facets(search.frame, result))
    return result


@dataclass
class Grasp:
    """One grasp in the object's unit frame."""

    points: np.ndarray  # x_i, (n, 3), on the admissible region
    normals: np.ndarray  # c_i, (n, 3)
    edges: np.ndarray  # e_i^j, (n, n_e, 3), about the normals
    joints: dict[str, float] | None = None  # with a robot: the hand's posture
    state: np.ndarray | None = None  # with a robot: the point of the kinematic program, once known

    def vertices(self) -> np.ndarray:
        """V_i^j = [e; x x e] of eq. 22, torques about the unit frame's origin."""
        return primitive_wrenches(self.points, list(self.edges), np.zeros(3))

    def quaternions(self, base: np.ndarray) -> np.ndarray:
        """Return the rotations (w, x, y, z) taking the canonical edges to these (eq. 13)."""
        quaternions = []
        for edges in self.edges:
            x, y, z, w = Rotation.align_vectors(edges, base)[0].as_quat()
            quaternions.append([w, x, y, z])
        return np.array(quaternions)


@dataclass
class Evaluation:
    """A grasp with its certified bound (``SosBound``) and its exact world-frame Q1."""

    grasp: Grasp
    bound: "SosBound"
    q1: float

    @property
    def radius(self) -> float:
        return self.bound.radius


class Search:
    """What both algorithms share: the frame, SDP counting, evaluation, history, result."""

    def __init__(self, problem: "Problem", initial: "GraspResult",
                 progress: Callable[[Progress], None] | None,
                 should_stop: Callable[[], bool] | None, start: float,
                 facets: tuple[int, ...] | None = None):
        """``facets``: contact i stays on facet ``facets[i]`` (``robot_facets``)."""
        self.problem = problem
        self.initial = initial
        self.progress = progress
        self.should_stop = should_stop or (lambda: False)
        self.start = start
        self.cancelled = False
        self.sdp_calls = initial.sdp_calls
        self.solve_seconds = initial.solve_seconds
        self.frame = UnitFrame(problem.object.shape, problem.object.pose)
        self.size = self.frame.size
        self.shape = self.frame.unit
        self.nonlinear = problem.cone != "linearized"
        self.base = canonical_cone_edges(problem.friction_coefficient, problem.cone_edges)
        self.weight = _unit_weight(problem.wrench_weights, self.frame)
        self.weight_inverse = np.linalg.inv(self.weight)
        # The grasp (and a robot's kinematics) once; each algorithm copies it and adds the
        # certificate (``new_program``).
        self.facets = facets
        self._program, self._geometry = grasp_program(
            self.shape, problem.contacts, problem.friction_coefficient, problem.cone_edges) \
            if facets is None else pinned_grasp_program(
                self.shape, facets, problem.friction_coefficient, problem.cone_edges)
        self.posture = None if problem.robot is None else HandPosture(
            problem, self.frame, self._program, self._geometry)
        self.evaluations = []
        self.history = []
        self.facet_counts = None  # the facet search's (facet_search.best_on_facets)
        # A robot on a faceted object (robot_facets.climb_on_facets): the planner that
        # plans other facets, and the ranked assignments (optimize sets both).
        self.planner = self.facet_choice = None
        self.current = self.evaluate(self._grasp_of(initial))
        if self.current is not None:
            self.record(self.current)

    # -- grasps ------------------------------------------------------------------------

    def _grasp_of(self, result: "GraspResult") -> Grasp:
        """Return the grasp of a verified result (plan()'s or the start), unit frame."""
        frame = self.frame
        points = frame.from_world([c.position for c in result.contacts])
        points, normals = self.shape.project(points)
        if self.nonlinear:
            # Edges of the verification's pyramids (object_tangents), so that the start's
            # measure (``exact_q1``) is the start's q1.
            world = frame.vector_to_world(normals)
            tangents = object_tangents(world, self.problem.object.pose.rotation)
            edges = [frame.vector_to_local(linearized_cone_edges(
                n, self.problem.friction_coefficient, self.problem.cone_edges, t))
                for n, t in zip(world, tangents)]
        else:
            edges = [frame.vector_to_local(np.array(c.cone_edges)) for c in result.contacts]
        return Grasp(points, normals, np.array(edges), result.joint_positions)

    def new_program(self) -> tuple["BilinearProgram", "GraspGeometry"]:
        """Return (program, geometry): a copy of the grasp program, certificate to add.

        Its variables 0 .. program.num_variables - 1 are the grasp's and a robot's.
        """
        return self._program.copy(), self._geometry

    @property
    def faceted(self) -> bool:
        """Say whether the object has facets (a polyhedron, mesh or cloud) and no robot."""
        return _faceted(self.shape) and self.posture is None

    @property
    def robot_on_facets(self) -> bool:
        """Say whether a robot grasps a faceted object (searched by ``robot_facets``)."""
        return _faceted(self.shape) and self.posture is not None

    def grasp_values(self, grasp: Grasp, geometry: "GraspGeometry"
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
        """(variables, values) pairs of the grasp on the program's geometry."""
        return [(geometry.points, grasp.points), (geometry.axes, grasp.normals),
                (geometry.quaternions, grasp.quaternions(self.base)),
                (geometry.edges, grasp.edges)]

    def point_of(self, evaluation: Evaluation, program: "BilinearProgram",
                 geometry: "GraspGeometry", certificate: "Certificate") -> np.ndarray | None:
        """Return a certified grasp and its multipliers as a point of ``program``.

        None when a robot's posture has no kinematic point for the grasp.
        """
        grasp = evaluation.grasp
        point = np.zeros(program.num_variables)
        if self.posture is not None:
            grasp.state = self.posture.state(grasp, geometry, self.base)  # cached
            if grasp.state is None:
                return None
            point[:len(grasp.state)] = grasp.state
        for variables, values in self.grasp_values(grasp, geometry):
            assign(point, variables, values)
        assign(point, certificate.vertex_variables, grasp.vertices())
        assign(point, certificate.multipliers, evaluation.bound.multipliers)
        return point

    def grasp_at(self, x: np.ndarray, geometry: "GraspGeometry") -> Grasp | None:
        """Snap the contacts at the point x onto the region, turn their edges onto the normals.

        With a robot, x is first restored onto the kinematics (None if that fails).
        """
        joints = state = None
        if self.posture is not None:
            restored = self.posture.restored(x)
            if restored is None:
                return None
            state, joints = restored
            x = state
        points, normals = self.shape.project(evaluate(geometry.points, x))
        edges = [edges_about(evaluate(z, x), c, self.base)
                 for z, c in zip(geometry.quaternions, normals)]
        return Grasp(points, normals, np.array(edges), joints, state)

    def world(self, grasp: Grasp) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """(points, normals, edges) of the grasp in the world frame."""
        world = self.frame.contacts_to_world(Contacts(grasp.points, grasp.normals,
                                                      edges=list(grasp.edges)))
        return world.points, world.normals, world.edges

    # -- SDPs ----------------------------------------------------------------------------

    def stop_requested(self) -> bool:
        self.cancelled = self.cancelled or bool(self.should_stop())
        return self.cancelled

    def exact_q1(self, grasp: Grasp) -> float:
        """Return the grasp's exact Q1 in the world frame (qhull, the Appendix).

        With nonlinear cones, that of the grasp's pyramids together with the
        verification's (module docstring): a lower bound of the cones' Q1, and at least
        the Q1 of the pyramids the SOS bound is over.
        """
        points, normals, edges = self.world(grasp)
        if self.nonlinear:  # verification's lower bound (quality.nonlinear_q1_bounds)
            return nonlinear_q1_bounds(points, normals, self.problem.friction_coefficient,
                                       self.problem.object.pose.position,
                                       self.problem.wrench_weights,
                                       self.problem.object.pose.rotation, edges)[0]
        wrenches = primitive_wrenches(points, edges, self.problem.object.pose.position)
        return exact_q1(wrenches, self.problem.wrench_weights).value

    def evaluate(self, grasp: Grasp | None, floor: float | None = None) -> Evaluation | None:
        """Measure the grasp's exact Q1 and certify it (step 1 of Algorithm 2).

        None if there is no grasp, if cancelled, if the SDP fails, if the exact Q1 is not
        above ``floor`` (the certified bound never exceeds it, so that grasp cannot beat
        a bound of floor) or if forward kinematics rejects the hand's posture.
        """
        if grasp is None:
            return None
        points, normals, _ = self.world(grasp)
        q1 = self.exact_q1(grasp)
        if (floor is not None and not q1 > floor) or self.stop_requested():
            return None
        if self.posture is not None and self.posture.failures(grasp.joints, points, normals):
            return None
        bound = self._count(certified_radius(grasp.vertices(), self.weight_inverse))
        if bound.radius is None:
            return None
        evaluation = Evaluation(grasp, bound, q1)
        self.evaluations.append(evaluation)
        return evaluation

    def _count(self, bound):
        self.sdp_calls += 1
        self.solve_seconds += bound.seconds
        return bound

    def solve_sdp(self, relaxation: "SemidefiniteRelaxation") -> "SdpSolution | None":
        """One SDP (a step of Algorithm 2), counted and reported; None if cancelled."""
        if self.stop_requested():
            return None
        solution = relaxation.minimize_cost()
        self.sdp_calls += 1
        self.solve_seconds += solution.solver_seconds
        self._report()
        return solution

    def solve(self, problem: "BilinearProgram | SemidefiniteRelaxation",
              options: "SequentialSdpOptions") -> "BmiResult":
        """Algorithm 1 on a program or relaxation, reporting its SDPs as progress."""
        def report(step):
            self._report(rank_residual=step.rank_residual,
                         sdp_calls=self.sdp_calls + step.sdp_calls)

        bmi = solve_bmi(problem, options, report, self.stop_requested)
        self.sdp_calls += bmi.sdp_calls
        self.solve_seconds += bmi.solver_seconds
        self.cancelled = self.cancelled or bmi.status == Status.CANCELLED
        return bmi

    # -- reporting -----------------------------------------------------------------------

    def record(self, evaluation: Evaluation) -> None:
        """Append one iteration's current grasp to the history and report it."""
        self.current = evaluation
        self.history.append(self._entry(evaluation))
        self._report()

    def _entry(self, evaluation):
        return {"lower_bound": min(evaluation.radius, evaluation.q1), "q1": evaluation.q1,
                "seconds": time.perf_counter() - self.start, "sdp_calls": self.sdp_calls}

    def _report(self, rank_residual=None, sdp_calls=None):
        """Report the iterations done so far (the history's last index) and the best grasp.

        SDPs of the next iteration report it too, so each line matches the history entry
        of its number.
        """
        if self.progress is None:
            return
        iteration = len(self.history) - 1
        # The best grasp so far, so the certified bound the caller sees never drops (an
        # iterate may be worse than an earlier one; the result keeps the best anyway).
        best = max(self.history, key=lambda entry: entry["lower_bound"])
        self.progress(Progress("optimization", iteration, sdp_calls or self.sdp_calls,
                               rank_residual=rank_residual, lower_bound=best["lower_bound"],
                               q1=best["q1"], elapsed_seconds=time.perf_counter() - self.start))

    def result(self) -> "GraspResult":
        """plan()'s result with the best verified grasp, its bound and the history."""
        # The start stands for itself (plan() verified it); others must beat its exact Q1
        # and verify. The best is by the certified bound, what the algorithms raise and
        # the history records: normally the last entry. On a faceted object it is by exact
        # Q1: there the best bound of a facet triple is at a grasp ~1-2% below the triple's
        # best Q1 (facet_search), whose own bound is lower.
        start = self.evaluations[0] if self.evaluations else None
        result, evaluation = dataclasses.replace(self.initial), start
        iterations = len(self.history) - 1
        rank = (lambda e: (-e.q1, -e.radius)) if self.faceted or self.robot_on_facets \
            else (lambda e: (-e.radius, -e.q1))
        for candidate in sorted(self.evaluations[1:], key=rank):
            if candidate.q1 <= self.initial.q1:
                continue
            trial = dataclasses.replace(self.initial)
            # With nonlinear cones the verification's bracket is over other rays than
            # exact_q1's (its finer pyramids and cut rays): it must beat the start too.
            if self._verified(candidate, trial) and trial.q1 > self.initial.q1:
                result, evaluation = trial, candidate
                break
        if evaluation is not None and evaluation is not self.current:
            # A better grasp did not verify: the history ends with the one returned.
            self.history.append(self._entry(evaluation))
        result.initial_q1 = self.initial.q1
        result.history = self.history
        result.sdp_calls = self.sdp_calls
        result.solve_seconds = self.solve_seconds
        result.total_seconds = time.perf_counter() - self.start
        result.status = Status.CANCELLED if self.cancelled else Status.CONVERGED
        if evaluation is None:
            result.message = ("no SOS bound for the start (cancelled or SDP failed); "
                              "plan()'s grasp is returned")
            return result
        if self.nonlinear:
            # The verification's own pyramids, with the optimised ones (``exact_q1``).
            result.q1_bound = (f"inscribed {Q1_CONE_EDGES}-edge pyramids and "
                               f"{FINAL_PYRAMID_EDGES}-edge ones about the optimised "
                               f"{self.problem.cone_edges}-edge pyramids: a lower bound of the "
                               "cones' Q1 (q1_upper: an upper bound)")
        result.q1_lower_bound = min(evaluation.radius, result.q1)
        result.message = (f"{iterations} iterations, Q1 {self.initial.q1:.4g} -> "
                          f"{result.q1:.4g}, force closure verified by {checked_by(result)}"
                          f"{posture_checked(result) if self.posture is not None else ''}")
        if self.facet_counts is not None:
            result.message += "; facet search: " + ", ".join(
                f"{name} {count}" for name, count in self.facet_counts.items())
        if evaluation.radius > result.q1:
            result.message += (f"; the SOS bound exceeded the exact Q1 by "
                               f"{evaluation.radius - result.q1:.2g} (solver round-off), "
                               "so the exact Q1 is reported as the bound")
        if self.cancelled:
            result.message = "cancelled on request; best grasp so far: " + result.message
        return result

    def _verified(self, evaluation, result):
        points, normals, edges = self.world(evaluation.grasp)
        forces = _balanced_forces(evaluation.grasp.vertices(), edges)
        if forces is None:
            return False
        region_distance = float(np.max(self.shape.region_distance(evaluation.grasp.points)))
        links = None if self.posture is None else [link for link, _ in self.posture.faces]
        if self.nonlinear:
            # The result's bracket only: finer pyramids about the optimised edges tighten
            # both ends (each is sound however many edges).
            mu = self.problem.friction_coefficient
            inscribed = [np.vstack([e, linearized_cone_edges(n, mu, FINAL_PYRAMID_EDGES,
                                                             e[0] - (e[0] @ n) * n)])
                         for e, n in zip(edges, normals)]
            grasp = verify_grasp(self.problem, points, normals, forces, None,
                                 region_distance * self.size, links, inscribed_edges=inscribed)
        else:
            grasp = verify_grasp(self.problem, points, normals, forces, edges,
                                 region_distance * self.size, links)
        posture = None
        if self.posture is not None:
            posture = verify_posture(self.posture.check, self.posture.faces,
                                     evaluation.grasp.joints, points, normals,
                                     self.posture.collisions)
        result.record(grasp, posture)
        return not result.verification["reasons"]


def _faceted(shape):
    """Say whether a shape has facets: a polyhedron, mesh or cloud."""
    return isinstance(shape, (Polyhedron, FacetedSurface))


def _unit_weight(weight, frame):
    """Q_unit = M' Q_w M (module docstring)."""
    weight = np.eye(6) if weight is None else np.asarray(weight, dtype=float)
    mapping = frame.wrench_map()
    return mapping.T @ weight @ mapping


def _balanced_forces(vertices, edges):
    """Return forces f_i = sum_j l_ij e_ij in equilibrium, every l_ij > 0; None if none.

    The weights of the force-closure LP (``quality.balancing_weights``): every force
    strictly inside its cone (eq. 14), with a total of 1.
    """
    margin, weights = balancing_weights(vertices)
    if not margin > 0:
        return None
    weights = weights.reshape(len(edges), -1)
    return np.array([w @ e for w, e in zip(weights, edges)])
