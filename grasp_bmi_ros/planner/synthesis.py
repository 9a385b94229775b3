"""plan(): force-closure grasp synthesis (Section 3.1), verified before it is reported.

What theory alone proves (``proved_infeasible``: two point contacts, frictionless
spheres...) is reported ``infeasible`` before any SDP. Otherwise the BMI is posed in the
object's unit frame (``UnitFrame``: centred on the object, scaled to unit size), with
eq. 8a as G G' >= eps D (``wrench_scale``), so ``epsilon`` is a fraction of what a grasp
on this object can have. Results are mapped back to the world frame and checked there by
``verify_force_closure`` (an LP and a qhull hull, no SDP).
"""

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..bmi import SemidefiniteRelaxation, SequentialSdpOptions, evaluate, solve_bmi
from ..bmi.linearization import carry_over
from ..grasp.collision import CollisionCheck, CollisionModel
from ..grasp.force_closure import force_closure_program, proved_infeasible
from ..grasp.kinematics import PostureCheck, joint_positions
from ..grasp.posture import grasp_posture_program
from ..grasp.quality import (Q1_CONE_EDGES, canonical_cone_edges, verify_force_closure,
                             verify_on_surface)
from ..grasp.unit_frame import UnitFrame
from .result import Contact, GraspResult, Progress

# A converged point must lie this close (unit-size frame) to the admissible region.
REGION_TOLERANCE = 1e-3
VERIFY_TOLERANCE = 1e-5


class GraspPlanner:
    """Plans grasps, keeping one built SDP per problem structure across calls.

    The last ``cache_size`` structures are kept (least recently used dropped), so a
    long-running node that sees many objects does not grow without bound.
    """

    def __init__(self, cache_size=16):
        self._built = OrderedDict()
        # Link-target pairs the exact check found overlapping, per problem, and their
        # half-spaces: every later build keeps them apart (grasp.collision).
        self._pairs = {}
        self._cache_size = cache_size
        self._lock = threading.Lock()

    def plan(self, problem, progress=None, should_stop=None):
        """Synthesize a force-closure grasp; ``converged`` only if verified."""
        start = time.perf_counter()
        reason = proved_infeasible(problem.contacts, problem.friction_coefficient,
                                   problem.object.shape,
                                   problem.contact_model)
        if reason is not None:
            result = new_result(problem)
            result.status = "infeasible"
            result.message = f"no force-closure grasp exists: {reason}"
            result.total_seconds = time.perf_counter() - start
            return result
        with self._lock:
            result = new_result(problem)
            reporter = _Reporter(progress, result, start)
            attempt, near = 0, None
            while attempt < problem.attempts:
                build_start = time.perf_counter()
                structure = self._structure(problem)
                warm = None if near is None else carry_over(structure.relaxation.program,
                                                            *near)
                result.build_seconds += time.perf_counter() - build_start
                result.attempts = attempt + 1
                # A posture's kinematic blocks need x_lin = x_k between restarts.
                options = SequentialSdpOptions(max_iterations=problem.max_iterations,
                                               seed=problem.seed + attempt,
                                               randomize_every_step=problem.robot is None,
                                               start=warm)
                near = None
                # A polished point ends Algorithm 1 only once it passes _accept.
                bmi = solve_bmi(structure.relaxation, options, reporter, should_stop,
                                lambda x: _accept(problem, structure, x, result))
                reporter.absorb(bmi)
                if bmi.status == "infeasible":
                    _report_infeasible(result, bmi, problem, structure)
                    break
                if bmi.status == "cancelled":
                    result.status, result.message = "cancelled", "cancelled on request"
                    break
                if bmi.status != "converged":
                    result.status = "not_converged"
                    result.message = (f"rank gap trace(X) - x x' {bmi.rank_gap:.3g} after "
                                      f"{len(bmi.rank_gaps)} iterations"
                                      if bmi.rank_gaps else bmi.solver_status)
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
                if self._learn_overlaps(problem, structure):
                    near = (structure.relaxation.program.variable_names, bmi.x)
                else:
                    attempt += 1
        result.total_seconds = time.perf_counter() - start
        return result

    def _structure(self, problem):
        """Return the BMI and SDP of the problem's structure, built once."""
        structure_key = _structure_key(problem)  # hashes every vertex and facet: once
        pairs = self._pairs.get(structure_key, {})
        key = structure_key + (tuple(sorted(pairs)),)
        if key in self._built:
            self._built.move_to_end(key)
        else:
            if len(self._built) >= self._cache_size:
                self._built.popitem(last=False)
            self._built[key] = _build(problem, pairs)
        return self._built[key]

    def _learn_overlaps(self, problem, structure):
        """Add the pairs the last exact check found overlapping; True if any was new."""
        if structure.collisions is None or structure.collisions.last_report is None:
            return False
        key = _structure_key(problem)
        known = self._pairs.get(key, {})
        found = {pair: half_space for pair, half_space
                 in structure.collisions.last_report.overlapping.items() if pair not in known}
        if found:
            self._pairs[key] = {**known, **found}
        return bool(found)


