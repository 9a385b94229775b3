"""Independent checks of a grasp: grasp map, friction cones, force closure and the exact Q1.

Nothing here solves an SDP: numpy, qhull (scipy.spatial's, ``_Hull``) and scipy.optimize
(linprog, nnls) only, so these checks can certify what the BMI layer claims.

Cone axes follow the paper (Fig. 2, eq. 16): c_i is the outward surface normal and f_i lies
in the cone about it. Flipping every force and normal changes neither Gf = 0 nor Q1.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import QhullError
from scipy.spatial._qhull import _Qhull
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .geometry import finite_array

# Singular values below this fraction of the largest count as zero (ranks of G and wrenches).
RANK_TOLERANCE = 1e-9
# A wrench-hull facet closer to the origin than this fraction of the hull's radius is
# taken to pass through it: qhull's offsets carry round-off of that order.
BOUNDARY_TOLERANCE = 1e-10
# Edges of the pyramids inscribed in each nonlinear cone that start the cutting-plane loop
# of ``_nonlinear_bounds`` (fixed in the object's frame, ``object_tangents``). Few: qhull
# in 6-D grows steeply with the vertex count (4 contacts: 0.2 ms at 4 edges, 1.3 ms at
# 8), and the loop adds rim points only where the hull is nearest the origin.
Q1_CONE_EDGES = 4
# The loop stops once q1_upper <= q1 (1 + Q1_BRACKET), or after Q1_CUTS rounds of cuts
# (the bracket is then reported as wide as it is). On 80 planned grasps (bench_peers'
# sphere, ellipsoid, cylinder, cube and mesh with nonlinear cones, 16 seeds each): the
# bracket 0.9% wide at the median and 1.5% at most (8 rounds left one at 4.2%), in 4-5
# rounds; the upper bound 0.4% above the best of 30 Newton and Nelder-Mead searches at
# the median, the lower bound 0.4% below it. The Newton and Nelder-Mead searches this
# loop replaced: 1.7% and 190% (median and widest bracket), 2.3x its time.
Q1_BRACKET = 0.015
Q1_CUTS = 12
# Facets cut per round: the nearest ones, each by the rim points where the disks'
# support in its normal is attained, those beyond the facet by Q1_CUT_SHARE of the
# support's excess over its offset at least. qhull's add_points costs ~0.1 ms a call
# and ~0.1 ms a point on these hulls: two facets a round and the larger share took the
# least time for the same brackets (one facet: more rounds; all rim points: more points).
Q1_CUT_FACETS = 2
Q1_CUT_SHARE = 0.5
# Each round also bounds Q1 above by the supports at the bisectors of every pair of the
# Q1_BISECTED facet normals of least support (6 more directions, one evaluation): the
# minimiser of the disks' support lies between them. On bench_peers' 80 nonlinear plans
# it closed the bracket a round sooner at the median on the sphere, ellipsoid and
# cylinder (4, 3.5, 5 rounds; 5, 4, 6 without) and every cylinder plan in 12 rounds.
Q1_BISECTED = 4
# qhull's Q1 alone decides force closure when it is above this fraction of the largest
# (weighted) primitive wrench, 1e4 times BOUNDARY_TOLERANCE's round-off; nearer the
# boundary the LP cross-checks it.
LP_CROSS_CHECK_BELOW = 1e-6
# The nonlinear cones' inscribed wrenches are pulled this fraction (at most) of the way
# to their centroid before qhull: each contact's lie on one plane, and without the pull
# qhull spends 2/3 of its time merging those coplanar facets (4 contacts x 8 edges:
# 4.3 vs 1.4 ms). Pulled points lie inside the pyramids' hull, so its Q1 is still a lower
# bound, below the unpulled one by about this fraction.
INSCRIBED_PULL = 1e-7

_AXES = np.eye(3)
_IDENTITY = np.eye(6)
_IDENTITY.flags.writeable = False
_WEIGHT_ROOTS = {}
_PAIRS = {}  # count -> its index pairs (``_cone_margins``, ``_bisector_support``)
# (a x b)_i = eps_ijl a_j b_l.
_LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _l in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _l], _LEVI_CIVITA[_i, _l, _j] = 1.0, -1.0


def _friction(mu):
    if isinstance(mu, bool) or not isinstance(mu, (int, float, np.number)) \
            or not (np.isfinite(mu) and mu >= 0):
        raise InputError("mu", f"must be a finite number >= 0, got {mu!r}")
    return float(mu)


def _torsional_friction(gamma):
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.number)) \
            or not (np.isfinite(gamma) and gamma >= 0):
        raise InputError("torsional_friction", f"must be a finite number >= 0, got {gamma!r}")
    return float(gamma)


def _rank(matrix):
    return int(np.linalg.matrix_rank(matrix, rtol=RANK_TOLERANCE))


def skew(v):
    """Return [v]x of eq. 9, the matrix that maps f to np.cross(v, f)."""
    x, y, z = finite_array(v, "v", (3,))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def grasp_map(points, torque_origin):
    """G (6 x 3n) of eq. 9, with torques taken about ``torque_origin``."""
    points = finite_array(points, "points", (None, 3))
    arms = points - finite_array(torque_origin, "torque_origin", (3,))
    # [arm]x of every contact side by side: (eps_jkl arm_k)_jl, contact by contact.
    torques = np.einsum("jkl,nk->jnl", _LEVI_CIVITA, arms).reshape(3, -1)
    return np.vstack([np.tile(np.eye(3), len(points)), torques])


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
    normal = finite_array(normal, "normal", (3,))
    if not np.linalg.norm(normal) > 0:
        raise InputError("normal", "must be non-zero")
    normal = normal / np.linalg.norm(normal)
    if first_tangent is None:
        rotation = Rotation.align_vectors([normal], [_AXES[2]])[0]
    else:
        tangent = finite_array(first_tangent, "first_tangent", (3,))
        # |t - (t . n) n| = |n x t|: the tangent's part across the unit normal.
        across = tangent - (tangent @ normal) * normal
        length = np.sqrt(across @ across)
        if length <= 1e-9 * np.sqrt(tangent @ tangent):
            raise InputError("first_tangent", "must be non-zero and not parallel to the normal")
        # R e_z = normal and R e_x = across / |across|: the rotation that aligns the normal
        # exactly and the tangent as closely as it can (Rotation.align_vectors with an
        # infinite weight, in closed form: 20x faster; np.cross alone costs 3x this).
        (a, b, c), (x, y, z) = normal, across / length
        return canonical_cone_edges(mu, n_edges) @ np.array(
            [[x, y, z], [b * z - c * y, c * x - a * z, a * y - b * x], [a, b, c]])
    return rotation.apply(canonical_cone_edges(mu, n_edges))


def cross_rows(a, b):
    """np.cross over the last axis of (..., 3) arrays, without its ~10 us of axis handling."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _pyramids(axes, tangents, mu, n_edges):
    """``linearized_cone_edges`` about every unit axis at once: (n, n_edges, 3).

    e^0 of each leans towards its contact's tangent (not parallel to the axis).
    """
    across = tangents - np.sum(tangents * axes, axis=1, keepdims=True) * axes
    across /= np.sqrt(np.sum(across * across, axis=1, keepdims=True))
    # Rows R e_x, R e_y, R e_z of each contact's rotation (``linearized_cone_edges``).
    frames = np.stack([across, cross_rows(axes, across), axes], axis=1)
    return canonical_cone_edges(mu, n_edges) @ frames


