"""plan(): force-closure grasp synthesis (Section 3.1), verified before it is reported.

What theory alone proves (``proved_infeasible``: two point contacts, frictionless
spheres...) is reported ``infeasible`` before any SDP. Otherwise the BMI is posed in the
object's unit frame (``UnitFrame``: centred on the object, scaled to unit size), with
eq. 8a as G G' >= eps D (``wrench_scale``), so ``epsilon`` is a fraction of what a grasp
on this object can have. Results are mapped back to the world frame and checked there by
``verify_grasp`` (an LP and a qhull hull, no SDP).
"""

from __future__ import annotations

from collections.abc import Callable
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from ..bmi import BmiResult, SemidefiniteRelaxation, SequentialSdpOptions, evaluate, solve_bmi
from ..bmi.linearization import carry_over
from ..bmi.polynomial import QuadraticRows
from ..grasp.facet_pins import pin_to_facets
from ..grasp.collision import BehindFace, CollisionCheck, CollisionModel, SelfSeparation
from ..grasp.force_closure import (CIRCUMSCRIBING, force_closure_program, proved_infeasible,
                                   pyramid_point)
from ..grasp.kinematics import PostureCheck, joint_positions
from ..grasp.posture import grasp_posture_program
from ..grasp.quality import canonical_cone_edges
from ..grasp.unit_frame import Contacts, UnitFrame
from .result import GraspResult, Progress
from .verification import checked_by, posture_checked, verify_grasp, verify_posture
from ..status import Status

if TYPE_CHECKING:  # names used in annotations only
    from ..grasp.force_closure import GraspVariables
    from ..grasp.posture import PostureVariables
    from .schema import Problem

# A converged point must lie this close (unit-size frame) to the admissible region.
REGION_TOLERANCE = 1e-3
# The first relaxation's tolerance on smooth objects (no facets), whose first polish
# ends the plan: measured on the peers' sphere, ellipsoid and cylinder (64 seeds each),
# every plan converged from it with one SDP at 3e-3 as at 3e-4, and that SDP took one
# interior-point iteration fewer (3 instead of 4, 4 instead of 5 and 5). On the cube
# and the mesh one first polish in six fails, and the solve again to
# iteration_start_tolerance it then needs (SDPs per plan 1.17 -> 1.34 on the cube) costs
# more than the iteration saves: they keep the default.
SMOOTH_FIRST_RELAXATION_TOLERANCE = 3e-3


