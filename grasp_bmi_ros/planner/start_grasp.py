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
    # What its plan tried (robot_facets): optimize does not plan those failures again.
    result.facet_assignments = data.get("facet_assignments") if links else None
    return result
