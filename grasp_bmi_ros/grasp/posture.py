"""Force closure and kinematics in one BMI: a grasp posture (Section 3.2, last paragraph).

The contacts x_i stay variables of the unit-size object frame, where force closure is
posed; the finger faces see them through the object's pose, x_base = p + R (s x_i) and
c_base = R c_i: linear maps, so eq. 20-21 stay bilinear.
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


def grasp_posture_program(shape, size, pose, robot, limits, contact_faces, mu, cone, n_edges,
                          epsilon, torsional_friction=0.0, collisions=None):
    """Build the BMI of a force-closure grasp by the given finger faces of ``robot``.

    ``shape`` is the object scaled to unit size (``size`` metres per unit) and posed by
    ``pose`` in the robot's base frame; ``contact_faces`` is one (link, face name) per
    contact. ``collisions`` (a ``collision.CollisionModel``) keeps the links off the
    object and the obstacles.
    """
    program, grasp = force_closure_program(shape, len(contact_faces), mu, cone, n_edges,
                                           epsilon, torsional_friction)
    extra = () if collisions is None else collisions.links
    variables, faces = add_posture(program, grasp.points, grasp.axes, size, pose, robot, limits,
                                   contact_faces, extra)
    if collisions is not None:
        collisions.add_to(program, variables)
    return program, PostureVariables(grasp, variables, faces)


def add_posture(program, points, axes, size, pose, robot, limits, contact_faces,
                extra_links=()):
    """Kinematics (eq. 18-19) and finger faces on the contacts x_i, c_i (eq. 20-21).

    ``extra_links`` are modelled too. Returns the ``RobotVariables`` and one (link, Face)
    per contact.
    """
    links = [link for link, _ in contact_faces] + list(extra_links)
    variables = add_robot_kinematics(program, robot, limits, links=links)
    rotation = pose.rotation
    faces = []
    for i, (link, name) in enumerate(contact_faces):
        face = resolve_face(robot, link, name)
        point = pose.position + rotation @ (size * points[i])
        normal = rotation @ np.asarray(axes[i], dtype=object)
        add_face_contact(program, variables, link, face, point, normal, name=f"contact{i}")
        faces.append((link, face))
    return variables, faces