class GraspPlanner:
    """Plans grasps, keeping one built SDP per problem structure across calls.

    The last ``cache_size`` structures are kept (least recently used dropped), so a
    long-running node that sees many objects does not grow without bound.
    """

    def __init__(self, cache_size: int = 16):
        self._built = OrderedDict()
        # The face-plane pairs (collision.BehindFace) learned per problem structure, which
        # later calls start with (see plan); as many structures as _built.
        self._faces = OrderedDict()
        self._cache_size = cache_size
        self._lock = threading.Lock()

    def plan(self, problem: Problem, progress: Callable[[Progress], None] | None = None,
             should_stop: Callable[[], bool] | None = None,
             facets: tuple[int, ...] | None = None) -> GraspResult:
        """Synthesize a force-closure grasp; ``converged`` only if verified.

        ``facets``: contact i is kept on the admissible polygon of facet ``facets[i]``
        of a faceted object (``facet_pins``). A robot on a faceted object without them
        (None) is planned by ``robot_facets``, which chooses them; () leaves the facets
        to the BMI (eq. 15-17).
        """
        faceted = hasattr(problem.object.shape, "facets")
        if facets is None and problem.robot is not None and faceted:
            from .robot_facets import plan_on_facets  # it plans through this planner
            return plan_on_facets(self, problem, progress, should_stop)
        start = time.perf_counter()
        reason = proved_infeasible(problem.contacts, problem.friction_coefficient,
                                   problem.object.shape,
                                   problem.contact_model)
        if reason is not None:
            result = new_result(problem)
            result.status = Status.INFEASIBLE
            result.message = f"no force-closure grasp exists: {reason}"
            result.total_seconds = time.perf_counter() - start
            return result
        with self._lock:
            result = new_result(problem)
            reporter = _Reporter(progress, result, start)
            attempt, near, collided = 0, None, []
            # Link-target pairs the exact check found overlapping, and their rows: every
            # later build of the call keeps them apart (grasp.collision). A fixed
            # half-space or self-separation plane is chosen at one posture of one call's
            # path, so each call learns those anew: on the can on a box table 15 or 20 mm
            # below it, seed 1 started with the planes seed 0 learned did not converge;
            # learned per call, seeds 0-3 do. A face plane follows the grasp wherever it
            # is, so a call starts with those earlier calls learned (the linearized can
            # converges warm with them). The builds stay cached.
            structure_key = _structure_key(problem) + (facets,)  # every vertex and facet
            pairs = dict(self._faces.get(structure_key, {}))
            # The circumscribing proof depends on the problem alone, not on the attempt's
            # seed: solved at most once per call (``_through_circular_cones``).
            proofs = []
            while attempt < problem.attempts:
                build_start = time.perf_counter()
                structure = self._structure(problem, pairs, structure_key, facets)
                warm = None if near is None else carry_over(structure.relaxation.program,
                                                            *near)
                result.build_seconds += time.perf_counter() - build_start
                result.attempts = attempt + 1
                # A posture's kinematic blocks need x_lin = x_k between restarts.
                options = SequentialSdpOptions(max_iterations=problem.max_iterations,
                                               seed=problem.seed + attempt,
                                               randomize_every_step=problem.robot is None,
                                               loose_first_relaxation=problem.robot is None,
                                               start=warm)
                if not faceted:
                    options.first_relaxation_tolerance = SMOOTH_FIRST_RELAXATION_TOLERANCE
                near = None
                if self._through_circular_cones(problem, structure, options, reporter,
                                                should_stop, result, facets, proofs):
                    break
                # A polished point ends Algorithm 1 only once it passes _accept.
                bmi = solve_bmi(structure.relaxation, options, reporter, should_stop,
                                lambda x: _accept(problem, structure, x, result))
                reporter.absorb(bmi)
                if bmi.status == Status.INFEASIBLE:
                    _report_infeasible(result, bmi, problem, structure)
                    break
                if bmi.status == Status.CANCELLED:
                    result.status, result.message = Status.CANCELLED, "cancelled on request"
                    break
                if bmi.status != Status.CONVERGED:
                    result.status = Status.NOT_CONVERGED
                    result.message = (f"rank gap trace(X) - x x' {bmi.rank_gap:.3g} after "
                                      f"{len(bmi.rank_gaps)} iterations"
                                      if bmi.rank_gaps else
                                      f"{problem.solver} stopped on the first relaxation "
                                      f"without a solution ({bmi.solver_status})")
                    result.message += _collision_note(collided) + _thin_pinch_note(
                        problem, structure.grasp.scale)
                    attempt += 1
                    continue
                if bmi.polished or _accept(problem, structure, bmi.x, result):
                    break
                # Overlaps the BMI did not model: model them and solve again (the set of
                # pairs only grows, so this ends), without spending an attempt. The new
                # solve is linearised first at this posture, which solves all but the new
                # rows. Measured on the Fig. 21 can (linearized, seed 2), the face-plane
                # rows (collision.BehindFace) are what converges: 70 SDPs from this
                # posture, 73 from scratch; with fixed half-spaces neither converged.
                if _learn_overlaps(structure, pairs):
                    near = (structure.relaxation.program.variable_names, bmi.x)
                    collided = structure.collisions.last_report.failures
                else:
                    attempt += 1
            self._keep_faces(structure_key, pairs)
        if result.status in (Status.INFEASIBLE, Status.CANCELLED):
            result.forget_grasp()
        # Pinned, or for robot_facets (()): a proof for those facets, which it weighs.
        if facets is None:
            proof_for_object(result, problem.object.shape)
        result.total_seconds = time.perf_counter() - start
        return result

    def _through_circular_cones(self, problem, structure, options, reporter, should_stop,
                                result, facets, proofs):
        """Plan a linearized-cone problem on circular cones first; True if that ended it.

        Measured (peers' problems, 4-edge pyramids): an SDP of the circular-cone program
        costs a fifth of the linearized one's and a plan needs half as many. Its verified
        solution is mapped onto pyramids that contain its forces (``pyramid_point``) and
        accepted only after the same check as any linearized grasp. If the shrunk
        circular cones are infeasible (which proves nothing here: they do not contain the
        pyramids), the relaxation with the circular cones of mu itself, which do, is
        solved: its verified Farkas certificate is a proof for the pyramids. Any other
        outcome falls through to Algorithm 1 on the linearized program, exactly as
        without this step. True also when cancelled. ``proofs``: the call's list of
        circumscribing proofs, empty until the first is solved, which later attempts
        reuse.
        """
        if structure.posture is not None or problem.cone != "linearized" \
                or problem.friction_coefficient <= 0:
            return False
        # The same facet pins as the pyramids' program (``facets``), or the circular
        # run would grasp where the caller did not ask.
        circular = self._structure(replace(problem, cone="nonlinear"), facets=facets)

        def pyramids(x):
            return pyramid_point(structure.relaxation.program, structure.grasp,
                                 circular.relaxation.program, circular.grasp, x,
                                 problem.friction_coefficient)

        bmi = solve_bmi(circular.relaxation, options, reporter, should_stop,
                        lambda x: _accept(problem, structure, pyramids(x), result))
        reporter.absorb(bmi)
        if bmi.status == Status.INFEASIBLE:
            if not proofs:
                proofs.append(self._circumscribing_proof(problem, should_stop, result, facets))
            bmi = proofs[0]
            if bmi.infeasibility_certified:
                _report_infeasible(result, bmi, problem, structure, circumscribing=True)
                return True
        if bmi.status == Status.CANCELLED:
            result.status, result.message = Status.CANCELLED, "cancelled on request"
            return True
        return bmi.status == Status.CONVERGED \
            and (bmi.polished or _accept(problem, structure, pyramids(bmi.x), result))

    def _circumscribing_proof(self, problem, should_stop, result, facets=None):
        """Solve the first relaxation with circular cones of mu itself, tightly, once."""
        relaxation = self._structure(replace(problem, cone=CIRCUMSCRIBING),
                                     facets=facets).relaxation
        solution = relaxation.solve(relaxation.trace_cost(), should_stop=should_stop)
        result.sdp_calls += 1
        result.solve_seconds += solution.solver_seconds
        status = solution.status if solution.infeasibility_certified else Status.NOT_CONVERGED
        return BmiResult(status, sdp_calls=1, solver_status=solution.solver_status,
                         infeasibility_certified=solution.infeasibility_certified)

    def _keep_faces(self, structure_key, pairs):
        """Keep the face-plane pairs of ``pairs`` for later calls on this structure."""
        faces = {pair: rows for pair, rows in pairs.items() if isinstance(rows, BehindFace)}
        self._faces[structure_key] = faces
        self._faces.move_to_end(structure_key)
        if len(self._faces) > self._cache_size:
            self._faces.popitem(last=False)

    def _structure(self, problem, pairs=None, structure_key=None, facets=None):
        """Return the BMI and SDP of the problem's structure with ``pairs``, built once."""
        if structure_key is None:
            structure_key = _structure_key(problem) + (facets,)
        key = structure_key + (_pairs_key(pairs or {}),)
        if key in self._built:
            self._built.move_to_end(key)
        else:
            if len(self._built) >= self._cache_size:
                self._built.popitem(last=False)
            self._built[key] = _build(problem, pairs, facets)
        return self._built[key]


