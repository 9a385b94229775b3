"""Force closure as a BMI (eq. 8a-8d) over contact points, forces and friction cones."""

from dataclasses import dataclass

import numpy as np

from ..bmi import BilinearProgram, cross, dot
from .contact_regions import add_contact_region
from .friction import add_linearized_cone, add_nonlinear_cone


@dataclass
class GraspVariables:
    """The decision variables (or expressions) of one grasp, per contact."""

    points: np.ndarray  # x_i, (n, 3)
    forces: np.ndarray  # f_i, (n, 3)
    axes: np.ndarray  # c_i, (n, 3)
    cones: list  # LinearizedCone per contact, or empty for nonlinear cones


def skew(v):
    """[v]x of eq. 9, for numbers or polynomials."""
    zero = 0.0 * v[0]
    return np.array([[zero, -v[2], v[1]], [v[2], zero, -v[0]], [-v[1], v[0], zero]],
                    dtype=object)


def gram_of_grasp_map(points):
    """G G' of eq. 9 in closed form: [[n I, -S], [S, sum |x|^2 I - x x']], S = sum [x]x."""
    n = len(points)
    S = sum(skew(x) for x in points)
    lower_right = sum(dot(x, x) * np.eye(3) - np.outer(x, x) for x in points)
    top = np.hstack([n * np.eye(3), -S])
    return np.vstack([top, np.hstack([S, lower_right])]).astype(object)


def add_grasp_variables(program, shape, num_contacts, mu, cone, n_edges):
    """x_i on S_i, f_i in FC_i: eq. 8c-8d and 10-17, for every contact."""
    points = np.array([program.new_variables(3, f"x{i}") for i in range(num_contacts)])
    forces = np.array([program.new_variables(3, f"f{i}") for i in range(num_contacts)])
    axes, cones = [], []
    for i in range(num_contacts):
        axis = add_contact_region(program, shape, points[i], f"contact{i}")
        axes.append(axis)
        if cone == "nonlinear":
            add_nonlinear_cone(program, forces[i], axis, mu)
        else:
            cones.append(add_linearized_cone(program, forces[i], axis, mu, n_edges,
                                             f"cone{i}"))
    return GraspVariables(points, forces, np.array(axes, dtype=object), cones)


def add_force_closure(program, grasp, epsilon):
    """Eq. 8a (G G' >= eps I) and eq. 8b (G f = 0: forces and torques balance)."""
    gram = gram_of_grasp_map(grasp.points)
    program.add_psd_constraint(gram - epsilon * np.eye(6))
    program.add_equality_constraint(grasp.forces.sum(axis=0))
    torques = [cross(x, f) for x, f in zip(grasp.points, grasp.forces)]
    program.add_equality_constraint(sum(torques))


def force_closure_program(shape, num_contacts, mu, cone, n_edges, epsilon):
    """Build the BMI of Section 3.1 on ``shape`` (local frame): (program, variables)."""
    program = BilinearProgram()
    grasp = add_grasp_variables(program, shape, num_contacts, mu, cone, n_edges)
    add_force_closure(program, grasp, epsilon)
    return program, grasp
