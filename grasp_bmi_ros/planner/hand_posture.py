"""The robot side of grasp optimisation: the hand's posture moves with the grasp.

A step of the optimisation satisfies the kinematics (eq. 18-21) only to first order, so
its point is restored onto them (``bmi.restore``) before the grasp is read off; the
posture is then checked by forward kinematics through yourdfpy, and its links' exact
distances, like every planned one.

Collisions are learned as in planning (``grasp.collision``): a link found overlapping
the object, where a contact's face plane can keep it off (``collision.BehindFace``), gets
that plane's rows in every later step, to first order and no more violated than at the
step's start (the rows are conservative, so a clear posture may violate them). Other
overlaps only reject the step.
"""

from typing import TYPE_CHECKING

import numpy as np

from ..bmi.linearization import assign, complete, first_order, restore, variable_indices
from ..grasp.collision import BehindFace, CollisionCheck, CollisionModel
from ..grasp.finger_contacts import finger_geometry
from ..grasp.kinematics import PostureCheck, assign_joints, joint_positions
from ..grasp.posture import add_posture

if TYPE_CHECKING:  # names used in annotations only
    from ..bmi import BilinearProgram
    from ..grasp.sos import GraspGeometry
    from ..grasp.unit_frame import UnitFrame
    from .optimization import Grasp
    from .schema import Problem

STATE_TOLERANCE = 1e-6


class HandPosture:
    """Kinematic constraints on a grasp program's contacts and what reads them back."""

    def __init__(self, problem: "Problem", frame: "UnitFrame", program: "BilinearProgram",
                 geometry: "GraspGeometry"):
        """Add eq. 18-21 for ``geometry``'s contacts to ``program`` (``sos.grasp_program``)."""
        self.check = PostureCheck(problem.robot.model, problem.robot.limits)
        # Exact distances only: the optimisation BMI does not model collisions.
        self.collisions = CollisionCheck(CollisionModel.of_problem(problem))
        self.faces = [(link, finger_geometry(problem.robot.model, link, spec))
                      for link, spec in problem.robot.contact_faces]
        robot = problem.robot
        self.variables, _ = add_posture(
            program, geometry.points, geometry.axes, frame, robot.model, robot.limits,
            robot.contact_faces)
        self.program = program.copy()  # the grasp and its kinematics, no certificate
        self.separations = {}  # learned (element, "object") pairs: their face-plane rows

    def state(self, grasp: "Grasp", geometry: "GraspGeometry", base: np.ndarray
              ) -> np.ndarray | None:
        """Return the grasp's point of the kinematic program: its own, or one from its joints."""
        if grasp.state is not None:
            return grasp.state
        point = np.zeros(self.program.num_variables)
        assign(point, geometry.points, grasp.points)
        assign(point, geometry.axes, grasp.normals)
        assign(point, geometry.quaternions, grasp.quaternions(base))
        assign(point, geometry.edges, grasp.edges)
        known = variable_indices(geometry.points, geometry.axes, geometry.quaternions,
                                 geometry.edges)
        known += assign_joints(point, self.variables, grasp.joints)
        point, determined = complete(self.program, point, known)
        if not determined.all():
            return None
        # A planned posture is already on the kinematics to the SDP's accuracy (9e-8 for
        # one re-solved from a colliding posture), where restore's SOCP steps, accurate
        # to ~1e-5, only move it off them; it is only the step's expansion point, and
        # every step's grasp is checked by forward kinematics again.
        return restore(self.program, point, tolerance=STATE_TOLERANCE)

    def restored(self, x: np.ndarray) -> tuple[np.ndarray, dict[str, float]] | None:
        """Return (kinematic point, joint values) nearest the step's point x, or None."""
        state = restore(self.program, x[:self.program.num_variables])
        if state is None:
            return None
        return state, joint_positions(state, self.variables)

    def failures(self, joints: dict[str, float], points: np.ndarray, normals: np.ndarray
                 ) -> list[str]:
        """Return what forward kinematics finds wrong with the posture at world contacts.

        The links' exact distances too: the BMI does not model collisions, and a climb
        that went on through colliding postures gained nothing it could return (on the
        Fig. 21 can from its tip, the certified bound rose from 0.21 to 0.27 while
        finger_2_link_2 sank 0.7-2.7 mm into the can, so the result stayed at 0.21).
        Rejected, the step shrinks and the climb follows the collision boundary.
        """
        contacts = [(link, face, x, c) for (link, face), x, c in zip(self.faces, points, normals)]
        failures = self.check.failures(joints, contacts=contacts)
        if failures:
            return failures
        report = self.collisions.check(self.check.poses(joints))
        model = self.collisions.model
        for pair, half_space in report.overlapping.items():
            if isinstance(half_space, BehindFace) and pair not in self.separations:
                self.separations[pair] = half_space.rows(
                    self.program, self.variables, model.elements[pair[0]], model.margin(*pair))
        return report.failures

    def separation_rows(self, point: np.ndarray) -> list:
        """Rows >= 0: the learned face planes to first order about ``point``, no worse there."""
        return [first_order(row, point) - min(0.0, row.evaluate(point))
                for rows in self.separations.values() for row in rows]