def _learn_overlaps(structure, pairs):
    """Add to ``pairs`` those the last exact check found overlapping; True if any was new."""
    if structure.collisions is None or structure.collisions.last_report is None:
        return False
    found = {pair: half_space for pair, half_space
             in structure.collisions.last_report.overlapping.items() if pair not in pairs}
    pairs.update(found)
    return bool(found)


def _pairs_key(pairs):
    """Return a hashable key of pairs and their rows (a pair may get other rows elsewhere)."""
    def rows(half_space):
        if isinstance(half_space, BehindFace):
            return half_space.link
        if isinstance(half_space, SelfSeparation):
            half_space = (half_space.normal, half_space.offset)
        normal, offset = half_space
        return tuple(np.round(normal, 12)), round(float(offset), 12)
    ordered = sorted(pairs.items(), key=lambda item: item[0])
    return tuple((pair, rows(half_space)) for pair, half_space in ordered)


@dataclass
class _Structure:
    """What one problem structure is built into; the robot fields only with a robot."""

    shape: object  # the shape the BMI is posed on: the first problem's UnitFrame.unit
    grasp: GraspVariables
    relaxation: SemidefiniteRelaxation
    posture: PostureVariables | None = None
    posture_check: PostureCheck | None = None
    collisions: CollisionCheck | None = None
    # The grasp's points, axes and forces as one QuadraticRows (``_grasp_arrays``).
    grasp_rows: QuadraticRows | None = None