@dataclass
class _Structure:
    """What one problem structure is built into; the robot fields only with a robot."""

    shape: object  # the shape the BMI is posed on: the first problem's UnitFrame.unit
    grasp: object  # GraspVariables
    relaxation: object
    posture: object = None  # PostureVariables
    posture_check: object = None
    collisions: object = None  # CollisionCheck


def _build(problem, pairs=None):
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    # gamma is a length (N m per N), so it scales with the object.
    options = (problem.friction_coefficient, problem.cone, problem.cone_edges, problem.epsilon,
               problem.torsional_friction / frame.size)
    if problem.robot is None:
        program, grasp = force_closure_program(frame.unit, problem.contacts, *options)
        return _Structure(frame.unit, grasp, SemidefiniteRelaxation(program))
    robot = problem.robot
    model = CollisionModel.of_problem(problem).with_pairs(pairs or {})
    program, posture = grasp_posture_program(frame, robot.model, robot.limits,
                                             robot.contact_faces, *options, collisions=model)
    return _Structure(frame.unit, posture.grasp, SemidefiniteRelaxation(program), posture,
                      PostureCheck(robot.model, robot.limits), CollisionCheck(model))


_DEFAULT_PLANNER = GraspPlanner()


def plan(problem, progress=None, should_stop=None):
    """Synthesize a force-closure grasp for ``problem`` (see ``GraspPlanner.plan``)."""
    return _DEFAULT_PLANNER.plan(problem, progress, should_stop)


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
    numbers = np.fromiter(_shape_numbers(shape), float) / shape.size
    geometry = tuple(np.round(numbers, 12))
    key = (type(shape).__name__, geometry, getattr(shape, "facet_shrink", None),
           problem.contacts, problem.friction_coefficient,
           problem.cone, problem.cone_edges if problem.cone == "linearized" else 0,
           problem.epsilon, problem.contact_model,
           round(problem.torsional_friction / shape.size, 12))
    robot = problem.robot
    if robot is None:
        return key
    pose = problem.object.pose
    obstacles = tuple(repr(o.to_dict()) for o in problem.obstacles)
    return key + (robot.urdf, robot.base_link, robot.contact_faces,
                  tuple(sorted(robot.limits.items())),
                  tuple(pose.position.round(12)), tuple(pose.orientation.round(12)),
                  round(shape.size, 12), tuple(np.round(shape.center, 12)),
                  obstacles, problem.clearance)


def _shape_numbers(shape):
    """Yield the shape's numbers about its centre (a polyhedron's vertices from it)."""
    for name in ("radius", "semi_axes", "height"):
        if hasattr(shape, name):
            yield from np.ravel(getattr(shape, name))
    if hasattr(shape, "vertices"):
        yield from np.ravel(shape.vertices - shape.center)
    # A mesh's or cloud's admissible polygons are not a function of its vertices.
    for facet in getattr(shape, "facets", ()) if hasattr(shape, "surface_deviation") else ():
        yield from np.ravel(facet.shrunk_polygon - shape.center)