def disk_support(points, normals, mu, torque_origin, directions):
    """Supports max d . w over the wrenches of the nonlinear cones' forces, in closed form.

    The unit edges of an inscribed pyramid all have f . c = cos(t), tan(t) = mu, so the
    convex hull of its wrenches holds the forces of a polygon at that height; the
    circular cone's counterpart is the disk at that height, |f| <= 1 on its rim. With
    w = (f, (x - o) x f), d . w = f . g for g = d_f + d_tau x (x - o), whose maximum
    over the disk is cos(t) (g . c) + sin(t) |g - (g . c) c|. For d with d' Q_w^-1 d = 1,
    any ball w' Q_w w <= r^2 inside the disks' wrench hull has r <= that support: each
    of ``directions`` (k, 6) gives an upper bound of the nonlinear cones' Q1 (one per row
    returned).
    """
    return _DiskSupport(points, normals, mu, torque_origin)(directions)


class _DiskSupport:
    """``disk_support`` for fixed contacts: g of every contact is one matrix product.

    What does not depend on the direction (the map, the rims' fallback tangents, the
    cones' cos and sin) is computed once: the cutting-plane loop calls it every round.
    """

    def __init__(self, points, normals, mu, torque_origin):
        arms = points - torque_origin
        # g_n = d_f + d_tau x arm_n = [I, -[arm_n]x] d, stacked over contacts (3n, 6).
        self.map = np.hstack([np.tile(np.eye(3), (len(arms), 1)),
                              np.einsum("ijl,nl->nij", _LEVI_CIVITA, arms).reshape(-1, 3)])
        self.transposed = self.map.T.copy()
        self.normals = normals
        self.cos, self.sin = 1 / np.sqrt(1 + mu**2), mu / np.sqrt(1 + mu**2)
        # Along the axis the whole rim attains the support: any tangent will do.
        fallback = np.where(np.abs(normals[:, :1]) < 0.9, _AXES[0], _AXES[1])
        fallback = fallback - np.sum(fallback * normals, axis=1, keepdims=True) * normals
        self.fallback = fallback / np.sqrt(np.sum(fallback * fallback, axis=1, keepdims=True))

    def __call__(self, directions):
        return self.evaluate(directions)[0]

    def evaluate(self, directions):
        """Return (the supports (k,), g (k, n, 3), g . c (k, n)) for ``touching``."""
        g = (directions @ self.transposed).reshape(len(directions), -1, 3)
        along = np.einsum("kni,ni->kn", g, self.normals)
        across = np.sqrt(np.maximum(np.einsum("kni,kni->kn", g, g) - along**2, 0.0))
        return (self.cos * along + self.sin * across).max(axis=1), g, along

    def touching(self, g, along):
        """Return the unit forces (k, n, 3) on the rims attaining the supports of g (k, n, 3)."""
        across = g - along[:, :, None] * self.normals
        length = np.sqrt(np.einsum("kni,kni->kn", across, across))[:, :, None]
        across = np.where(length > 1e-12, across / np.maximum(length, 1e-300), self.fallback)
        return self.cos * self.normals + self.sin * across


def object_tangents(normals, frame_rotation):
    """First tangents for the pyramids about world ``normals``, fixed in the object's frame.

    The tangent is the object's local x axis (its y axis if the normal is near x) turned
    into the tangent plane, so rotating the object turns each contact's pyramid with it.
    """
    rotation = np.eye(3) if frame_rotation is None else finite_array(
        frame_rotation, "frame_rotation", (3, 3))
    local = normals @ rotation
    reference = np.where(np.abs(local[:, :1]) < 0.9, _AXES[0], _AXES[1])
    tangents = reference - np.sum(reference * local, axis=1, keepdims=True) * local
    return tangents @ rotation.T