def _grasp_arrays(structure, x):
    """Return the grasp's points, axes and forces at x, each (n, 3).

    Their terms gathered once per structure: one evaluation instead of three walks over
    every term of every polynomial (``evaluate``).
    """
    grasp = structure.grasp
    if structure.grasp_rows is None:
        structure.grasp_rows = QuadraticRows(
            list(np.concatenate([grasp.points, grasp.axes, grasp.forces]).flat))
    return structure.grasp_rows(x).reshape(3, len(grasp.points), 3)


def _build(problem, pairs=None, facets=None):
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    # gamma is a length (N m per N), so it scales with the object.
    options = (problem.friction_coefficient, problem.cone, problem.cone_edges, problem.epsilon,
               problem.torsional_friction / frame.size)
    if problem.robot is None:
        program, grasp = force_closure_program(frame.unit, problem.contacts, *options)
        if facets:
            pin_to_facets(program, grasp.points, grasp.axes, frame.unit, facets)
        return _Structure(frame.unit, grasp,
                          SemidefiniteRelaxation(program, solver=problem.solver))
    robot = problem.robot
    model = CollisionModel.of_problem(problem).with_pairs(pairs or {})
    program, posture = grasp_posture_program(frame, robot.model, robot.limits,
                                             robot.contact_faces, *options, collisions=model)
    if facets:
        pin_to_facets(program, posture.grasp.points, posture.grasp.axes, frame.unit, facets)
    return _Structure(frame.unit, posture.grasp,
                      SemidefiniteRelaxation(program, solver=problem.solver), posture,
                      PostureCheck(robot.model, robot.limits), CollisionCheck(model))


_DEFAULT_PLANNER = GraspPlanner()


def plan(problem: Problem, progress: Callable[[Progress], None] | None = None,
         should_stop: Callable[[], bool] | None = None,
         planner: GraspPlanner | None = None,
         facets: tuple[int, ...] | None = None) -> GraspResult:
    """Synthesize a force-closure grasp for ``problem`` (see ``GraspPlanner.plan``).

    ``planner`` is the caller's own (a node keeps one, so that its jobs neither share the
    module's cache nor wait for its lock); None: the module's.
    """
    return (planner or _DEFAULT_PLANNER).plan(problem, progress, should_stop, facets)


class _Reporter:
    """Turns Algorithm 1's iteration reports into planner Progress, across attempts."""

    def __init__(self, progress, result, start):
        self.progress = progress
        self.result = result
        self.start = start

    def __call__(self, report):
        if self.progress is not None:
            self.progress(Progress("synthesis", report.iteration,
                                   self.result.sdp_calls + report.sdp_calls,
                                   rank_residual=report.rank_residual,
                                   elapsed_seconds=time.perf_counter() - self.start))

    def absorb(self, bmi):
        result = self.result
        result.sdp_calls += bmi.sdp_calls
        result.solve_seconds += bmi.solver_seconds
        result.rank_residuals = list(bmi.rank_residuals)
        result.rank_gaps = list(bmi.rank_gaps)
        result.rank_gap = bmi.rank_gap
        result.polished, result.bmi_residual = bmi.polished, bmi.residual


