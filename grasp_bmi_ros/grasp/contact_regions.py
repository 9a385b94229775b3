"""Contact regions x_i in S_i and outward unit normals c_i as BMI constraints (eq. 8d).

Every shape is in its own local frame (moved to its centre and scaled to unit size by
the planner; the primitives' regions are written about ``shape.center`` all the same).
``contact_point`` makes the variables of a contact point, ``add_contact_region``
constrains the contact point ``x`` and returns the cone axis c_i: an expression linear
in x where the surface allows it (sphere, cylinder), otherwise new variables tied to x
by bilinear equations. ``add_contact_direction`` returns, where that takes fewer variables,
only a positive multiple of the normal (an ellipsoid's gradient, linear in x), for
friction cones written homogeneously in it (``friction.add_nonlinear_cone``).
"""

import numpy as np
from scipy.spatial import ConvexHull

from ..bmi import cross, dot
from .geometry import Cylinder, Ellipsoid, Polyhedron, Sphere
from .surface_facets import FacetedSurface


def add_contact_region(program, shape, x, name):
    """Constrain x to the shape's admissible region; return the outward unit normal."""
    for kind, builder in _BUILDERS:
        if isinstance(shape, kind):
            return builder(program, shape, x, name)
    raise TypeError(f"no contact region for {type(shape).__name__}")


def add_contact_direction(program, shape, x, name):
    """Constrain x to the region; return (m, floor): an outward normal direction at x.

    ``floor`` None: m is ``add_contact_region``'s unit normal. Otherwise m is a positive
    multiple of the normal with no variables of its own (an ellipsoid's gradient, linear
    in x), and ``floor`` the normalisation of the normal force m.f >= floor that goes
    with it (``friction.add_nonlinear_cone``).
    """
    if isinstance(shape, Ellipsoid):
        return _ellipsoid_direction(program, shape, x)
    return add_contact_region(program, shape, x, name), None


def contact_point(program, shape, name):
    """Return new variables for a contact point x, or x linear in new variables.

    On an ellipsoid x = o + A u, A = diag(semi-axes), u new. The relaxation is the same
    either way (a linear change of variables), but the trace heuristic of Algorithm 1 is
    not: over x it barely sees the short axes, and on a 1:25 ellipsoid its points stay
    spread along the long one (60 iterations, 3 of 3 seeds not converged); over u every
    direction counts alike and it converges in 5-12 SDPs (1:50: 3-15).
    On a cylinder, for the same reason, x = o + (r v_0, r v_1, z), (v_0, v_1) on the unit
    circle: measured on the peers' can (16 seeds, warm), 6 interior-point iterations per
    SDP instead of 9, and no polish left to the QPs (36 QPs before).
    """
    if isinstance(shape, Ellipsoid):
        u = program.new_variables(3, f"{name}.u")
        return np.asarray(shape.center) + np.asarray(shape.semi_axes) * u
    if isinstance(shape, Cylinder):
        v = program.new_variables(3, f"{name}.v")
        return np.asarray(shape.center) + np.array([shape.radius, shape.radius, 1.0]) * v
    return program.new_variables(3, name)


def _sphere(program, shape, x, name):
    # On |x - o| = r the outward unit normal is (x - o) / r: linear, no new variables.
    arm = x - np.asarray(shape.center)
    program.add_equality_constraint([dot(arm, arm) - shape.radius**2])
    return arm / shape.radius


def _cylinder(program, shape, x, name):
    # Lateral surface about the local z axis; the normal is radial, again linear in x.
    # The circle's row is |radial|^2 = 1, not x_0^2 + x_1^2 = r^2: the same row scaled by
    # 1 / r^2 (r ~ 0.3 on a can in its unit frame).
    r, half = shape.radius, 0.5 * shape.height
    x = x - np.asarray(shape.center)
    radial = x[:2] / r
    program.add_equality_constraint([dot(radial, radial) - 1.0])
    program.add_inequality_constraint([half - x[2], half + x[2]])
    return np.array([radial[0], radial[1], 0.0 * x[2]], dtype=object)


def _ellipsoid(program, shape, x, name):
    # The normal is parallel to the gradient D x of x'Dx = 1, D = diag(1/a^2).
    axis = program.new_variables(3, f"{name}.c")
    x = x - np.asarray(shape.center)
    gradient = x / np.asarray(shape.semi_axes, dtype=float) ** 2
    program.add_equality_constraint([dot(x, gradient) - 1.0])
    program.add_equality_constraint([dot(axis, axis) - 1.0])  # eq. 10
    program.add_equality_constraint(cross(axis, gradient))
    # Valid and redundant: with x = a * u, |u| = 1, |D x| = |u / a| lies in
    # [1/a_max, 1/a_min], and c.D x = |D x|, c.x = 1/|D x|. These bounds cut the SDP calls
    # about 10x (median 30 -> 3 for 4 contacts, nonlinear cones).
    # The first also picks the outward normal of the two the equalities allow (c = +D x
    # / |D x|); the other three are implied by it and the equalities, and touch the
    # surface only at the poles (|D x| = 1/a_min or 1/a_max), where a polish's Newton
    # step that made them bind would be singular.
    a = np.asarray(shape.semi_axes, dtype=float)
    along_gradient, along_x = dot(axis, gradient), dot(axis, x)
    program.add_inequality_constraint([along_gradient - 1 / a.max()])
    program.add_inequality_constraint([1 / a.min() - along_gradient, along_x - a.min(),
                                       a.max() - along_x], implied=True)
    return axis


