"""Force closure and kinematics in one BMI: a grasp posture (Section 3.2, last paragraph).

The contacts x_i stay variables of the object's unit frame (``UnitFrame``), where force
closure is posed; the finger faces see them through the object's pose, x_base =
p + R (center + s x_i) and c_base = R c_i: linear maps, so eq. 20-21 stay bilinear.
"""

from dataclasses import dataclass

import numpy as np

from .force_closure import force_closure_program
from .kinematics import add_face_contact, add_robot_kinematics, resolve_face


@dataclass
class PostureVariables:
    """The grasp's variables plus the robot's, and each contact's finger face."""

    grasp: object
    robot: object
    faces: list  # (link, Face) per contact


def grasp_posture_program(frame, robot, limits, contact_faces, mu, cone, n_edges, epsilon):
    """Build the BMI of a force-closure grasp by the given finger faces of ``robot``.

    ``frame`` is the object's ``UnitFrame``, its pose in the robot's base frame; the
    grasp is posed on ``frame.unit``. ``contact_faces`` is one (link, face name) per
    contact.
    """
    program, grasp = force_closure_program(frame.unit, len(contact_faces), mu, cone, n_edges,
                                           epsilon)
    variables, faces = add_posture(program, grasp.points, grasp.axes, frame, robot, limits,
                                   contact_faces)
    return program, PostureVariables(grasp, variables, faces)


def add_posture(program, points, axes, frame, robot, limits, contact_faces):
    """Kinematics (eq. 18-19) and finger faces on the contacts x_i, c_i (eq. 20-21).

    Returns the ``RobotVariables`` and one (link, Face) per contact.
    """
    links = [link for link, _ in contact_faces]
    variables = add_robot_kinematics(program, robot, limits, links=links)
    rotation = frame.pose.rotation
    faces = []
    for i, (link, name) in enumerate(contact_faces):
        face = resolve_face(robot, link, name)
        point = frame.world_expression(points[i])
        normal = rotation @ np.asarray(axes[i], dtype=object)
        add_face_contact(program, variables, link, face, point, normal, name=f"contact{i}")
        faces.append((link, face))
    return variables, faces