def _structure_key(problem):
    """Say what the SDP depends on: the unit-frame shape and grasp options, not the pose.

    With a robot the pose, centre and size matter too (the fingers must reach the
    object), and so does the robot.
    """
    shape = problem.object.shape
    numbers = np.concatenate([np.zeros(0)] + [np.ravel(part) for part in _shape_numbers(shape)])
    numbers /= shape.size
    # bytes, not a tuple of floats: bytes cache their hash, so the lookups of one plan
    # (every attempt, the circular and circumscribing builds) do not hash a mesh's
    # thousands of numbers again each time. + 0.0 makes -0.0 the same key as 0.0.
    geometry = (np.round(numbers, 12) + 0.0).tobytes()
    key = (type(shape).__name__, geometry, getattr(shape, "facet_shrink", None),
           problem.contacts, problem.friction_coefficient,
           problem.cone, problem.cone_edges if problem.cone == "linearized" else 0,
           problem.epsilon, problem.contact_model,
           round(problem.torsional_friction / shape.size, 12), problem.solver)
    robot = problem.robot
    if robot is None:
        return key
    pose = problem.object.pose
    obstacles = tuple(repr(o.to_dict()) for o in problem.obstacles)
    return key + (robot.urdf, robot.base_link, robot.contact_faces, robot.package_paths,
                  tuple(sorted(robot.limits.items())),
                  tuple(pose.position.round(12)), tuple(pose.orientation.round(12)),
                  round(shape.size, 12), tuple(np.round(shape.center, 12)),
                  obstacles, problem.clearance,
                  robot.self_collision, tuple(sorted(robot.allowed_collisions)),
                  tuple(sorted(robot.touch_links)), robot.touch_depth)


def _shape_numbers(shape):
    """Yield arrays of the shape's numbers about its centre (a polyhedron's vertices from it)."""
    for name in ("radius", "semi_axes", "height"):
        if hasattr(shape, name):
            yield np.asarray(getattr(shape, name), dtype=float)
    if hasattr(shape, "vertices"):
        yield shape.vertices - shape.center
    # A mesh's or cloud's admissible polygons are not a function of its vertices.
    for facet in getattr(shape, "facets", ()) if hasattr(shape, "surface_deviation") else ():
        yield facet.shrunk_polygon - shape.center


def new_result(problem: Problem) -> GraspResult:
    linearized = problem.cone == "linearized"
    soft = problem.contact_model == "soft"
    robot = problem.robot is not None
    return GraspResult(status=Status.NOT_CONVERGED, object=problem.object.to_dict(),
                       friction_coefficient=problem.friction_coefficient, cone=problem.cone,
                       num_cone_edges=problem.cone_edges if linearized else None,
                       contact_model=problem.contact_model,
                       torsional_friction=problem.torsional_friction if soft else None,
                       clearance=problem.clearance if robot else None,
                       obstacles=[o.to_dict() for o in problem.obstacles] if robot else None,
                       **_touch_fields(problem.robot))


def _touch_fields(robot):
    """Return the result's echo of robot.touch_links and touch_depth (links given only)."""
    if robot is None or not robot.touch_links:
        return {}
    return {"touch_links": sorted(robot.touch_links), "touch_depth": robot.touch_depth}


def _collision_note(failures):
    """Say which collisions of an earlier posture the unconverged solve had rows against."""
    if not failures:
        return ""
    more = f" and {len(failures) - 1} more" if len(failures) > 1 else ""
    return f", solving with rows against the collisions of an earlier posture: " \
        f"{failures[0]}{more}"