def primitive_wrenches(points, edges, torque_origin, normals=None, torsional_friction=0.0):
    """Rows V_i^j = [e_i^j; (x_i - o) x e_i^j] of eq. 22, contact by contact.

    ``edges`` is a list with one (n_e, 3) array of unit cone edges per contact. With
    ``torsional_friction`` gamma > 0 (soft fingers, unit ``normals`` n_i) each edge gives
    the two rows [e; (x - o) x e +- gamma (e . n) n]: the extreme rays of the cone
    {(f, tau): f in FC, |tau| <= gamma f . n}, mapped by the wrench [f; x x f + tau n].
    """
    points = finite_array(points, "points", (None, 3))
    if len(edges) != len(points):
        raise InputError("edges", f"need one array per contact ({len(points)}), "
                         f"got {len(edges)}")
    origin = finite_array(torque_origin, "torque_origin", (3,))
    if torsional_friction > 0:
        normals = finite_array(normals, "normals", (len(points), 3))
    edges = [finite_array(e, f"edges[{i}]", (None, 3)) for i, e in enumerate(edges)]
    if not edges:
        return np.zeros((0, 6))
    if torsional_friction == 0:
        # One cross product for every edge: np.cross costs ~10 us a call whatever its size.
        stacked = np.vstack(edges)
        return _edge_wrenches(np.repeat(points - origin, [len(e) for e in edges], axis=0),
                              stacked)
    rows = []
    for i, (point, contact_edges) in enumerate(zip(points, edges)):
        torques = np.cross(point - origin, contact_edges)
        torsion = torsional_friction * np.outer(contact_edges @ normals[i], normals[i])
        rows.append(np.hstack([contact_edges, torques + torsion]))
        rows.append(np.hstack([contact_edges, torques - torsion]))
    return np.vstack(rows)


def _edge_wrenches(arms, edges):
    """Rows [e; arm x e] for edges (m, 3) and their contacts' arms (m, 3)."""
    return np.hstack([edges, cross_rows(arms, edges)])


@dataclass(frozen=True)
class Q1:
    """The Q1 metric: positive when the origin is strictly inside the wrench hull.

    ``reason`` is empty for a positive value and says why otherwise (value <= 0).
    """

    value: float
    reason: str = ""


def weight_root(weight):
    """Q_w^(1/2) of a symmetric positive definite 6x6 weight (identity when None).

    Each weight's root is kept (``_WEIGHT_ROOTS``): a problem's weight is the same in
    every plan and check, and the eigendecomposition was a tenth of a linearized check.
    """
    if weight is None:
        return _IDENTITY
    weight = finite_array(weight, "wrench_weights", (6, 6))
    key = weight.tobytes()
    if key not in _WEIGHT_ROOTS:
        if len(_WEIGHT_ROOTS) >= 64:
            _WEIGHT_ROOTS.clear()
        _WEIGHT_ROOTS[key] = _checked_root(weight)
    return _WEIGHT_ROOTS[key]


def _checked_root(weight):
    """``weight_root`` of a finite 6x6 ``weight``, raising unless symmetric positive definite."""
    if not np.allclose(weight, weight.T, rtol=0, atol=1e-9 * np.abs(weight).max()):
        raise InputError("wrench_weights", "must be symmetric")
    eigenvalues, eigenvectors = np.linalg.eigh((weight + weight.T) / 2)
    if not eigenvalues[0] > 1e-12 * eigenvalues[-1]:
        raise InputError("wrench_weights",
                         f"must be positive definite, smallest eigenvalue {eigenvalues[0]:.3g}")
    root = eigenvectors @ np.diag(np.sqrt(eigenvalues)) @ eigenvectors.T
    root.flags.writeable = False  # shared by every caller (``_WEIGHT_ROOTS``)
    return root


class _Hull:
    """qhull's hull of points (m, d) run as scipy's ConvexHull runs it, for its facets alone.

    The same _Qhull, options (Qt, and Qx from 5-D up) and triangulation, so the same
    ``equations`` to the bit; ConvexHull also computes the hull's volume and area at
    every update, a seventh of the cutting-plane loop's qhull time. ``incremental``
    leaves it open for ``add_points`` (the caller closes it). Raises QhullError.
    ``points`` are the first points, as given.
    """

    def __init__(self, points, incremental=False):
        self.points = points = np.ascontiguousarray(points, dtype=np.double)
        self._qhull = _Qhull(b"i", points, b"Qx" if points.shape[1] >= 5 else b"",
                             required_options=b"Qt", incremental=incremental)
        self._facets()
        if not incremental:
            self.close()

    def _facets(self):
        self._qhull.triangulate()
        self.equations = self._qhull.get_simplex_facet_array()[2]

    def add_points(self, points):
        """Add ``points`` to the open hull and update ``equations``."""
        self._qhull.add_points(np.ascontiguousarray(points, dtype=np.double))
        self._facets()

    def close(self):
        """Free qhull's memory (again: no-op)."""
        self._qhull.close()


def exact_q1(wrenches, weight=None):
    """Exact Q1 of the hull of ``wrenches`` (m, 6) for the ball w' Q_w w <= r^2 (Appendix).

    With v = Q_w^(1/2) w the ball is the round ball |v| <= r and the hull maps linearly, so
    Q1 is the distance from the origin to the nearest facet a . v <= b (unit a) of
    conv(Q_w^(1/2) w_k): min b. Mapped back, that facet is (Q_w^(1/2) a) . w <= b and
    b = b / sqrt(a' Q_w^(1/2) Q_w^-1 Q_w^(1/2) a), the Appendix's b_i / sqrt(a_i' Q_w^-1 a_i).
    qhull reports a . v + c <= 0 inside, so b = -c. ``weight`` is Q_w (default identity).
    Never raises for a hull that misses the origin: returns a value <= 0 and the reason.
    """
    return _hull_q1(wrenches, weight)[0]


