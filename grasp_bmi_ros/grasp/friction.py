"""Friction cones as BMI constraints (Section 3.1.1).

Both cones are normalised so that f_i . c_i >= 1: Gf = 0 is homogeneous in f, so any
grasp whose forces are strictly inside their cones can be scaled to satisfy it, and it
keeps f = 0 (which satisfies Gf = 0 trivially) out of the feasible set.
"""

from dataclasses import dataclass

import numpy as np

from ..bmi import cross, dot
from .quality import canonical_cone_edges
from .quaternion import rotation_matrix

# int(FC) of eq. 8c is open; the SDP needs a closed set strictly inside it.
INTERIOR_MARGIN = 0.01


@dataclass
class LinearizedCone:
    """Decision variables of one linearised cone (eq. 12-14)."""

    quaternion: np.ndarray  # z_i, 4 entries
    weights: np.ndarray  # w_i^j, n_e entries
    edges: np.ndarray  # e_i^j, (n_e, 3)


def add_nonlinear_cone(program, force, axis, mu, margin=INTERIOR_MARGIN, floor=None):
    """Eq. 11a: sqrt(mu^2 + 1) f.c >= |f| (a Lorentz cone, bilinear through f.c).

    The cone is shrunk by ``margin`` in its friction coefficient so that a solution
    on its boundary is still strictly inside the real cone (margin 0: the real cone, for
    proofs that cover every cone inside it). |c| = 1 (eq. 10) is the
    contact region's business: some regions make c linear in x.
    With a ``floor`` (``contact_regions.add_contact_direction``), ``axis`` is any
    positive multiple m of the normal and the cone is written homogeneously in it,
    mu m.f >= |m x f| (|m x f| = |m| |f_t|, m.f = |m| f_n: the same cone), normalised by
    m.f >= floor instead of f.c >= 1.
    """
    mu_inner = mu * (1.0 - margin)
    normal_force = dot(force, axis)
    if floor is None:
        program.add_lorentz_cone_constraint([np.sqrt(1.0 + mu_inner**2) * normal_force,
                                             *force])
        floor = 1.0
    else:
        program.add_lorentz_cone_constraint([mu_inner * normal_force,
                                             *cross(axis, force)])  # eq. 11a
    program.add_inequality_constraint([normal_force - floor])


def add_rotated_edges(program, quaternion, axis, mu, n_edges, name):
    """Eq. 12a-13: new edges e^j = R(z) e_0^j of the pyramid turned by the unit quaternion z.

    Returns the (n_e, 3) edge variables. The axis is R(z)'s third column (eq. 12b, c_0 = z).
    """
    edges = program.new_variables(3 * n_edges, f"{name}.e").reshape(n_edges, 3)
    rotation = rotation_matrix(quaternion)
    program.add_equality_constraint([dot(quaternion, quaternion) - 1.0])  # eq. 12a
    program.add_equality_constraint(axis - rotation[:, 2])  # eq. 12b, c_0 = z
    base = canonical_cone_edges(mu, n_edges)
    for j in range(n_edges):
        program.add_equality_constraint(edges[j] - rotation @ base[j])  # eq. 13
    # Valid redundant rows |e^j|^2 = |e_0^j|^2 (a rotation keeps lengths): they tighten
    # the relaxation of the edge block a great deal. Only the lengths: the products
    # e^j . e^k of different edges are not kept. |e_0^j|^2 is 1 - 1 ulp here, and the
    # rows must agree with eq. 13 to the last bit: with 1.0 the linearized can's warm
    # plans (config/robot_cylinder_linearized.yaml, seeds 1-3) stopped converging.
    program.add_equality_constraint([dot(e, e) - b @ b for e, b in zip(edges, base)])
    return edges


def add_linearized_cone(program, force, axis, mu, n_edges, name):
    """Eq. 12a-14: edges R(z) e_0^j of a cone rotated by a free unit quaternion z.

    f = sum_j w_j e^j with w_j >= w_min > 0 keeps f strictly inside (eq. 14); since
    e^j . c = e_0^j . c_0 = 1/sqrt(1 + mu^2), f . c >= 1 is linear in w.
    """
    quaternion = program.new_variables(4, f"{name}.z")
    weights = program.new_variables(n_edges, f"{name}.w")
    edges = add_rotated_edges(program, quaternion, axis, mu, n_edges, name)
    program.add_equality_constraint(force - sum(weights[j] * edges[j] for j in range(n_edges)))
    w_min = INTERIOR_MARGIN / n_edges
    program.add_inequality_constraint(weights - w_min)
    program.add_inequality_constraint([weights.sum() / np.sqrt(1.0 + mu * mu) - 1.0])
    return LinearizedCone(quaternion, weights, edges)
