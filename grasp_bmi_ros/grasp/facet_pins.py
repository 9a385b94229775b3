"""Contacts pinned to chosen facets of a faceted shape: linear rows (eq. 15-17 decided).

Eq. 15-17 let every contact pick its facet inside the BMI, and with a robot that choice
is what Algorithm 1 does not settle (the IRB140 hand on a 5 x 12 x 5 cm box: rank gap
11.6 after 100 SDPs). With the facet k_i of each contact chosen outside
(``planner.robot_facets``), contact i lies on facet k_i's admissible polygon,
n_k . x_i = d_k and inside its edges, and its cone axis is c_i = n_k: all linear. With
|c_i|^2 = 1 (eq. 10) kept, the relaxation's block of c_i is then exactly c_i c_i', so the
bilinear rows c_i . (x_i - v) >= 0 of eq. 16 hold exactly too.
"""

import numpy as np

from ..bmi import BilinearProgram, dot
from .sos import add_grasp_geometry

# How far (radians, about) an optimised contact's cone axis may tilt off its facet's
# normal (pinned_grasp_program); the grasp reported has the facet's normal itself.
AXIS_SLACK = 1e-5


def on_facet_rows(facet, x):
    """(plane row == 0, a row >= 0 per edge): x on the facet's shrunk polygon.

    Returned, not added: ``pin_to_facets`` puts the plane row in one block with its
    c_i = n_k rows, and each program keeps the row order it has always been solved with.
    """
    corners = facet.shrunk_polygon
    sides = np.roll(corners, -1, axis=0) - corners
    # Counter-clockwise about the outward normal: n x side points into the polygon.
    inward = np.cross(facet.normal, sides)
    return (dot(facet.normal, x) - facet.offset,
            [dot(a, x) - float(a @ c) for a, c in zip(inward, corners)])


def pin_to_facets(program, points, axes, shape, facets):
    """Keep contact i on ``shape.facets[facets[i]]``'s admissible polygon, c_i its normal."""
    for x, c, k in zip(points, axes, facets):
        facet = shape.facets[k]
        plane, inside = on_facet_rows(facet, x)
        program.add_equality_constraint([c[j] - facet.normal[j] for j in range(3)] + [plane])
        program.add_inequality_constraint(inside)


def pinned_grasp_program(shape, facets, mu, n_edges):
    """``sos.grasp_program`` with contact i on facet ``facets[i]``: linear rows only.

    Eq. 15-17 are left out: on one facet they are implied, and at a contact on a facet
    they are degenerate (c_i at a vertex of the normals' hull, several of eq. 16's rows
    active). Nor is c_i the constant n_k: a planned posture meets its contacts' normals
    to the plan's accuracy only (the IRB140 hand on the box: 4e-7), and its first-order
    expansion cannot remove that residual with c_i fixed (or held by eq. 15-17): an
    infeasible SDP at every trust radius. So c_i is a unit vector (eq. 10) within
    AXIS_SLACK of n_k (a second-order cone, exact under linearisation), well inside the
    forward-kinematics check's 1e-4.
    """
    def on_facet(program, i, x):
        facet = shape.facets[facets[i]]
        plane, inside = on_facet_rows(facet, x)
        program.add_equality_constraint([plane])
        program.add_inequality_constraint(inside)
        axis = program.new_variables(3, f"contact{i}.c")
        program.add_equality_constraint([dot(axis, axis) - 1.0])  # eq. 10
        program.add_lorentz_cone_constraint([AXIS_SLACK, *(axis - facet.normal)])
        return axis

    program = BilinearProgram()
    return program, add_grasp_geometry(program, shape, len(facets), mu, n_edges, on_facet)