def _ellipsoid_direction(program, shape, x):
    """Constrain x'Dx = 1; return m = a_min D x (the gradient's direction) and its floor.

    |m| lies in [lo, 1], lo = a_min / a_max, and the floor is (lo + |m|^2) / (1 + lo).
    It is valid: positive (no zero force) and at most |m| on [lo, 1], so any grasp whose
    forces, all scaled by one factor (eq. 8b is homogeneous in them), have f_n >= 1
    meets m.f >= floor. Why this one: it asks f_n = m.f / |m| >= (lo / |m| + |m|) /
    (1 + lo), which is 1 at both ends of [lo, 1] and at least 2 sqrt(lo) / (1 + lo)
    between, so it hardly prefers a part of the surface. A constant floor does: with
    m.f >= 1 (f_n >= 1 / |m|) the trace heuristic put every contact's second moment on
    the short axis's poles (eigenvalues 0, 0.002, 0.997), and the draws about it were
    colinear grasps the polish seldom repaired (21 QPs in 16 warm plans of the peers'
    ellipsoid; with this floor 0.19, 0.35, 0.46 and no QP).
    """
    a = np.asarray(shape.semi_axes, dtype=float)
    x = x - np.asarray(shape.center)
    program.add_equality_constraint([dot(x, x / a**2) - 1.0])  # eq. 8d
    direction = x * (a.min() / a**2)
    lo = a.min() / a.max()
    return direction, (lo + dot(direction, direction)) / (1.0 + lo)


def _polyhedron(program, shape, x, name):
    """Eq. 15-17: a supporting plane c.y + d = 0 through x; the facet is not chosen.

    Eq. 15 fixes d = -c.x, which is substituted: eq. 16 reads c.(x - v) >= 0. The
    relaxation is the same either way (d's lifted value was -X_cx), one variable fewer.
    """
    axis = program.new_variables(3, f"{name}.c")
    program.add_equality_constraint([dot(axis, axis) - 1.0])  # eq. 10
    program.add_inequality_constraint([dot(axis, x - v) for v in shape.vertices])  # eq. 15-16
    A_s, b_s = shape.shrunk_halfspaces
    program.add_inequality_constraint([b - dot(a, x) for a, b in zip(A_s, b_s)])  # eq. 17
    # Valid and redundant: c is one of the facet normals, so it lies in their convex hull.
    # Without it the relaxation lets |c| < 1 mix facets, and Algorithm 1 needs many times
    # more SDP calls (a random 30-facet polyhedron: 40% solved in 60 iterations -> 100%).
    # A mesh may have fewer than 4 admissible facets whose normals span 3-D affinely.
    equalities, inequalities = _hull_rows(np.array([facet.normal for facet in shape.facets]))
    if equalities:
        program.add_equality_constraint([dot(a, axis) - b for a, b in equalities])
    if inequalities:
        program.add_inequality_constraint([b - dot(a, axis) for a, b in inequalities])
    return axis


def _hull_rows(points):
    """Rows (a, b) with a.y = b (affine span) and a.y <= b (hull within it) for conv(points)."""
    mean = points.mean(axis=0)
    _, spread, axes = np.linalg.svd(points - mean)
    if np.all(spread > 1e-9 * spread[0]):  # full-dimensional: qhull's own rows
        return [], [(e[:3], -e[3]) for e in ConvexHull(points).equations]
    rank = int(np.sum(spread > 1e-9 * max(spread[0], 1e-12)))
    equalities = [(a, a @ mean) for a in axes[rank:]]
    if rank == 0:
        return equalities, []
    flat = (points - mean) @ axes[:rank].T
    if rank == 1:
        span = axes[0]
        return equalities, [(span, flat.max() + span @ mean), (-span, -flat.min() - span @ mean)]
    edges = ConvexHull(flat).equations
    rows = edges[:, :-1] @ axes[:rank]
    return equalities, [(a, -e[-1] + a @ mean) for a, e in zip(rows, edges)]


_BUILDERS = (
    (Sphere, _sphere),
    (Cylinder, _cylinder),
    (Ellipsoid, _ellipsoid),
    (Polyhedron, _polyhedron),
    (FacetedSurface, _polyhedron),  # meshes and point clouds: admissible facets only
)