def _hull_q1(wrenches, weight, incremental=False):
    """Return (``exact_q1`` of ``wrenches``, qhull's hull or None).

    ``incremental``: the hull is left open for ``_nonlinear_bounds`` to add points to
    (the caller closes it).
    """
    wrenches = finite_array(wrenches, "wrenches", (None, 6))
    if len(wrenches) == 0:
        raise InputError("wrenches", "need at least one wrench")
    # Q_w^(1/2) is symmetric, so the rows of w @ root are the transformed wrenches.
    root = weight_root(weight)
    transformed = wrenches @ root
    radius = np.sqrt(np.einsum("ij,ij->i", transformed, transformed).max())
    try:
        hull = _Hull(transformed, incremental=incremental)
    except QhullError as error:
        hull, failure = None, error
    if hull is not None:
        q1 = _facets_q1(hull.equations, BOUNDARY_TOLERANCE * radius)
        # A ball of radius r in the hull puts every singular value of the wrenches at
        # least r (|W x| >= max_k |w_k . x| >= r): far from the boundary both ranks are 6.
        if q1.value > LP_CROSS_CHECK_BELOW * radius:
            return q1, hull
    rank = _rank(transformed)
    flat = _rank(transformed[1:] - transformed[0]) if rank == 6 else rank
    if rank < 6 or flat < 6:
        if hull is not None:
            hull.close()
        if rank < 6:
            return Q1(0.0, f"wrenches span only rank {rank}"), None
        return Q1(0.0, "origin outside the wrench hull (the hull is flat, dimension "
                  f"{flat})"), None
    if hull is None:
        return Q1(0.0, "qhull failed on a nearly flat wrench hull: "
                  f"{str(failure).strip()[:80]}"), None
    return q1, hull


def _facets_q1(equations, boundary):
    """Q1 from qhull's facets a . v + c <= 0 (``exact_q1``); |Q1| <= boundary is 0."""
    value = -float(equations[:, -1].max())
    if value > boundary:
        return Q1(value)
    if value >= -boundary:
        return Q1(0.0, "origin on the boundary of the wrench hull")
    return Q1(value, "origin outside the wrench hull")


def _pulled(wrenches, centre, first=0):
    """``wrenches`` pulled INSCRIBED_PULL (at most) of the way to ``centre``.

    Fractions 0.5..1 that differ from point to point (golden-ratio steps from index
    ``first``): a common fraction would keep each contact's points on one plane.
    """
    steps = 0.6180339887498949 * np.arange(first, first + len(wrenches))
    fractions = 0.5 + 0.5 * np.modf(steps)[0]
    return wrenches + INSCRIBED_PULL * fractions[:, None] * (centre - wrenches)


def _inscribed_q1(wrenches, weight, incremental=False):
    """exact_q1 of ``wrenches`` pulled (INSCRIBED_PULL) towards their centroid, if qhull can.

    A lower bound of their own Q1 within about INSCRIBED_PULL; unpulled if qhull fails.
    With ``incremental``, returns (Q1, the open hull or None) for ``_nonlinear_bounds``.
    """
    q1, hull = _hull_q1(_pulled(wrenches, wrenches.mean(axis=0)), weight, incremental)
    if q1.reason.startswith("qhull failed"):
        q1, hull = _hull_q1(wrenches, weight, incremental)
    return (q1, hull) if incremental else q1


def force_closure_lp(wrenches):
    """Margin max s s.t. sum_k lam_k w_k = 0, sum_k lam_k = 1, lam_k >= s (scipy HiGHS).

    A qhull-free test: the origin is strictly inside conv(w) iff the margin is > 0 (a
    convex combination with every weight positive) and the wrenches have rank 6. -inf
    when the LP is infeasible (the origin is not even in the affine hull) or HiGHS fails.
    """
    return balancing_weights(wrenches)[0]


def balancing_weights(wrenches):
    """Return (margin, lam) of ``force_closure_lp``'s LP; lam is None when it fails.

    lam puts every force sum_j lam_ij e_ij strictly inside its cone when the margin is
    positive, with a total weight of 1: forces of a grasp in equilibrium.
    """
    from scipy.optimize import linprog  # 0.1-0.2 s to import: only near the boundary

    wrenches = finite_array(wrenches, "wrenches", (None, 6))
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
    if result.status != 0:
        return -np.inf, None
    return float(-result.fun), result.x[:-1]


@dataclass(frozen=True)
class ForceClosureCheck:
    """Outcome of verify_force_closure; ``reasons`` is empty exactly when ``ok``.

    ``rank`` is that of G and ``wrench_rank`` that of the primitive wrenches of eq. 22,
    ``equilibrium_residual`` is |G f| / sum |f_i|, ``worst_cone_violation`` the largest
    per-contact violation (negative: strictly inside), ``q1`` / ``q1_reason`` come from
    exact_q1 and ``lp_margin`` from force_closure_lp, both on the primitive wrenches
    (``lp_margin`` is None when Q1 alone decided).
    With nonlinear cones ``q1`` is a lower bound of the cones' Q1 (the exact Q1 of
    inscribed pyramids and the rim rays ``_nonlinear_bounds`` cuts in, their points
    pulled INSCRIBED_PULL inwards) and ``q1_upper`` an upper bound (the least
    ``disk_support`` at that hull's facet normals and their bisectors); with linearized
    cones ``q1`` is exact
    and ``q1_upper`` is None. ``lp_margin`` and ``wrench_rank`` are then of all those
    rays' wrenches.
    For soft fingers ``worst_cone_violation`` also counts (|tau_i| - gamma f_i . c_i) /
    (gamma |f_i|).
    """

    ok: bool
    reasons: list
    rank: int
    equilibrium_residual: float
    worst_cone_violation: float
    q1: float
    q1_reason: str
    lp_margin: float
    wrench_rank: int = None
    q1_upper: float = None


