"""A grasp given by the caller as the start of ``optimize()``, verified like a planned one.

The start is a result of plan() or optimize() (a ``GraspResult`` or its JSON). It is
taken only if it is a grasp of this problem: on the contact region, with cone edges of
the problem's pyramid (linearized cones), in force closure by LP and qhull, and with a
robot, in a posture that forward kinematics puts on the contacts. It is never moved
onto the region silently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..grasp.collision import CollisionCheck, CollisionModel
from ..grasp.finger_contacts import finger_geometry
from ..grasp.kinematics import PostureCheck
from .result import Contact, GraspResult
from .synthesis import REGION_TOLERANCE, new_result
from .verification import checked_by, verify_grasp, verify_posture
from ..status import Status

if TYPE_CHECKING:  # names used in annotations only
    from .schema import Problem


def verified_start(problem: Problem, start: GraspResult | dict) -> GraspResult:
    """Return ``start`` re-verified for ``problem`` as a converged ``GraspResult``."""
    data = start.to_dict() if isinstance(start, GraspResult) else start
    if not isinstance(data, dict):
        raise InputError("start", f"must be a grasp result, got {type(start).__name__}")
    contacts = data.get("contacts")
    if not isinstance(contacts, list) or len(contacts) != problem.contacts:
        raise InputError("start.contacts", f"must list {problem.contacts} contacts")
    try:
        contacts = [Contact(**c) for c in contacts]
        points, normals, forces = (np.array([getattr(c, key) for c in contacts], dtype=float)
                                   for key in ("position", "normal", "force"))
        linearized = problem.cone == "linearized"
        edges = [np.array(c.cone_edges, dtype=float) for c in contacts] if linearized \
            else None
    except (TypeError, ValueError) as error:
        raise InputError("start.contacts", f"each needs position, normal, force and "
                         f"cone_edges as numbers ({error})") from None
    if points.shape != (problem.contacts, 3) or linearized and any(
            e.shape != (problem.cone_edges, 3) for e in edges):
        raise InputError("start.contacts", f"need 3-vectors and {problem.cone_edges} cone "
                         "edges each")
    facet_assignments = _facet_assignments(problem, data.get("facet_assignments"))
    result = new_result(problem)
    shape, pose = problem.object.shape, problem.object.pose
    local = pose.to_local(points)
    off_region = shape.region_distance(local)
    worst = int(np.argmax(off_region))
    if off_region[worst] > REGION_TOLERANCE * shape.size:
        raise InputError(f"start.contacts[{worst}].position",
                         f"is {off_region[worst]:.3g} m off the object's contact region")
    surface = pose.vector_to_world(shape.outward_normal(local))
    tilt = 1.0 - np.sum(surface * normals, axis=1) / np.linalg.norm(normals, axis=1)
    worst = int(np.argmax(tilt))
    if tilt[worst] > REGION_TOLERANCE:
        raise InputError(f"start.contacts[{worst}].normal",
                         "is not the object's outward normal at the contact")
    links = None
    if problem.robot is not None:
        links = [link for link, _ in problem.robot.contact_faces]
    grasp = verify_grasp(problem, points, normals, forces, edges, float(off_region.max()),
                         links)
    posture = None
    if problem.robot is not None:
        joints = data.get("joint_positions")
        if not isinstance(joints, dict) or set(joints) != set(problem.robot.limits):
            raise InputError("start.joint_positions", "must give every movable joint")
        robot = problem.robot
        faces = [(link, finger_geometry(robot.model, link, spec))
                 for link, spec in robot.contact_faces]
        posture = verify_posture(PostureCheck(robot.model, robot.limits), faces,
                                 {k: float(v) for k, v in joints.items()}, points, normals,
                                 CollisionCheck(CollisionModel.of_problem(problem)))
    result.record(grasp, posture)
    if result.verification["reasons"]:
        raise InputError("start", "is not a verified grasp of this problem: "
                         + "; ".join(result.verification["reasons"]))
    result.status = Status.CONVERGED
    result.message = "start grasp verified by " + checked_by(result)
    result.facet_assignments = facet_assignments
    return result


def _facet_assignments(problem: Problem, entries) -> list[dict] | None:
    """Return what the start's plan tried (robot_facets), checked; None where unused.

    With a robot on a faceted object optimize does not plan the start's failed
    assignments again, so each must be such a record: a wrong one would skip a plan.
    """
    facets = getattr(problem.object.shape, "facets", None)
    if entries is None or problem.robot is None or facets is None:
        return None
    if not isinstance(entries, list):
        raise InputError("start.facet_assignments", "must be a list of planned assignments")
    planned = (Status.CONVERGED, Status.INFEASIBLE, Status.NOT_CONVERGED, Status.CANCELLED)
    for i, entry in enumerate(entries):
        field = f"start.facet_assignments[{i}]"
        if not isinstance(entry, dict) or set(entry) != {"facets", "status", "message"}:
            raise InputError(field, "must have exactly the keys facets, status and message")
        indices = entry["facets"]
        if not isinstance(indices, list) or len(indices) != problem.contacts or not all(
                isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(facets)
                for k in indices):
            raise InputError(f"{field}.facets", f"must list {problem.contacts} facet "
                             f"indices in [0, {len(facets) - 1}], got {indices!r}")
        if entry["status"] not in planned:
            raise InputError(f"{field}.status", "must be one of "
                             f"{', '.join(planned)}, got {entry['status']!r}")
        if not isinstance(entry["message"], str):
            raise InputError(f"{field}.message", "must be a string")
    return entries
