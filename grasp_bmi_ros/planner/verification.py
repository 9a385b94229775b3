"""The independent checks every reported grasp passes, returned rather than recorded.

``verify_grasp`` checks force closure by LP and qhull (no SDP) and the contacts on the
measured surface; ``verify_posture`` checks a robot's posture by forward kinematics and
exact distances. Each returns what it computed; ``GraspResult.record`` sets it on the
result, and the caller sets the status from the reasons once it has added its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from ..grasp.quality import Q1_CONE_EDGES, verify_force_closure, verify_on_surface
from .result import Contact

if TYPE_CHECKING:  # names used in annotations only
    from ..grasp.collision import CollisionCheck
    from ..grasp.finger_contacts import CylinderGeometry, FaceGeometry, SphereGeometry
    from ..grasp.kinematics import PostureCheck
    from .result import GraspResult
    from .schema import Problem

VERIFY_TOLERANCE = 1e-5


def posture_checked(result: GraspResult) -> str:
    """Say what verified a robot's grasp besides force closure (verify_posture's checks)."""
    touch = f" (touch_links {', '.join(result.touch_links)}: at most touch_depth " \
        f"{result.touch_depth:g} m into it)" if result.touch_links else ""
    return (", posture by forward kinematics (yourdfpy), its links clear of the object"
            f"{touch}, the obstacles and each other (bar the pairs listed in "
            "self_collision_disabled, and not at all with robot.self_collision false) by "
            "exact distances (FCL)")


@dataclass(frozen=True)
class GraspVerdict:
    """What ``verify_grasp`` computed: the result's verification, Q1 and contacts.

    ``exact``: the cones were linearized, so ``q1`` is exact and ``q1_upper`` does not
    apply (the result's is left as it is).
    """

    verification: dict
    q1: float
    q1_bound: str
    contacts: list[Contact]
    exact: bool
    q1_upper: float | None = None


@dataclass(frozen=True)
class PostureVerdict:
    """What ``verify_posture`` computed: the joints, the link poses and the failures.

    ``clearances`` holds the ``GraspResult`` fields of the exact-distance check by name
    (empty when no collision check was given: the result's are left as they are).
    """

    joint_positions: dict[str, float]
    link_poses: dict
    failures: list[str]
    clearances: dict = field(default_factory=dict)


def checked_by(result: GraspResult) -> str:
    """Say what verified the recorded grasp's force closure (the LP runs near the boundary)."""
    lp = result.verification.get("lp_margin") is not None
    return "LP and qhull" if lp else "qhull (its wrench-hull facets)"


def verify_grasp(problem: Problem, points: np.ndarray, normals: np.ndarray,
                 forces: np.ndarray, edges: list[np.ndarray] | None,
                 region_distance: float, links: Sequence[str | None] | None = None,
                 torsions: np.ndarray | None = None,
                 inscribed_edges: list[np.ndarray] | None = None) -> GraspVerdict:
    """Verify a world-frame grasp by LP and qhull: its contacts, q1 and verification.

    ``edges`` holds one (n_e, 3) array per contact (linearized cones) or is None;
    ``torsions`` one torque about the normal per soft contact, or None. The
    status is the caller's to set, from ``verification["reasons"]``, once it has
    added its own checks. ``inscribed_edges``: rays in the nonlinear cones that join the
    pyramids of Q1's lower bound (``verify_force_closure``).
    """
    pose = problem.object.pose
    check = verify_force_closure(points, normals, forces, problem.friction_coefficient,
                                 pose.position, edges=edges, tol=VERIFY_TOLERANCE,
                                 weight=problem.wrench_weights, frame_rotation=pose.rotation,
                                 torsional_friction=problem.torsional_friction,
                                 torsions=torsions, inscribed_edges=inscribed_edges)
    verification = {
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
        verification["max_surface_distance"] = distance
        verification["max_surface_angle"] = angle
        verification["reasons"] += reasons
    links = links or [None] * len(points)
    contacts = [
        Contact(p.tolist(), n.tolist(), f.tolist(),
                None if edges is None else edges[i].tolist(), links[i],
                None if torsions is None else float(torsions[i]))
        for i, (p, n, f) in enumerate(zip(points, normals, forces))
    ]
    if edges is None:
        return GraspVerdict(verification, check.q1,
                            f"inscribed {Q1_CONE_EDGES}-edge pyramids and the rim rays "
                            "cut in where their hull is nearest the origin: a lower bound of "
                            "the cones' Q1 (q1_upper: an upper bound)", contacts, exact=False,
                            q1_upper=check.q1_upper)
    return GraspVerdict(verification, check.q1, "exact for the linearized cones", contacts,
                        exact=True)


def verify_posture(check: PostureCheck,
                   faces: list[tuple[str, FaceGeometry | SphereGeometry | CylinderGeometry]],
                   joints: dict[str, float], points: np.ndarray, normals: np.ndarray,
                   collisions: CollisionCheck | None = None) -> PostureVerdict:
    """Forward kinematics through yourdfpy: joint limits, and every face on its contact.

    ``faces`` holds one (link, finger geometry) per contact, ``points`` and ``normals``
    the world contacts; returns the joints, the link poses and the failures.
    With ``collisions`` (a ``CollisionCheck``) the links' exact distances to the object,
    the obstacles and each other are checked too, and the least are returned.
    """
    contacts = [(link, face, x, c) for (link, face), x, c in zip(faces, points, normals)]
    failures = check.failures(joints, contacts=contacts)
    poses = check.poses(joints)
    clearances = {}
    if collisions is not None:
        report = collisions.check(poses)
        failures += report.failures
        clearances = {
            "min_clearance": report.min_clearance,
            "min_clearance_link": report.min_clearance_link,
            "min_self_clearance": report.min_self_clearance,
            "min_self_clearance_pair": report.min_self_clearance_pair
            and list(report.min_self_clearance_pair),
            "self_collision_disabled": [list(pair) for pair in collisions.model.disabled],
            "min_touch_distance": report.min_touch_distance,
            "min_touch_link": report.min_touch_link,
        }
    link_poses = {link: {"position": pose[:3, 3].tolist(),
                         "orientation": Rotation.from_matrix(pose[:3, :3]).as_quat().tolist()}
                  for link, pose in poses.items()}
    return PostureVerdict(joints, link_poses, failures, clearances)