def _nonlinear_cone_violations(forces, axes, mu):
    """(|f_i| / sqrt(1 + mu^2) - f_i . c_i) / |f_i|: negative iff eq. 11a holds strictly.

    A zero force sits at the apex, on the cone's boundary: violation 0.
    """
    lengths = np.linalg.norm(forces, axis=1)
    slack = lengths / np.sqrt(1 + mu**2) - np.sum(forces * axes, axis=1)
    return np.divide(slack, lengths, out=np.zeros_like(slack), where=lengths > 0)


def _outside_cones(inscribed_edges, axes, mu, tol):
    """Reasons for every ray of ``inscribed_edges`` outside its contact's circular cone.

    Outside also means beyond the cone's rim of unit forces (f . c > 1 / sqrt(1 + mu^2)):
    the Q1 these bound, and ``disk_support``, are of the cones cut there, so a longer ray
    would lift the lower bound above them.
    """
    if len(inscribed_edges) != len(axes):
        raise InputError("inscribed_edges", f"need one array per contact ({len(axes)}), got "
                         f"{len(inscribed_edges)}")
    reasons = []
    for i, (rays, axis) in enumerate(zip(inscribed_edges, axes)):
        rays = finite_array(rays, f"inscribed_edges[{i}]", (None, 3))
        slack = _nonlinear_cone_violations(rays, np.tile(axis, (len(rays), 1)), mu)
        beyond_rim = np.sqrt(1 + mu**2) * (rays @ axis) > 1 + tol
        if np.any(slack > tol) or np.any(beyond_rim) \
                or not np.all(np.linalg.norm(rays, axis=1) > 0):
            reasons.append(f"an inscribed edge of contact {i} is outside its friction cone")
    return reasons


def _cone_margins(directions, edges):
    """Return max t s.t. d = E w, w_j >= t (t <= 1) in closed form per contact, nan if unproved.

    ``directions`` (n, 3), ``edges`` (n, m, 3): contacts with the same edge count at once.
    With w = t 1 + v, v >= 0: the largest t with d - t s in cone(E), s the edges'
    sum. Upper bound: for any plane a (through two edges, a . e_j >= 0 for every edge),
    a . d = sum_j w_j a . e_j >= t a . s, so t <= a . d / a . s. Proof that the least
    such bound t* is reached: d - t* s = alpha e_a + beta e_b on that plane's two edges
    with alpha, beta >= 0, i.e. weights w >= t*. When either fails (flat or wide cones,
    t* = 1) the LP decides.
    """
    size = edges.shape[1]
    first, second = _pairs(size)
    planes = cross_rows(edges[:, first], edges[:, second])  # (n, pairs, 3)
    total = edges.sum(axis=1)
    along = np.einsum("npi,ni->np", planes, total)
    planes *= np.sign(along)[:, :, None]
    along = np.abs(along)
    scale = np.sqrt(np.einsum("npi,npi->np", planes, planes))
    valid = (scale > 1e-9) & (along > 1e-9 * scale) & np.all(
        np.einsum("npi,nmi->npm", planes, edges) >= -1e-12 * scale[:, :, None], axis=2)
    bounds = np.where(valid, np.einsum("npi,ni->np", planes, directions)
                      / np.where(valid, along, 1.0), np.inf)
    k = np.argmin(bounds, axis=1)
    contacts = np.arange(len(edges))
    margins = bounds[contacts, k]
    # d - t* s = alpha e_a + beta e_b, both from cross products with the pair's plane.
    a, b = edges[contacts, first[k]], edges[contacts, second[k]]
    rest = directions - np.where(np.isfinite(margins), margins, 0.0)[:, None] * total
    normal = cross_rows(a, b)
    area = np.maximum(np.einsum("ni,ni->n", normal, normal), 1e-300)
    alpha = np.einsum("ni,ni->n", cross_rows(rest, b), normal) / area
    beta = np.einsum("ni,ni->n", cross_rows(a, rest), normal) / area
    miss = alpha[:, None] * a + beta[:, None] * b - rest
    proved = (margins < 1) & (np.minimum(alpha, beta) >= -1e-12) \
        & (np.sqrt(np.einsum("ni,ni->n", miss, miss)) <= 1e-12)
    return np.where(proved, margins, np.nan)


