"""Independent checks of a grasp: grasp map, friction cones, force closure and the exact Q1.

Nothing here solves an SDP: numpy, qhull (scipy.spatial.ConvexHull) and scipy.optimize
(linprog, nnls) only, so these checks can certify what the BMI layer claims.

Cone axes follow the paper (Fig. 2, eq. 16): c_i is the outward surface normal and f_i lies
in the cone about it. Flipping every force and normal changes neither Gf = 0 nor Q1.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, nnls
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from ..errors import InputError

# Singular values below this fraction of the largest count as zero (ranks of G and wrenches).
RANK_TOLERANCE = 1e-9
# A wrench-hull facet closer to the origin than this fraction of the hull's radius is
# taken to pass through it: qhull's offsets carry round-off of that order.
BOUNDARY_TOLERANCE = 1e-10
# Edges of the inscribed pyramid that stands in for a nonlinear cone when computing Q1.
# qhull in 6-D grows steeply with the vertex count (4 contacts: 5 ms at 8 edges, 350 ms
# at 32); 8 edges keep within 4% of the 32-edge value, always on the low side.
Q1_CONE_EDGES = 8
# qhull's Q1 alone decides force closure when it is above this fraction of the largest
# (weighted) primitive wrench, 1e4 times BOUNDARY_TOLERANCE's round-off; nearer the
# boundary the LP cross-checks it.
LP_CROSS_CHECK_BELOW = 1e-6

_AXES = np.eye(3)


def _array(value, field_name, shape):
    """``value`` as a finite float array of ``shape`` (None matches any length)."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field_name, f"must be an array of numbers, got {value!r}") from None
    wanted = "(" + ", ".join("n" if n is None else str(n) for n in shape) + ")"
    if array.ndim != len(shape) or any(n is not None and n != m
                                       for n, m in zip(shape, array.shape)):
        raise InputError(field_name, f"must have shape {wanted}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(field_name, "must be finite")
    return array


def _friction(mu):
    if isinstance(mu, bool) or not isinstance(mu, (int, float, np.number)) \
            or not (np.isfinite(mu) and mu >= 0):
        raise InputError("mu", f"must be a finite number >= 0, got {mu!r}")
    return float(mu)


def _rank(matrix):
    return int(np.linalg.matrix_rank(matrix, rtol=RANK_TOLERANCE))


def skew(v):
    """Return [v]x of eq. 9, the matrix that maps f to np.cross(v, f)."""
    x, y, z = _array(v, "v", (3,))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def grasp_map(points, torque_origin):
    """G (6 x 3n) of eq. 9, with torques taken about ``torque_origin``."""
    points = _array(points, "points", (None, 3))
    arms = points - _array(torque_origin, "torque_origin", (3,))
    forces = np.tile(np.eye(3), len(points))
    torques = np.hstack([skew(arm) for arm in arms]) if len(arms) else np.zeros((3, 0))
    return np.vstack([forces, torques])


def canonical_cone_edges(mu, n_edges):
    """Return the unit edges e_0^j of the pyramid inscribed in the friction cone about +z.

    e_0^j = (mu cos(2 pi j / n), mu sin(2 pi j / n), 1) / sqrt(1 + mu^2), j = 0..n-1 (the
    fixed edges rotated by eq. 13).
    """
    mu = _friction(mu)
    if isinstance(n_edges, bool) or not isinstance(n_edges, (int, np.integer)) \
            or n_edges < 3:
        raise InputError("n_edges", f"must be an integer >= 3, got {n_edges!r}")
    angles = 2 * np.pi * np.arange(n_edges) / n_edges
    edges = np.column_stack([mu * np.cos(angles), mu * np.sin(angles), np.ones(n_edges)])
    return edges / np.sqrt(1 + mu**2)


def linearized_cone_edges(normal, mu, n_edges, first_tangent=None):
    """Return unit edges e^j = R e_0^j (eq. 13) of the pyramid inscribed about ``normal``.

    R takes +z to the normal (eq. 12b). ``first_tangent`` fixes the rotation about the
    normal: e^0 leans towards it. By default R is the smallest rotation taking +z to the
    normal.
    """
    normal = _array(normal, "normal", (3,))
    if not np.linalg.norm(normal) > 0:
        raise InputError("normal", "must be non-zero")
    normal = normal / np.linalg.norm(normal)
    if first_tangent is None:
        rotation = Rotation.align_vectors([normal], [_AXES[2]])[0]
    else:
        tangent = _array(first_tangent, "first_tangent", (3,))
        if np.linalg.norm(np.cross(normal, tangent)) <= 1e-9 * np.linalg.norm(tangent):
            raise InputError("first_tangent", "must be non-zero and not parallel to the normal")
        # An infinite weight aligns the normal exactly, the tangent as closely as it can.
        rotation = Rotation.align_vectors([normal, tangent], [_AXES[2], _AXES[0]],
                                          weights=[np.inf, 1])[0]
    return rotation.apply(canonical_cone_edges(mu, n_edges))


def primitive_wrenches(points, edges, torque_origin):
    """Rows V_i^j = [e_i^j; (x_i - o) x e_i^j] of eq. 22, contact by contact.

    ``edges`` is a list with one (n_e, 3) array of unit cone edges per contact.
    """
    points = _array(points, "points", (None, 3))
    if len(edges) != len(points):
        raise InputError("edges", f"need one array per contact ({len(points)}), "
                         f"got {len(edges)}")
    origin = _array(torque_origin, "torque_origin", (3,))
    rows = []
    for i, (point, contact_edges) in enumerate(zip(points, edges)):
        contact_edges = _array(contact_edges, f"edges[{i}]", (None, 3))
        rows.append(np.hstack([contact_edges, np.cross(point - origin, contact_edges)]))
    return np.vstack(rows) if rows else np.zeros((0, 6))


@dataclass(frozen=True)
class Q1:
    """The Q1 metric: positive when the origin is strictly inside the wrench hull.

    ``reason`` is empty for a positive value and says why otherwise (value <= 0).
    """

    value: float
    reason: str = ""


def _weight_root(weight):
    """Q_w^(1/2) of a symmetric positive definite 6x6 weight (identity when None)."""
    if weight is None:
        return np.eye(6)
    weight = _array(weight, "wrench_weights", (6, 6))
    if not np.allclose(weight, weight.T, rtol=0, atol=1e-9 * np.abs(weight).max()):
        raise InputError("wrench_weights", "must be symmetric")
    eigenvalues, eigenvectors = np.linalg.eigh((weight + weight.T) / 2)
    if not eigenvalues[0] > 1e-12 * eigenvalues[-1]:
        raise InputError("wrench_weights",
                         f"must be positive definite, smallest eigenvalue {eigenvalues[0]:.3g}")
    return eigenvectors @ np.diag(np.sqrt(eigenvalues)) @ eigenvectors.T


def exact_q1(wrenches, weight=None):
    """Exact Q1 of the hull of ``wrenches`` (m, 6) for the ball w' Q_w w <= r^2 (Appendix).

    With v = Q_w^(1/2) w the ball is the round ball |v| <= r and the hull maps linearly, so
    Q1 is the distance from the origin to the nearest facet a . v <= b (unit a) of
    conv(Q_w^(1/2) w_k): min b. Mapped back, that facet is (Q_w^(1/2) a) . w <= b and
    b = b / sqrt(a' Q_w^(1/2) Q_w^-1 Q_w^(1/2) a), the Appendix's b_i / sqrt(a_i' Q_w^-1 a_i).
    qhull reports a . v + c <= 0 inside, so b = -c. ``weight`` is Q_w (default identity).
    Never raises for a hull that misses the origin: returns a value <= 0 and the reason.
    """
    wrenches = _array(wrenches, "wrenches", (None, 6))
    if len(wrenches) == 0:
        raise InputError("wrenches", "need at least one wrench")
    # Q_w^(1/2) is symmetric, so the rows of w @ root are the transformed wrenches.
    transformed = wrenches @ _weight_root(weight)
    rank = _rank(transformed)
    if rank < 6:
        return Q1(0.0, f"wrenches span only rank {rank}")
    flat = _rank(transformed[1:] - transformed[0])
    if flat < 6:
        return Q1(0.0, f"origin outside the wrench hull (the hull is flat, dimension {flat})")
    try:
        hull = ConvexHull(transformed)
    except QhullError as error:
        return Q1(0.0, f"qhull failed on a nearly flat wrench hull: {str(error).strip()[:80]}")
    value = float(np.min(-hull.equations[:, -1]))
    boundary = BOUNDARY_TOLERANCE * np.linalg.norm(transformed, axis=1).max()
    if value > boundary:
        return Q1(value)
    if value >= -boundary:
        return Q1(0.0, "origin on the boundary of the wrench hull")
    return Q1(value, "origin outside the wrench hull")


def force_closure_lp(wrenches):
    """Margin max s s.t. sum_k lam_k w_k = 0, sum_k lam_k = 1, lam_k >= s (scipy HiGHS).

    A qhull-free test: the origin is strictly inside conv(w) iff the margin is > 0 (a
    convex combination with every weight positive) and the wrenches have rank 6. -inf
    when the LP is infeasible (the origin is not even in the affine hull) or HiGHS fails.
    """
    wrenches = _array(wrenches, "wrenches", (None, 6))
    count = len(wrenches)
    if count == 0:
        raise InputError("wrenches", "need at least one wrench")
    # Variables (lam_1..lam_m, s); maximise s.
    cost = np.zeros(count + 1)
    cost[-1] = -1.0
    equalities = np.vstack([np.hstack([wrenches.T, np.zeros((6, 1))]),
                            np.hstack([np.ones(count), 0.0])])
    bounds_on_s = np.hstack([-np.eye(count), np.ones((count, 1))])  # s - lam_k <= 0
    result = linprog(cost, A_ub=bounds_on_s, b_ub=np.zeros(count), A_eq=equalities,
                     b_eq=np.hstack([np.zeros(6), 1.0]), bounds=(None, None), method="highs")
    return float(-result.fun) if result.status == 0 else -np.inf


@dataclass(frozen=True)
class ForceClosureCheck:
    """Outcome of verify_force_closure; ``reasons`` is empty exactly when ``ok``.

    ``rank`` is that of G, ``equilibrium_residual`` is |G f| / sum |f_i|,
    ``worst_cone_violation`` the largest per-contact violation (negative: strictly inside),
    ``q1`` / ``q1_reason`` come from exact_q1 and ``lp_margin`` from force_closure_lp, both
    on the primitive wrenches of eq. 22; ``lp_margin`` is None when Q1 alone decided.
    """

    ok: bool
    reasons: list
    rank: int
    equilibrium_residual: float
    worst_cone_violation: float
    q1: float
    q1_reason: str
    lp_margin: float


def _nonlinear_cone_violations(forces, axes, mu):
    """(|f_i| / sqrt(1 + mu^2) - f_i . c_i) / |f_i|: negative iff eq. 11a holds strictly.

    A zero force sits at the apex, on the cone's boundary: violation 0.
    """
    lengths = np.linalg.norm(forces, axis=1)
    slack = lengths / np.sqrt(1 + mu**2) - np.sum(forces * axes, axis=1)
    return np.divide(slack, lengths, out=np.zeros_like(slack), where=lengths > 0)


def _linearized_cone_violation(force, edges, tol):
    """How far f is from being a combination of the edges with every weight positive (eq. 14).

    Positive: the NNLS residual |E w - f| / |f| of the best nonnegative combination (f is
    outside the cone). Otherwise minus the largest t such that f / |f| = sum_j w_j e^j with
    every w_j >= t: negative iff f is in the cone's relative interior.
    """
    length = np.linalg.norm(force)
    if length == 0:
        return 0.0
    direction = force / length
    residual = nnls(edges.T, direction)[1]
    if residual > tol:
        return float(residual)
    count = len(edges)
    cost = np.zeros(count + 1)
    cost[-1] = -1.0
    result = linprog(cost, A_ub=np.hstack([-np.eye(count), np.ones((count, 1))]),
                     b_ub=np.zeros(count), A_eq=np.hstack([edges.T, np.zeros((3, 1))]),
                     b_eq=direction, bounds=[(None, None)] * count + [(None, 1.0)],
                     method="highs")
    return float(result.fun) if result.status == 0 else float(residual)


def verify_force_closure(points, normals, forces, mu, torque_origin, edges=None, tol=1e-6,
                         weight=None):
    """Check a grasp's claim of force closure (eq. 8) without any SDP.

    ``points``, ``normals`` (outward cone axes c_i) and ``forces`` are (n, 3). With
    ``edges`` (one (n_e, 3) array per contact) the cones are linearized (eq. 13-14) and Q1
    is exact for them; without, the cones are nonlinear (eq. 11a) and Q1 is computed from
    a Q1_CONE_EDGES-edge pyramid inscribed in each cone, so it is a lower bound of the
    nonlinear-cone Q1. ``weight`` is Q_w for Q1. ok requires G of rank 6 (eq. 8a),
    |G f| / sum |f_i| <= tol (eq. 8b), every force strictly inside its cone (violation
    < -tol, eq. 8c), unit normals, and the origin strictly inside the primitive wrench
    hull. The hull's facets (qhull's H-representation) give that and the exact Q1
    together: Q1 > 0 is the origin strictly inside a full-dimensional hull. Only when
    Q1 is within LP_CROSS_CHECK_BELOW of the largest wrench, where qhull's round-off
    could matter, must the LP agree too (margin > tol, which with rank 6 alone proves
    force closure).
    """
    points = _array(points, "points", (None, 3))
    count = len(points)
    if count == 0:
        raise InputError("points", "need at least one contact")
    normals = _array(normals, "normals", (count, 3))
    forces = _array(forces, "forces", (count, 3))
    mu = _friction(mu)
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.number)) or not tol > 0:
        raise InputError("tol", f"must be a positive number, got {tol!r}")
    lengths = np.linalg.norm(normals, axis=1)
    if np.any(lengths == 0):
        raise InputError("normals", f"row {int(np.argmin(lengths))} is zero")
    axes = normals / lengths[:, None]
    reasons = [f"normal {i} is not unit length (|c| = {lengths[i]:.6g})"
               for i in np.flatnonzero(np.abs(lengths - 1) > tol)]

    grasp = grasp_map(points, torque_origin)
    rank = _rank(grasp)
    if rank < 6:
        reasons.append(f"grasp map G has rank {rank} < 6 (eq. 8a)")
    total = np.linalg.norm(forces, axis=1).sum()
    residual = float(np.linalg.norm(grasp @ forces.ravel()) / total) if total > 0 else np.inf
    if not residual <= tol:
        reasons.append(f"equilibrium residual |G f| / sum |f_i| = {residual:.3g} > {tol:g}"
                       " (eq. 8b)")

    if edges is None:
        violations = _nonlinear_cone_violations(forces, axes, mu)
        edges = [linearized_cone_edges(axis, mu, Q1_CONE_EDGES) for axis in axes]
    else:
        if len(edges) != count:
            raise InputError("edges", f"need one array per contact ({count}), got {len(edges)}")
        edges = [_array(e, f"edges[{i}]", (None, 3)) for i, e in enumerate(edges)]
        violations = [_linearized_cone_violation(f, e, tol) for f, e in zip(forces, edges)]
    reasons += [f"force {i} is not strictly inside its friction cone (violation {v:.3g})"
                for i, v in enumerate(violations) if not v < -tol]

    wrenches = primitive_wrenches(points, edges, torque_origin)
    q1 = exact_q1(wrenches, weight)
    if q1.value <= 0:
        reasons.append(f"Q1 = {q1.value:.3g}: {q1.reason}")
    scale = np.linalg.norm(wrenches @ _weight_root(weight), axis=1).max()
    margin = None
    if not q1.value > LP_CROSS_CHECK_BELOW * scale:
        margin = force_closure_lp(wrenches)
        if not margin > tol:
            reasons.append(f"LP margin {margin:.3g} <= {tol:g}: the origin is not strictly "
                           "inside the primitive wrench hull")
        # The LP's margin proves strict interiority only together with full rank.
        if (q1.value > 0) != (margin > tol and _rank(wrenches) == 6):
            reasons.append("qhull (Q1) and the LP disagree about force closure")
    return ForceClosureCheck(ok=not reasons, reasons=reasons, rank=rank,
                             equilibrium_residual=residual,
                             worst_cone_violation=float(np.max(violations)), q1=q1.value,
                             q1_reason=q1.reason, lp_margin=margin)