def _thin_pinch_note(problem, scale):
    """Say when eps may ask a two-contact pinch for more than it can give (README).

    Across an object sqrt(J_max / J_min) times longer than thick, the two fingers' levers
    about the axis across it and the line between them are about sqrt(J_min) each, so
    eq. 8a asks 2 (1 + mu^2) J_min >= eps J_max of that axis, which fails past the ratio
    sqrt(2 (1 + mu^2) / eps): a 25 cm rod of 6 mm radius, 21, against 15.8 at eps 0.01.
    """
    if problem.contacts != 2 or scale.reach.min() <= 0:
        return ""
    ratio = float(np.sqrt(scale.reach.max() / scale.reach.min()))
    limit = float(np.sqrt(2 * (1 + problem.friction_coefficient**2) / problem.epsilon))
    if ratio <= limit:
        return ""
    return (f"; the object is {ratio:.3g} times longer than thick, past the {limit:.3g} at "
            f"which eps = {problem.epsilon:g} asks a pinch across it for more torque than "
            f"two fingers there give (eq. 8a as posed): a lower epsilon, such as "
            f"{problem.epsilon / 10:g}, may plan it")


def proof_for_object(result, shape):
    """Keep an ``infeasible`` from a certificate only where it covers the whole object.

    The certificate rules out grasps on the admissible polygons. Where a mesh's or a
    cloud's leave part of its surface out (``FacetedSurface.incomplete``: holes,
    concavities, unresolved or unchosen facets), that is no proof for the object, whose
    grasp may lie there: the result is not_converged, its message saying what was proved
    and what was left out.
    """
    left_out = getattr(shape, "incomplete", "")
    if result.status == Status.INFEASIBLE and left_out:
        result.status = Status.NOT_CONVERGED
        result.message += f"; that is no proof for the object itself: {left_out}"


def _report_infeasible(result, bmi, problem, structure, circumscribing=False):
    """Say what a verified Farkas certificate proves: eq. 8a as posed, and no more.

    ``circumscribing``: the certificate is of the relaxation with circular cones of mu
    (linearized problems, ``_through_circular_cones``), which contain the pyramids.
    """
    collisions = structure.collisions
    if collisions is not None and collisions.model.pairs:
        # The half-spaces are sufficient for clearance, not necessary: the certificate
        # proves only that no grasp keeps these links in them.
        result.status = Status.NOT_CONVERGED
        result.message = ("no grasp keeps the links in the collision half-spaces chosen "
                          f"(for {len(collisions.model.pairs)} link-target pairs); they "
                          "are sufficient, not necessary, so this proves nothing more")
    elif bmi.infeasibility_certified:
        frame = UnitFrame(problem.object.shape, problem.object.pose)
        scale = structure.grasp.scale
        n = problem.contacts
        reach = ", ".join(f"{r * frame.size**2:.3g} m^2 about local axis "
                          f"{np.round(a, 3).tolist()}" for r, a in zip(scale.reach, scale.axes.T))
        # With a robot the certificate covers its constraints too: the grasp may exist
        # for other fingers, or other faces of these.
        fingers = "" if problem.robot is None else (
            ", each on its robot.contact_faces entry at a posture within the joint limits,")
        cones = ""
        if circumscribing:
            cones = (f" with circular friction cones of mu = {problem.friction_coefficient:g},"
                     " which contain every pyramid inscribed in them whatever its yaw,")
        result.status = Status.INFEASIBLE
        result.message = (
            f"the rank relaxation{cones} is infeasible (Farkas certificate verified): no "
            f"grasp with {n} contacts on the admissible region{fingers} has G G' >= eps D "
            "(eq. 8a as posed here), "
            f"eps = {problem.epsilon:g}, D = blockdiag(I, J), torques about the "
            f"object's centre {np.round(frame.center, 6).tolist()} (local), J's principal "
            f"values {reach}; a force-closure grasp with a smaller G G' is not ruled out")
    else:
        result.status = Status.NOT_CONVERGED
        result.message = (f"{problem.solver} reported the relaxation infeasible but its "
                          f"certificate did not verify ({bmi.solver_status})")