def _linearized_cone_violations(forces, edges, tol):
    """How far each f_i is from a combination of its edges with every weight positive (eq. 14).

    Positive: the NNLS residual |E w - f| / |f| of the best nonnegative combination (f is
    outside the cone). Otherwise minus the largest t such that f / |f| = sum_j w_j e^j with
    every w_j >= t: negative iff f is in the cone's relative interior. t comes in closed
    form (``_cone_margins``) where it can be proved so; the other contacts' LPs share no
    variable, so one LP maximising the sum of their t gives every t its own maximum (a
    separable LP: HiGHS is set up once, not once per contact).
    """
    lengths = np.sqrt(np.einsum("ij,ij->i", forces, forces))
    directions = forces / np.where(lengths > 0, lengths, 1.0)[:, None]
    margins = np.full(len(forces), np.nan)
    sizes = np.array([len(e) for e in edges])
    for size in set(sizes.tolist()) - {0, 1}:  # no pair of edges: the LP decides
        group = np.flatnonzero(sizes == size)
        margins[group] = _cone_margins(directions[group], np.stack([edges[i] for i in group]))
    # Inside the cone (margin >= 0) the NNLS residual is 0 and the violation -margin.
    violations = np.where(margins >= 0, -margins, 0.0)
    inside = []  # (contact, unit direction, edges) of forces within tol of their cone
    for i in np.flatnonzero(~(margins >= 0) & (lengths > 0)):  # zero: at the apex, 0
        contact_edges, direction = edges[i], directions[i]
        margin = None if np.isnan(margins[i]) else margins[i]
        from scipy.optimize import nnls  # 0.1-0.2 s to import: only off the cone
        violations[i] = nnls(contact_edges.T, direction)[1]
        if violations[i] <= tol:
            if margin is not None:
                violations[i] = -margin
            else:
                inside.append((i, direction, contact_edges))
    if not inside:
        return violations
    from scipy.optimize import linprog  # 0.1-0.2 s to import: degenerate cones only
    # Variables per contact: its edge weights w, then its t (a few dozen: dense).
    sizes = [len(e) + 1 for _, _, e in inside]
    starts = np.concatenate([[0], np.cumsum(sizes)])
    lasts = starts[1:] - 1
    cost = np.zeros(starts[-1])
    cost[lasts] = -1.0
    bounds_on_t = np.zeros((starts[-1] - len(inside), starts[-1]))  # t - w_j <= 0
    equalities = np.zeros((3 * len(inside), starts[-1]))  # E w = f / |f|
    for k, ((_, _, e), first) in enumerate(zip(inside, starts)):
        rows = np.arange(len(e)) + first - k
        bounds_on_t[rows, first + np.arange(len(e))] = -1.0
        bounds_on_t[rows, lasts[k]] = 1.0
        equalities[3 * k:3 * k + 3, first:lasts[k]] = e.T
    bounds = np.full((starts[-1], 2), None)
    bounds[lasts, 1] = 1.0
    result = linprog(cost, A_ub=bounds_on_t, b_ub=np.zeros(len(bounds_on_t)),
                     A_eq=equalities, b_eq=np.concatenate([d for _, d, _ in inside]),
                     bounds=bounds, method="highs")
    if result.status == 0:
        for (i, _, _), last in zip(inside, lasts):
            violations[i] = -result.x[last]
    return violations


def _nonlinear_bounds(points, axes, mu, origin, edges, weight):
    """Return (Q1 of inscribed rays, q1_upper or None, those rays' wrenches), by cuts.

    A cutting-plane loop between two hulls of the nonlinear cones' wrenches: inside, the
    hull of rays in the cones (qhull, its points pulled as ``_inscribed_q1`` has them),
    from ``edges``; outside, the disks' supports (``_DiskSupport``) at its facets'
    normals d (d' Q_w^-1 d = 1). The least facet offset is the lower bound (any rays in
    the cones span a hull inside the cones' wrench hull) and the least support at a
    facet's normal the upper bound: a facet's support is at least its offset, so only
    facets nearer than the upper bound are evaluated, and the bisectors of the
    Q1_BISECTED of least support (``_bisector_support``). Each round cuts the Q1_CUT_FACETS
    nearest facets by the rim points where their normals' supports are attained, those
    beyond the facet by at least Q1_CUT_SHARE of the support's excess over its offset
    (qhull adds them to the open hull), until the bracket is within Q1_BRACKET (after
    one round at least: a hull of finer pyramids, such as optimize()'s, gains 0.1-0.2%
    from it) or Q1_CUTS rounds are done; a first hull without the origin is cut too.
    Both bounds only tighten: points are only added. upper is None when the lower bound
    is not positive.
    """
    wrenches = _edge_wrenches(np.repeat(points - origin, [len(e) for e in edges], axis=0),
                              np.vstack(edges))
    q1, hull = _inscribed_q1(wrenches, weight, incremental=True)
    if hull is None:
        return q1, None, wrenches
    root = weight_root(weight)
    # Unweighted (the planner's default): directions are the facets' normals themselves.
    weighted = root is not _IDENTITY
    support = _DiskSupport(points, axes, mu, origin)
    wrench_map = support.map.reshape(len(points), 3, 6)
    centre = wrenches.mean(axis=0)
    radius = np.sqrt(np.einsum("ij,ij->i", hull.points, hull.points).max())
    upper, found, built, count = np.inf, [wrenches], (hull.equations, radius), len(wrenches)
    try:
        for cuts in range(Q1_CUTS + 1):
            equations = built[0]
            offsets = -equations[:, 6]
            near = np.flatnonzero(offsets < upper)
            if not len(near):
                break  # round-off put the hull's facets past the upper bound: closed
            directions = equations[near, :6] @ root if weighted else equations[near, :6]
            supports, g, along = support.evaluate(directions)
            upper = min(upper, float(supports.min()), _bisector_support(
                support, equations[near[np.argsort(supports)[:Q1_BISECTED]], :6], root))
            lower = offsets.min()
            # A support <= 0: the origin is outside the cones' hull, no cut can move it.
            closed = cuts and lower > 0 and upper <= lower * (1 + Q1_BRACKET)
            if upper <= 0 or closed or cuts == Q1_CUTS:
                break
            nearest = np.argsort(offsets[near])[:Q1_CUT_FACETS]
            gap = offsets[near[nearest]]
            forces = support.touching(g[nearest], along[nearest])
            # d . [f; arm x f] = f . g: how far each rim point lies beyond its facet.
            excess = np.einsum("kni,kni->kn", forces, g[nearest]) - gap[:, None]
            keep = excess > Q1_CUT_SHARE * (supports[nearest] - gap)[:, None]
            if not keep.any():
                break
            forces, contacts = forces[keep], np.nonzero(keep)[1]
            # Their wrenches [f; arm x f] = map_n' f (``_DiskSupport``).
            more = np.einsum("mi,mij->mj", forces, wrench_map[contacts])
            added = _pulled(more, centre, count)
            if weighted:
                added = added @ root
            radius = max(radius, np.sqrt(np.einsum("ij,ij->i", added, added).max()))
            hull.add_points(added)
            found.append(more)
            count += len(more)
            built = hull.equations, radius
    except QhullError:
        pass  # keep the bounds of the last hull qhull built
    finally:
        hull.close()
    q1 = _facets_q1(built[0], BOUNDARY_TOLERANCE * built[1])
    return q1, upper if q1.value > 0 else None, np.vstack(found)