def new_result(problem):
    linearized = problem.cone == "linearized"
    soft = problem.contact_model == "soft"
    robot = problem.robot is not None
    return GraspResult(status="not_converged", object=problem.object.to_dict(),
                       friction_coefficient=problem.friction_coefficient, cone=problem.cone,
                       num_cone_edges=problem.cone_edges if linearized else None,
                       contact_model=problem.contact_model,
                       torsional_friction=problem.torsional_friction if soft else None,
                       clearance=problem.clearance if robot else None,
                       obstacles=[o.to_dict() for o in problem.obstacles] if robot else None)


def _report_infeasible(result, bmi, problem, structure):
    """Say what a verified Farkas certificate proves: eq. 8a as posed, and no more."""
    collisions = structure.collisions
    if collisions is not None and collisions.model.pairs:
        # The half-spaces are sufficient for clearance, not necessary: the certificate
        # proves only that no grasp keeps these links in them.
        result.status = "not_converged"
        result.message = ("no grasp keeps the links in the collision half-spaces chosen "
                          f"(for {len(collisions.model.pairs)} link-obstacle pairs); they "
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
        result.status = "infeasible"
        result.message = (
            f"the rank relaxation is infeasible (Farkas certificate verified): no grasp with "
            f"{n} contacts on the admissible region{fingers} has G G' >= eps D (eq. 8a as "
            "posed here), "
            f"eps = {problem.epsilon:g}, D = blockdiag(I, J), torques about the "
            f"object's centre {np.round(frame.center, 6).tolist()} (local), J's principal "
            f"values {reach}; a force-closure grasp with a smaller G G' is not ruled out")
    else:
        result.status = "not_converged"
        result.message = ("Clarabel reported the relaxation infeasible but its certificate "
                          f"did not verify ({bmi.solver_status})")


def _accept(problem, structure, x, result):
    """Snap the BMI's solution x onto the surface, map it to the world, verify it there."""
    # The structure may be cached from a problem with another pose and size: the map to
    # the world is this problem's.
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    grasp = structure.grasp
    points = evaluate(grasp.points, x)
    projected, normals = structure.shape.project(points)
    axes = evaluate(grasp.axes, x)
    off_region = float(np.max(np.linalg.norm(projected - points, axis=1)))
    misaligned = float(np.max(1.0 - np.sum(axes * normals, axis=1)))
    if off_region > REGION_TOLERANCE or misaligned > REGION_TOLERANCE:
        result.status = "not_converged"
        result.message = (f"converged point is {off_region:.2g} off the contact region and "
                          f"its normals are {misaligned:.2g} off")
        return False
    forces = evaluate(grasp.forces, x)
    edges = None
    if problem.cone == "linearized":
        base = canonical_cone_edges(problem.friction_coefficient, problem.cone_edges)
        edges = [frame.vector_to_world(edges_about(evaluate(cone.quaternion, x), normal, base))
                 for cone, normal in zip(grasp.cones, normals)]
    world_points = frame.to_world(projected)
    world_normals = frame.vector_to_world(normals)
    world_forces = frame.vector_to_world(forces)
    # tau of the unit-size object, times the size: N m for the same force scale.
    torsions = None if grasp.torsions is None else evaluate(grasp.torsions, x) * frame.size
    links = None
    if structure.posture is not None:
        links = [link for link, _ in structure.posture.faces]
    record_grasp(problem, world_points, world_normals, world_forces, edges, result,
                 off_region * frame.size, links, torsions)
    if structure.posture is not None:
        _verify_posture(structure, x, world_points, world_normals, result)
    reasons = result.verification["reasons"]
    if reasons:
        result.status = "not_converged"
        result.message = "independent check failed: " + "; ".join(reasons)
        return False
    result.status = "converged"
    result.message = "force closure verified by " + checked_by(result) + (
        POSTURE_CHECKED if structure.posture else "")
    return True


# What verified a robot's grasp besides force closure (verify_posture's checks).
POSTURE_CHECKED = (", posture by forward kinematics (yourdfpy), its links clear of the "
                   "object and the obstacles by exact distances (FCL)")


def checked_by(result):
    """Say what verified the recorded grasp's force closure (the LP runs near the boundary)."""
    lp = result.verification.get("lp_margin") is not None
    return "LP and qhull" if lp else "qhull (its wrench-hull facets)"


def record_grasp(problem, points, normals, forces, edges, result, region_distance,
                 links=None, torsions=None, inscribed_edges=None):
    """Verify a world-frame grasp by LP and qhull; record contacts, q1 and verification.

    ``edges`` holds one (n_e, 3) array per contact (linearized cones) or is None;
    ``torsions`` one torque about the normal per soft contact, or None. The
    status is the caller's to set, from ``result.verification["reasons"]``, once it has
    added its own checks. ``inscribed_edges``: rays in the nonlinear cones that join the
    pyramids of Q1's lower bound (``verify_force_closure``).
    """
    pose = problem.object.pose
    check = verify_force_closure(points, normals, forces, problem.friction_coefficient,
                                 pose.position, edges=edges, tol=VERIFY_TOLERANCE,
                                 weight=problem.wrench_weights, frame_rotation=pose.rotation,
                                 torsional_friction=problem.torsional_friction,
                                 torsions=torsions, inscribed_edges=inscribed_edges)
    result.verification = {
        "force_closure": check.ok,
        "reasons": list(check.reasons),
        "grasp_map_rank": check.rank,
        "wrench_rank": check.wrench_rank,
        "equilibrium_residual": check.equilibrium_residual,
        "worst_cone_violation": check.worst_cone_violation,
        "lp_margin": check.lp_margin,
        "max_region_distance": region_distance,
    }
    # Meshes and point clouds: each contact on the measured surface itself, checked here
    # against the mesh or cloud rather than the admissible facets it was planned on.
    distance, angle, reasons = verify_on_surface(problem.object.shape, pose.to_local(points),
                                                 pose.vector_to_local(normals))
    if distance is not None:
        result.verification["max_surface_distance"] = distance
        result.verification["max_surface_angle"] = angle
        result.verification["reasons"] += reasons
    result.q1 = check.q1
    if edges is None:
        result.q1_upper = check.q1_upper
        result.q1_bound = (f"inscribed {Q1_CONE_EDGES}-edge pyramids: a lower bound of the "
                           "cones' Q1 (q1_upper: an upper bound)")
    else:
        result.q1_bound = "exact for the linearized cones"
    links = links or [None] * len(points)
    result.contacts = [
        Contact(p.tolist(), n.tolist(), f.tolist(),
                None if edges is None else edges[i].tolist(), links[i],
                None if torsions is None else float(torsions[i]))
        for i, (p, n, f) in enumerate(zip(points, normals, forces))
    ]


def _verify_posture(structure, x, points, normals, result):
    verify_posture(structure.posture_check, structure.posture.faces,
                   joint_positions(x, structure.posture.robot), points, normals, result,
                   structure.collisions)


def verify_posture(check, faces, joints, points, normals, result, collisions=None):
    """Forward kinematics through yourdfpy: joint limits, and every face on its contact.

    ``faces`` holds one (link, finger geometry) per contact, ``points`` and ``normals``
    the world contacts; records the joints, the link poses and the verdict in ``result``.
    With ``collisions`` (a ``CollisionCheck``) the links' exact distances to the object
    and the obstacles are checked too, and the least is recorded.
    """
    contacts = [(link, face, x, c) for (link, face), x, c in zip(faces, points, normals)]
    failures = check.failures(joints, contacts=contacts)
    poses = check.poses(joints)
    if collisions is not None:
        report = collisions.check(poses)
        failures += report.failures
        result.min_clearance = report.min_clearance
        result.min_clearance_link = report.min_clearance_link
    result.joint_positions = joints
    result.link_poses = {link: {"position": pose[:3, 3].tolist(),
                                "orientation": Rotation.from_matrix(pose[:3, :3]).as_quat()
                                .tolist()}
                         for link, pose in poses.items()}
    result.verification["posture"] = not failures
    result.verification["reasons"].extend(failures)


def edges_about(quaternion, normal, base):
    """Edges R e_0^j of the solved cone, turned the last bit so its axis is exactly c_i."""
    w, x, y, z = quaternion / np.linalg.norm(quaternion)
    rotation = Rotation.from_quat([x, y, z, w])
    fix, _ = Rotation.align_vectors([normal], [rotation.apply([0.0, 0.0, 1.0])])
    return (fix * rotation).apply(base)
