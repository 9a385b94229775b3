"""Force closure and kinematics in one BMI: a grasp posture (Section 3.2, last paragraph).

The contacts x_i stay variables of the object's unit frame (``UnitFrame``), where force
closure is posed; the finger faces see them through the object's pose, x_base =
p + R (center + s x_i) and c_base = R c_i: linear maps, so eq. 20-21 stay bilinear.
"""

from dataclasses import dataclass

import numpy as np

from .force_closure import force_closure_program
from .finger_contacts import finger_geometry
from .kinematics import add_robot_kinematics


@dataclass
class PostureVariables:
    """The grasp's variables plus the robot's, and each contact's finger geometry."""

    grasp: object
    robot: object
    faces: list  # (link, finger geometry) per contact


def grasp_posture_program(frame, robot, limits, contact_faces, mu, cone, n_edges, epsilon,
                          torsional_friction=0.0, collisions=None):
    """Build the BMI of a force-closure grasp by the given finger faces of ``robot``.

    ``frame`` is the object's ``UnitFrame``, its pose in the robot's base frame; the
    grasp is posed on ``frame.unit``. ``contact_faces`` is one (link, face name or
    ``ContactSpec``) per contact. ``collisions`` (a ``collision.CollisionModel``) keeps
    the links off the object and the obstacles.
    """
    # Finger faces align with unit normals.
    program, grasp = force_closure_program(frame.unit, len(contact_faces), mu, cone, n_edges,
                                           epsilon, torsional_friction, unit_normals=True)
    extra = () if collisions is None else collisions.links
    variables, faces = add_posture(program, grasp.points, grasp.axes, frame, robot, limits,
                                   contact_faces, extra)
    if collisions is not None:
        collisions.add_to(program, variables)
    return program, PostureVariables(grasp, variables, faces)


def add_posture(program, points, axes, frame, robot, limits, contact_faces, extra_links=()):
    """Kinematics (eq. 18-19) and finger geometry on the contacts x_i, c_i (eq. 20-21).

    ``extra_links`` are modelled too. Returns the ``RobotVariables`` and one (link,
    finger geometry) per contact.
    """
    links = [link for link, _ in contact_faces] + list(extra_links)
    variables = add_robot_kinematics(program, robot, limits, links=links)
    rotation = frame.pose.rotation
    faces = []
    for i, (link, spec) in enumerate(contact_faces):
        geometry = finger_geometry(robot, link, spec, f"robot.contact_faces[{i}]")
        point = frame.world_expression(points[i])
        normal = rotation @ np.asarray(axes[i], dtype=object)
        geometry.add(program, variables, link, point, normal, name=f"contact{i}")
        faces.append((link, geometry))
    return variables, faces