def _pairs(count):
    """Index pairs i < j of ``count`` items, cached: np.triu_indices was a quarter of a check."""
    if count not in _PAIRS:
        _PAIRS[count] = np.triu_indices(count, 1)
    return _PAIRS[count]


def _bisector_support(support, normals, root):
    """Least disk support at the bisectors of every pair of unit facet ``normals`` (inf if none).

    Any unit a gives the upper bound support(Q_w^(1/2) a) (``disk_support``): the bisectors
    are normalised in the hull's (weighted) space, as the normals are.
    """
    if len(normals) < 2:
        return np.inf
    first, second = _pairs(len(normals))
    bisectors = normals[first] + normals[second]
    lengths = np.sqrt(np.einsum("ij,ij->i", bisectors, bisectors))
    bisectors = bisectors[lengths > 1e-9] / lengths[lengths > 1e-9, None]
    if not len(bisectors):
        return np.inf
    return float(support(bisectors if root is _IDENTITY else bisectors @ root).min())


def nonlinear_q1_bounds(points, normals, mu, torque_origin, weight=None, frame_rotation=None,
                        extra_edges=None):
    """Return (lower, upper) of the nonlinear cones' Q1 as ``verify_force_closure`` has them.

    For unit ``normals``; ``extra_edges`` (one (k, 3) array of unit rays in the cones per
    contact) join its Q1_CONE_EDGES-edge pyramids, bar those within 1e-9 of a pyramid's
    edge: for a grasp whose pyramids' edges are among those (cone_edges dividing
    Q1_CONE_EDGES), the bounds are then the verification's to the last bit. upper is None
    when lower <= 0.
    """
    edges = _pyramids(normals, object_tangents(normals, frame_rotation), mu, Q1_CONE_EDGES)
    if extra_edges is not None:
        edges = [np.vstack([e, extra[np.min(np.linalg.norm(extra[:, None] - e[None], axis=2),
                                            axis=1) > 1e-9]])
                 for e, extra in zip(edges, extra_edges)]
    q1, upper, _ = _nonlinear_bounds(points, normals, mu,
                                     finite_array(torque_origin, "torque_origin", (3,)), edges,
                                     weight)
    return q1.value, upper