def _accept(problem, structure, x, result):
    """Snap the BMI's solution x onto the surface, map it to the world, verify it there."""
    # The structure may be cached from a problem with another pose and size: the map to
    # the world is this problem's.
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    grasp = structure.grasp
    points, axes, forces = _grasp_arrays(structure, x)
    projected, normals = structure.shape.project(points)
    # An ellipsoid's circular cones hold only the normals' directions (add_grasp_variables).
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    off_region = float(np.max(np.linalg.norm(projected - points, axis=1)))
    misaligned = float(np.max(1.0 - np.sum(axes * normals, axis=1)))
    # Written so that a NaN (a zero axis) fails too.
    if not (off_region <= REGION_TOLERANCE and misaligned <= REGION_TOLERANCE):
        result.status = Status.NOT_CONVERGED
        result.message = (f"converged point is {off_region:.2g} off the contact region and "
                          f"its normals are {misaligned:.2g} off")
        return False
    edges = None
    if problem.cone == "linearized":
        base = canonical_cone_edges(problem.friction_coefficient, problem.cone_edges)
        edges = list(edges_about_all(
            evaluate([cone.quaternion for cone in grasp.cones], x), normals, base))
    torsions = None if grasp.torsions is None else evaluate(grasp.torsions, x)
    world = frame.contacts_to_world(Contacts(projected, normals, forces, edges, torsions))
    links = None
    if structure.posture is not None:
        links = [link for link, _ in structure.posture.faces]
    grasp_verdict = verify_grasp(problem, world.points, world.normals, world.forces,
                                 world.edges, off_region * frame.size, links, world.torsions)
    posture_verdict = None
    if structure.posture is not None:
        posture_verdict = verify_posture(
            structure.posture_check, structure.posture.faces,
            joint_positions(x, structure.posture.robot), world.points, world.normals,
            structure.collisions)
    result.record(grasp_verdict, posture_verdict)
    reasons = result.verification["reasons"]
    if reasons:
        result.status = Status.NOT_CONVERGED
        result.message = "independent check failed: " + "; ".join(reasons)
        return False
    result.status = Status.CONVERGED
    result.message = "force closure verified by " + checked_by(result) + (
        posture_checked(result) if structure.posture else "")
    return True


def edges_about(quaternion: np.ndarray, normal: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Edges R e_0^j of the solved cone, turned the last bit so its axis is exactly c_i."""
    return edges_about_all(np.reshape(quaternion, (1, 4)), np.reshape(normal, (1, 3)), base)[0]


def edges_about_all(quaternions: np.ndarray, normals: np.ndarray,
                    base: np.ndarray) -> np.ndarray:
    """``edges_about`` of every contact at once: quaternions (n, 4), normals (n, 3)."""
    quaternions = np.asarray(quaternions, dtype=float)
    # R(q) (quaternion.rotation_matrix) of all contacts in one call: scipy's, (x, y, z, w)
    # first, 6x faster than R(q)'s polynomials on arrays; a zero q (which scipy refuses)
    # has no rotation.
    rotations = np.full((len(quaternions), 3, 3), np.nan)
    unit = np.linalg.norm(quaternions, axis=1) > 0
    rotations[unit] = Rotation.from_quat(quaternions[unit][:, [1, 2, 3, 0]]).as_matrix()
    axes = rotations[:, :, 2]
    normals = np.asarray(normals, dtype=float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    cosines = np.sum(axes * normals, axis=1)
    # The smallest rotation taking each axis to its normal (what align_vectors finds), by
    # Rodrigues' formula on all contacts at once (and the cross product v = a x n by hand:
    # np.cross costs more than the rest here).
    (a0, a1, a2), (n0, n1, n2) = axes.T, normals.T
    turns = np.zeros((len(axes), 3, 3))
    turns[:, 0, 1] = n0 * a1 - n1 * a0  # -v_2
    turns[:, 0, 2] = a2 * n0 - a0 * n2  # v_1
    turns[:, 1, 2] = a2 * n1 - a1 * n2  # -v_0
    turns -= np.transpose(turns, (0, 2, 1))
    near = cosines >= 0.5
    fixes = np.eye(3) + turns + turns @ turns / np.where(near, 1.0 + cosines, 1.0)[:, None, None]
    for k in np.flatnonzero(~near & unit):  # far off (never for a converged point)
        fixes[k] = Rotation.align_vectors([normals[k]], [axes[k]])[0].as_matrix()
    return np.einsum("kj,nij->nki", base, fixes @ rotations)
