"""Force closure as a BMI (eq. 8a-8d) over contact points, forces and friction cones.

Soft-finger contacts add a torque tau_i c_i about each contact normal, bounded by
|tau_i| <= gamma f_i . c_i (gamma in metres: N m of torsion per N of normal force). Each
contact wrench is then [f_i; x_i x f_i + tau_i c_i], so G gains a column [0; c_i] per
contact (eq. 8a) and the torque balance of eq. 8b gains tau_i c_i.
"""

from dataclasses import dataclass

import numpy as np

from ..bmi import BilinearProgram, cross, dot
from .contact_regions import add_contact_region
from .friction import INTERIOR_MARGIN, add_linearized_cone, add_nonlinear_cone


@dataclass
class GraspVariables:
    """The decision variables (or expressions) of one grasp, per contact."""

    points: np.ndarray  # x_i, (n, 3)
    forces: np.ndarray  # f_i, (n, 3)
    axes: np.ndarray  # c_i, (n, 3)
    cones: list  # LinearizedCone per contact, or empty for nonlinear cones
    torsions: np.ndarray = None  # tau_i, (n,), soft-finger contacts only


def skew(v):
    """[v]x of eq. 9, for numbers or polynomials."""
    zero = 0.0 * v[0]
    return np.array([[zero, -v[2], v[1]], [v[2], zero, -v[0]], [-v[1], v[0], zero]],
                    dtype=object)


def gram_of_grasp_map(points, soft_axes=None):
    """G G' of eq. 9 in closed form: [[n I, -S], [S, sum |x|^2 I - x x']], S = sum [x]x.

    With ``soft_axes`` (soft-finger contacts) G has a column [0; c_i] per contact, which
    adds sum c_i c_i' to the torque block.
    """
    n = len(points)
    S = sum(skew(x) for x in points)
    lower_right = sum(dot(x, x) * np.eye(3) - np.outer(x, x) for x in points)
    if soft_axes is not None:
        lower_right = lower_right + sum(np.outer(c, c) for c in soft_axes)
    top = np.hstack([n * np.eye(3), -S])
    return np.vstack([top, np.hstack([S, lower_right])]).astype(object)


def add_grasp_variables(program, shape, num_contacts, mu, cone, n_edges,
                        torsional_friction=0.0):
    """x_i on S_i, f_i in FC_i: eq. 8c-8d and 10-17, for every contact.

    ``torsional_friction`` > 0 (gamma, in the units of ``shape``) makes the contacts soft
    fingers, each with a torsion tau_i in |tau_i| <= gamma f_i . c_i.
    """
    points = np.array([program.new_variables(3, f"x{i}") for i in range(num_contacts)])
    forces = np.array([program.new_variables(3, f"f{i}") for i in range(num_contacts)])
    axes, cones, normal_forces = [], [], []
    for i in range(num_contacts):
        axis = add_contact_region(program, shape, points[i], f"contact{i}")
        axes.append(axis)
        if cone == "nonlinear":
            add_nonlinear_cone(program, forces[i], axis, mu)
            normal_forces.append(dot(forces[i], axis))
        else:
            cones.append(add_linearized_cone(program, forces[i], axis, mu, n_edges,
                                             f"cone{i}"))
            # e^j . c = 1 / sqrt(1 + mu^2) for every edge: f . c is linear in w.
            normal_forces.append(cones[-1].weights.sum() / np.sqrt(1.0 + mu * mu))
    torsions = None
    if torsional_friction > 0:
        torsions = program.new_variables(num_contacts, "tau")
        # Shrunk like the friction cones, so the torsion is strictly inside its bound.
        gamma = torsional_friction * (1.0 - INTERIOR_MARGIN)
        program.add_inequality_constraint([gamma * fn - tau
                                           for fn, tau in zip(normal_forces, torsions)])
        program.add_inequality_constraint([gamma * fn + tau
                                           for fn, tau in zip(normal_forces, torsions)])
    return GraspVariables(points, forces, np.array(axes, dtype=object), cones, torsions)


def add_force_closure(program, grasp, epsilon):
    """Eq. 8a (G G' >= eps I) and eq. 8b (G f = 0: forces and torques balance)."""
    soft = grasp.torsions is not None
    gram = gram_of_grasp_map(grasp.points, grasp.axes if soft else None)
    program.add_psd_constraint(gram - epsilon * np.eye(6))  # eq. 8a
    program.add_equality_constraint(grasp.forces.sum(axis=0))  # eq. 8b, forces
    torques = [cross(x, f) for x, f in zip(grasp.points, grasp.forces)]
    if soft:
        torques += [tau * np.asarray(c, dtype=object)
                    for tau, c in zip(grasp.torsions, grasp.axes)]
    program.add_equality_constraint(sum(torques))  # eq. 8b, torques


def force_closure_program(shape, num_contacts, mu, cone, n_edges, epsilon,
                          torsional_friction=0.0):
    """Build the BMI of Section 3.1 on ``shape`` (local frame): (program, variables)."""
    program = BilinearProgram()
    grasp = add_grasp_variables(program, shape, num_contacts, mu, cone, n_edges,
                                torsional_friction)
    add_force_closure(program, grasp, epsilon)
    return program, grasp