def verify_force_closure(points, normals, forces, mu, torque_origin, edges=None, tol=1e-6,
                         weight=None, frame_rotation=None, torsional_friction=0.0,
                         torsions=None, inscribed_edges=None):
    """Check a grasp's claim of force closure (eq. 8) without any SDP.

    ``points``, ``normals`` (outward cone axes c_i) and ``forces`` are (n, 3). With
    ``edges`` (one (n_e, 3) array per contact) the cones are linearized (eq. 13-14) and Q1
    is exact for them; without, the cones are nonlinear (eq. 11a) and Q1 is bounded below
    by Q1_CONE_EDGES-edge pyramids inscribed in each cone, turned about the normal as
    ``object_tangents`` says for the object's ``frame_rotation`` (local to world), so the
    bounds do not change when the object is rotated, and above by ``disk_support``; both
    are then tightened by cuts (``_nonlinear_bounds``): rim rays added where the
    pyramids' hull is nearest the origin, until the two are within Q1_BRACKET.
    ``inscribed_edges`` (nonlinear cones only; one (k, 3) array per contact) adds rays of
    the caller's, each checked to lie in its circular cone and within its rim of unit
    forces: any such rays span a hull inside the cones' wrench hull, so the Q1 of the
    union is still a lower bound, and at least that of either set alone. ``weight`` is Q_w for Q1.
    ok requires G of rank 6 (eq. 8a), |G f| / sum |f_i| <= tol (eq. 8b), every force
    strictly inside its cone (violation < -tol, eq. 8c), unit normals, and the origin
    strictly inside the primitive wrench hull. The hull's facets (qhull's
    H-representation) give that and the exact Q1 together: Q1 > 0 is the origin strictly
    inside a full-dimensional hull. Only when
    Q1 is within LP_CROSS_CHECK_BELOW times the largest weighted wrench, where qhull's round-off
    could matter, must the LP agree too (margin > tol, which with rank 6 alone proves
    force closure); above it the hull holds a ball, so the wrenches, and G whose columns
    span them, have rank 6 without an SVD.
    With ``torsional_friction`` gamma > 0 the contacts are soft fingers: ``torsions`` (n,)
    are the torques tau_i about the normals, in eq. 8b as tau_i c_i and strictly inside
    |tau_i| < gamma f_i . c_i, and G and the primitive wrenches gain the torsion
    (``primitive_wrenches``).
    """
    points = finite_array(points, "points", (None, 3))
    count = len(points)
    if count == 0:
        raise InputError("points", "need at least one contact")
    normals = finite_array(normals, "normals", (count, 3))
    forces = finite_array(forces, "forces", (count, 3))
    mu = _friction(mu)
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.number)) or not tol > 0:
        raise InputError("tol", f"must be a positive number, got {tol!r}")
    lengths = np.linalg.norm(normals, axis=1)
    if np.any(lengths == 0):
        raise InputError("normals", f"row {int(np.argmin(lengths))} is zero")
    axes = normals / lengths[:, None]
    reasons = [f"normal {i} is not unit length (|c| = {lengths[i]:.6g})"
               for i in np.flatnonzero(np.abs(lengths - 1) > tol)]

    gamma = _torsional_friction(torsional_friction)
    origin = finite_array(torque_origin, "torque_origin", (3,))
    # G f = [sum f_i; sum (x_i - o) x f_i] (eq. 9) without G: its rank is needed only
    # near the boundary (below), and building it was a tenth of the check's Python.
    imbalance = np.concatenate([forces.sum(axis=0),
                                cross_rows(points - origin, forces).sum(axis=0)])
    if gamma > 0:
        torsions = finite_array(torsions, "torsions", (count,))
        imbalance[3:] += torsions @ axes
    rank_reason_at = len(reasons)  # the rank's reason, once known, goes here
    total = np.linalg.norm(forces, axis=1).sum()
    residual = float(np.linalg.norm(imbalance) / total) if total > 0 else np.inf
    if not residual <= tol:
        reasons.append(f"equilibrium residual |G f| / sum |f_i| = {residual:.3g} > {tol:g}"
                       " (eq. 8b)")

    nonlinear = edges is None
    if nonlinear:
        violations = _nonlinear_cone_violations(forces, axes, mu)
        edges = _pyramids(axes, object_tangents(axes, frame_rotation), mu, Q1_CONE_EDGES)
        if inscribed_edges is not None:
            reasons += _outside_cones(inscribed_edges, axes, mu, tol)
            edges = [np.vstack([e, finite_array(extra, f"inscribed_edges[{i}]", (None, 3))])
                     for i, (e, extra) in enumerate(zip(edges, inscribed_edges))]
    else:
        if len(edges) != count:
            raise InputError("edges", f"need one array per contact ({count}), got {len(edges)}")
        edges = [finite_array(e, f"edges[{i}]", (None, 3)) for i, e in enumerate(edges)]
        violations = _linearized_cone_violations(forces, edges, tol)
    reasons += [f"force {i} is not strictly inside its friction cone (violation {v:.3g})"
                for i, v in enumerate(violations) if not v < -tol]
    violations = list(violations)
    if gamma > 0:
        lengths = np.linalg.norm(forces, axis=1)
        slack = np.abs(torsions) - gamma * np.sum(forces * axes, axis=1)
        twists = np.divide(slack, gamma * lengths, out=np.zeros_like(slack),
                           where=lengths > 0)
        reasons += [f"torsion {i} is not strictly inside |tau| < gamma f . c (violation "
                    f"{v:.3g})" for i, v in enumerate(twists) if not v < -tol]
        violations += list(twists)

    q1_upper = None
    # disk_support knows no torsion: for soft fingers it would bound the wrong hull.
    if nonlinear and gamma == 0:
        q1, q1_upper, wrenches = _nonlinear_bounds(points, axes, mu, origin, edges, weight)
    else:
        if gamma == 0:  # the edges are checked above: ``primitive_wrenches`` without again
            wrenches = _edge_wrenches(np.repeat(points - origin, [len(e) for e in edges],
                                                axis=0), np.vstack(edges))
        else:
            wrenches = primitive_wrenches(points, edges, origin, axes, gamma)
        q1 = _inscribed_q1(wrenches, weight) if nonlinear else exact_q1(wrenches, weight)
    if q1.value <= 0:
        reasons.append(f"Q1 = {q1.value:.3g}: {q1.reason}")
    transformed = wrenches @ weight_root(weight)
    scale = np.sqrt(np.einsum("ij,ij->i", transformed, transformed).max())
    # Far from the boundary the hull holds a ball: the wrenches span all six dimensions,
    # and so does G, whose columns' span holds every primitive wrench (G_i e, with the
    # torsion's columns for soft fingers).
    rank, wrench_rank, margin = 6, 6, None
    if not q1.value > LP_CROSS_CHECK_BELOW * scale:
        grasp = grasp_map(points, origin)
        if gamma > 0:
            grasp = np.hstack([grasp, np.vstack([np.zeros((3, count)), axes.T])])
        rank = _rank(grasp)
        if rank < 6:
            reasons.insert(rank_reason_at, f"grasp map G has rank {rank} < 6 (eq. 8a)")
        wrench_rank = _rank(wrenches)
        margin = force_closure_lp(wrenches)
        if not margin > tol:
            reasons.append(f"LP margin {margin:.3g} <= {tol:g}: the origin is not strictly "
                           "inside the primitive wrench hull")
        # The LP's margin proves strict interiority only together with full rank.
        if (q1.value > 0) != (margin > tol and wrench_rank == 6):
            reasons.append("qhull (Q1) and the LP disagree about force closure")
    return ForceClosureCheck(ok=not reasons, reasons=reasons, rank=rank,
                             equilibrium_residual=residual,
                             worst_cone_violation=float(np.max(violations)), q1=q1.value,
                             q1_reason=q1.reason, lp_margin=margin, wrench_rank=wrench_rank,
                             q1_upper=q1_upper)


def verify_on_surface(shape, points_local, normals_local):
    """Check contacts against a measured object's real surface, not its contact regions.

    For shapes with ``surface_deviation`` (meshes: distance to the mesh by trimesh's
    proximity query and angle to the face normal there; point clouds: distance to the
    nearest measured point). Returns (max distance, max angle or None, reasons); None,
    None, [] for shapes given by formula.
    """
    if not hasattr(shape, "surface_deviation"):
        return None, None, []
    distance, angle = shape.surface_deviation(points_local, normals_local)
    distance_tol, angle_tol = shape.surface_tolerances()
    reasons = [f"contact {i} is {d:.3g} from the real surface (> {distance_tol:.3g})"
               for i, d in enumerate(distance) if not d <= distance_tol]
    worst_angle = None
    if angle_tol is not None:
        worst_angle = float(np.max(angle))
        reasons += [f"contact {i}'s normal is {a:.3g} rad off the surface normal "
                    f"(> {angle_tol:g})" for i, a in enumerate(angle) if not a <= angle_tol]
    return float(np.max(distance)), worst_angle, reasons
