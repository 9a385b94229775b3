"""Independent checks of a grasp: grasp map, friction cones, force closure and the exact Q1.

Nothing here solves an SDP: numpy, qhull (scipy.spatial.ConvexHull) and scipy.optimize
(linprog, nnls) only, so these checks can certify what the BMI layer claims.

Cone axes follow the paper (Fig. 2, eq. 16): c_i is the outward surface normal and f_i lies
in the cone about it. Flipping every force and normal changes neither Gf = 0 nor Q1.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .geometry import finite_array

# Singular values below this fraction of the largest count as zero (ranks of G and wrenches).
RANK_TOLERANCE = 1e-9
# A wrench-hull facet closer to the origin than this fraction of the hull's radius is
# taken to pass through it: qhull's offsets carry round-off of that order.
BOUNDARY_TOLERANCE = 1e-10
# Edges of the pyramid inscribed in a nonlinear cone whose exact Q1 bounds the circular
# cone's from below (``verify_force_closure``). qhull in 6-D grows steeply with the vertex
# count (4 contacts: 5 ms at 8 edges, 350 ms at 32). 8, not 16: on a 4-contact sphere
# plan 16 edges took 3x the time of the whole check at 8 (90 vs 29 ms, loaded machine)
# and moved the bracket [q1, q1_upper] from 2.7% to 1.9% wide; the upper bound
# (``disk_support``) is reported beside q1, so the user sees how tight it is.
Q1_CONE_EDGES = 8
# Unless Newton from the best facet ends at a stationary point (FACET_NEWTON_STEPS), the
# upper bound is refined by a local search over directions from the best facet
# normal (each value it meets is itself an upper bound), this many Nelder-Mead steps,
# then UPPER_BOUND_NEWTON_STEPS Newton steps on the optimality conditions
# (``_kkt_descent``) from its best point: from a start in the right basin Newton reaches
# the local minimum to round-off. On 30 planned grasps (11 bench_peers problems) against
# the best of 15 SLSQP searches, the median excess of the upper bound and the median
# bracket width [q1, q1_upper]: 100 steps alone 0.9% and 2.1%; 100 and Newton 0.46% and
# 1.32%; 50 and Newton 0.57% and 1.44%, for 40% fewer calls; Newton from the 3 best
# facet normals too, 0.02% and 1.31%, for 1 ms more (loaded machine). The worst stayed
# 5.8% above (a basin no start is in). Facet normals of a coarser hull (6 or 4 edges)
# are worse starts (0.7-1.8%).
UPPER_BOUND_STEPS = 50
UPPER_BOUND_NEWTON_STEPS = 8
# Newton steps from the best facet's multipliers first (``_nonlinear_q1_upper``): of 33
# planned grasps 13 end at a stationary point in 6 steps, the same 13 in 8, 10 in 4.
FACET_NEWTON_STEPS = 6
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
    """``disk_support`` for fixed contacts: g of every contact is one matrix product."""

    def __init__(self, points, normals, mu, torque_origin):
        arms = points - torque_origin
        # g_n = d_f + d_tau x arm_n = [I, -[arm_n]x] d, stacked over contacts (3n, 6).
        self.map = np.hstack([np.tile(np.eye(3), (len(arms), 1)),
                              np.einsum("ijl,nl->nij", _LEVI_CIVITA, arms).reshape(-1, 3)])
        self.normals = normals
        self.mu = mu

    def __call__(self, directions):
        g = (directions @ self.map.T).reshape(len(directions), -1, 3)
        along = np.einsum("kni,ni->kn", g, self.normals)
        across = np.sqrt(np.maximum(np.einsum("kni,kni->kn", g, g) - along**2, 0.0))
        return np.max((along + self.mu * across) / np.sqrt(1 + self.mu**2), axis=1)

    def touching(self, direction):
        """Return the unit forces (n, 3) on the rims where ``direction``'s support is attained."""
        g = (self.map @ direction).reshape(-1, 3)
        across = g - np.sum(g * self.normals, axis=1, keepdims=True) * self.normals
        length = np.linalg.norm(across, axis=1, keepdims=True)
        # Along the axis the whole rim attains it: any tangent will do.
        fallback = np.where(np.abs(self.normals[:, :1]) < 0.9, _AXES[0], _AXES[1])
        fallback = fallback - np.sum(fallback * self.normals, axis=1, keepdims=True) \
            * self.normals
        across = np.where(length > 1e-12, across, fallback)
        across /= np.linalg.norm(across, axis=1, keepdims=True)
        return (self.normals + self.mu * across) / np.sqrt(1 + self.mu**2)

    def rims(self, root):
        """Return (centres, cosines, sines), each (n, 6), of the supports at d = root u.

        s_n(u) = centres_n . u + |(cosines_n . u, sines_n . u)| is contact n's support
        cos(t) (g . c) + sin(t) |g_perp| with g = map_n d, its tangential part split along
        two unit tangents a, c x a.
        """
        count = len(self.normals)
        maps = self.map.reshape(count, 3, 6) @ root
        first = np.where(np.abs(self.normals[:, :1]) < 0.9, _AXES[0], _AXES[1])
        first = first - np.sum(first * self.normals, axis=1, keepdims=True) * self.normals
        first /= np.linalg.norm(first, axis=1, keepdims=True)
        second = np.cross(self.normals, first)
        rim = self.mu / np.sqrt(1 + self.mu**2)
        return (np.einsum("ni,nij->nj", self.normals, maps) / np.sqrt(1 + self.mu**2),
                rim * np.einsum("ni,nij->nj", first, maps),
                rim * np.einsum("ni,nij->nj", second, maps))

    @staticmethod
    def ratio_function(rims):
        """Return u -> max_n s_n(u) / |u| for one u, ``rims`` those of d = root u, in 4 calls.

        The local search calls it ~90 times per grasp: one product with the rims' rows
        stacked, where the support of d and d' Q_w^-1 d took twice the calls.
        """
        count = len(rims[0])
        stacked = np.vstack(rims)

        def ratio(u):
            v = stacked @ u
            return float(np.max(v[:count] + np.hypot(v[count:2 * count], v[2 * count:]))
                         / np.sqrt(u @ u))
        return ratio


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
        arms = np.repeat(points - origin, [len(e) for e in edges], axis=0)
        return np.hstack([stacked, np.cross(arms, stacked)])
    rows = []
    for i, (point, contact_edges) in enumerate(zip(points, edges)):
        torques = np.cross(point - origin, contact_edges)
        torsion = torsional_friction * np.outer(contact_edges @ normals[i], normals[i])
        rows.append(np.hstack([contact_edges, torques + torsion]))
        rows.append(np.hstack([contact_edges, torques - torsion]))
    return np.vstack(rows)


@dataclass(frozen=True)
class Q1:
    """The Q1 metric: positive when the origin is strictly inside the wrench hull.

    ``reason`` is empty for a positive value and says why otherwise (value <= 0).
    ``directions`` holds d = Q_w^(1/2) a for every facet's unit normal a (so that
    d' Q_w^-1 d = 1 and d . w <= that facet's distance on the hull), when there is a hull,
    nearest facet first; ``offsets`` those distances.
    """

    value: float
    reason: str = ""
    directions: np.ndarray = None
    offsets: np.ndarray = None


def weight_root(weight):
    """Q_w^(1/2) of a symmetric positive definite 6x6 weight (identity when None)."""
    if weight is None:
        return np.eye(6)
    weight = finite_array(weight, "wrench_weights", (6, 6))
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
    return _hull_q1(wrenches, weight)[0]


def _hull_q1(wrenches, weight, incremental=False):
    """Return (``exact_q1`` of ``wrenches``, qhull's hull or None).

    ``incremental``: the hull is left open for ``_refined_q1`` to add points to (the
    caller closes it).
    """
    wrenches = finite_array(wrenches, "wrenches", (None, 6))
    if len(wrenches) == 0:
        raise InputError("wrenches", "need at least one wrench")
    # Q_w^(1/2) is symmetric, so the rows of w @ root are the transformed wrenches.
    root = weight_root(weight)
    transformed = wrenches @ root
    rank = _rank(transformed)
    if rank < 6:
        return Q1(0.0, f"wrenches span only rank {rank}"), None
    flat = _rank(transformed[1:] - transformed[0])
    if flat < 6:
        return Q1(0.0, "origin outside the wrench hull (the hull is flat, dimension "
                  f"{flat})"), None
    try:
        hull = ConvexHull(transformed, incremental=incremental)
    except QhullError as error:
        return Q1(0.0, "qhull failed on a nearly flat wrench hull: "
                  f"{str(error).strip()[:80]}"), None
    boundary = BOUNDARY_TOLERANCE * np.linalg.norm(transformed, axis=1).max()
    return _facets_q1(hull.equations, root, boundary), hull


def _facets_q1(equations, root, boundary):
    """Q1 from qhull's facets a . v + c <= 0 (``exact_q1``); |Q1| <= boundary is 0."""
    order = np.argsort(-equations[:, -1])
    offsets = -equations[order, -1]
    value = float(offsets[0])
    directions = equations[order, :6] @ root
    if value > boundary:
        return Q1(value, directions=directions, offsets=offsets)
    if value >= -boundary:
        return Q1(0.0, "origin on the boundary of the wrench hull", directions, offsets)
    return Q1(value, "origin outside the wrench hull", directions, offsets)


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
    With ``incremental``, returns (Q1, the open hull or None) for ``_refined_q1``.
    """
    q1, hull = _hull_q1(_pulled(wrenches, wrenches.mean(axis=0)), weight, incremental)
    if q1.reason.startswith("qhull failed"):
        q1, hull = _hull_q1(wrenches, weight, incremental)
    return (q1, hull) if incremental else q1


def _refined_q1(hull, wrenches, more, weight):
    """Q1 of ``wrenches`` and ``more`` as ``_inscribed_q1`` has it, by adding to its ``hull``.

    ``hull`` is the open incremental hull of ``wrenches`` that ``_inscribed_q1`` built;
    ``more`` are pulled to the same centroid (any point in the hull would do: pulled
    points stay inside the hull of the cones). qhull adds 4 points to 32 in 6-D in half
    the time it takes to build the 36 anew (measured 2.8 vs 3.9 ms for both hulls).
    None if qhull fails (the caller keeps the first bound).
    """
    root = weight_root(weight)
    added = _pulled(more, wrenches.mean(axis=0), len(wrenches)) @ root
    try:
        hull.add_points(added)
    except QhullError:
        return None
    points = np.vstack([wrenches @ root, added])
    boundary = BOUNDARY_TOLERANCE * np.linalg.norm(points, axis=1).max()
    return _facets_q1(hull.equations, root, boundary)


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


def _nonlinear_q1_upper(points, normals, mu, origin, directions, weight, rotation,
                        offsets, hull, owners):
    """Least ``disk_support`` over the facet normals, then local searches from the best.

    The nonlinear cones' Q1 is the least of support(d) / sqrt(d' Q_w^-1 d) over all d
    (their wrench hull is convex), so every value met is an upper bound and the searches
    approach the Q1 itself: Newton steps on the optimality conditions (``_kkt_descent``)
    from the best facet normal, its multipliers those of the facet's vertices (``hull``,
    qhull's open hull of the pyramids, ``owners`` its points' contacts). Only when they
    end off a stationary point, Nelder-Mead from the better of that normal and their
    end, and Newton again from its best point: 33 planned grasps (11 bench_peers
    problems), against the best of 50 SLSQP searches, Newton first ended on one in 13,
    each at the reference to round-off; the upper bound's median excess was 0.04% (0.55%
    with Nelder-Mead first) and the bracket [q1, q1_upper] 0.83% wide at the median
    (1.33%), at about the same cost.
    It runs in the object's frame (``rotation``, local to world), so that it takes the
    same steps however the object is turned. Returns the bound and the world unit forces
    (n, 3) on the rims where the best direction's support is attained.
    """
    rotation = np.eye(3) if rotation is None else rotation
    turn = np.kron(np.eye(2), rotation)
    points, normals = (points - origin) @ rotation, normals @ rotation
    inverse = turn.T @ (np.eye(6) if weight is None else np.linalg.inv(weight)) @ turn
    support = _DiskSupport(points, normals, mu, np.zeros(3))
    start, least, k = _least_support(support, directions @ turn, offsets)
    # The facet's point nearest the origin as a convex combination of its vertices,
    # summed per contact (``directions`` are its facets by descending offset c).
    facet = np.argsort(-hull.equations[:, -1])[k]
    vertices = hull.simplices[facet]
    plane = hull.equations[facet]
    combination = np.linalg.lstsq(np.vstack([hull.points[vertices].T, np.ones(len(vertices))]),
                                  np.append(-plane[-1] * plane[:6], 1.0), rcond=None)[0]
    shares = np.bincount(owners[vertices], combination, minlength=len(points))
    # d = root u maps the unit sphere of u onto d' Q_w^-1 d = 1 (root = inverse^(-1/2)):
    # the searches run in u.
    values, vectors = np.linalg.eigh(inverse)
    root = vectors @ np.diag(1 / np.sqrt(values)) @ vectors.T
    rims = support.rims(root)
    start = np.linalg.solve(root, start)
    first, u, stationary = _kkt_descent(*rims, start, FACET_NEWTON_STEPS, shares)
    found = [(first, u)]
    if not stationary:
        ratio = support.ratio_function(rims)
        best = [least, start] if least <= first else [first, u]

        def tracked(u):
            value = ratio(u)
            if value < best[0]:
                best[:] = value, np.array(u)  # a copy: the simplex's rows change in place
            return value
        _nelder_mead(tracked, best[1], UPPER_BOUND_STEPS)
        found += [tuple(best), _kkt_descent(*rims, best[1], UPPER_BOUND_NEWTON_STEPS)[:2]]
    value, u = min(found, key=lambda pair: pair[0])
    return value, support.touching(root @ u) @ rotation.T


def _least_support(support, directions, offsets, chunk=64):
    """Return (the facet normal of least disk support, that support, its index).

    A facet's disk support is at least its offset (the pyramids lie inside the cones),
    so with ``offsets`` (ascending, ``Q1``) the facets are visited nearest first, in
    chunks, until the next offset is above the least support met: the same facet as
    evaluating all ~1000, from the first 64 or 128 of them.
    """
    best, least = None, np.inf
    for first in range(0, len(directions), chunk):
        if offsets[first] >= least:
            break
        supports = support(directions[first:first + chunk])
        k = int(np.argmin(supports))
        if supports[k] < least:
            best, least = first + k, float(supports[k])
    return directions[best], least, best


def _kkt_descent(centres, cosines, sines, u, steps, shares=None):
    """Return (least max_i s_i(u) over unit u met by Gauss-Newton steps, that u, stationary).

    s_i(u) = centres_i . u + |(cosines_i . u, sines_i . u)| is the support of contact
    i's disk (``_DiskSupport.rims``) and its gradient x_i(u) the disk's point touching
    the plane u . w = s_i. At a local minimum b of max_i s_i on the unit sphere the
    touching points of the contacts that attain it balance: sum_i lam_i x_i = b u,
    sum lam_i = 1, lam >= 0, s_i = b (Lagrange; s_i is 1-homogeneous, so the sphere's
    multiplier is -b / 2). Each step solves these rows linearised (least squares),
    halved until their residual falls; a contact whose lam turns negative leaves. Every
    unit u met is an upper bound, whatever the steps do. ``shares`` (n,): the start's
    lam (the contacts with none positive start inactive); by default the least-squares
    balance of all contacts. ``stationary``: the steps ended where these rows hold to
    1e-9 with every lam >= 0 and no inactive contact's s_i above the level, the least
    value met (on 33 planned grasps such ends were all at the global minimum; ends of
    3 of 4 contacts balancing above an earlier value were 1-11% above it).
    """
    def rows(u, level, weights, active):
        along, across = cosines @ u, sines @ u
        radius = np.maximum(np.hypot(along, across), 1e-300)
        touching = centres + (along / radius)[:, None] * cosines \
            + (across / radius)[:, None] * sines
        residual = np.concatenate([weights @ touching[active] - level * u,
                                   centres[active] @ u + radius[active] - level,
                                   [weights.sum() - 1.0]])
        return float(np.max(centres @ u + radius)), residual, touching, along, across, radius

    u = u / np.linalg.norm(u)
    active = np.arange(len(centres))
    value, _, touching, *_ = rows(u, 0.0, np.zeros(len(active)), active)
    best, best_u, level = value, u, value
    if shares is not None and np.any(shares > 1e-9):
        active = np.flatnonzero(shares > 1e-9)
        weights = shares[active] / shares[active].sum()
    else:
        # The start's multipliers: the least-squares balance at its level.
        weights = np.linalg.lstsq(np.vstack([touching.T, np.ones((1, len(active)))]),
                                  np.append(level * u, 1.0), rcond=None)[0]
    evaluated = None  # rows() at (u, level, weights, active), when the last step left it
    for _ in range(steps):
        value, residual, touching, along, across, radius = \
            evaluated or rows(u, level, weights, active)
        count = len(active)
        x, r = touching[active], radius[active]
        # d x_i / d u = w_i w_i' / r_i, w_i the rim's unit tangent at the touching point.
        tangent = (-(across / radius)[active, None] * cosines[active]
                   + (along / radius)[active, None] * sines[active])
        jacobian = np.zeros((8 + count, 7 + count))
        jacobian[:6, :6] = np.einsum("i,ia,ib->ab", weights / r, tangent, tangent) \
            - level * np.eye(6)
        jacobian[:6, 6] = -u
        jacobian[:6, 7:] = x.T
        jacobian[6:6 + count, :6] = x
        jacobian[6:6 + count, 6] = -1.0
        jacobian[6 + count, 7:] = 1.0
        jacobian[7 + count, :6] = u  # steps along the sphere only
        step = np.linalg.lstsq(jacobian, -np.append(residual, 0.0), rcond=None)[0]
        size, norm = 1.0, np.linalg.norm(residual)
        for _ in range(6):
            trial = u + size * step[:6]
            trial = trial / np.linalg.norm(trial)
            candidate = (trial, level + size * step[6], weights + size * step[7:])
            evaluated = rows(*candidate, active)
            if evaluated[0] < best:
                best, best_u = evaluated[0], trial
            if np.linalg.norm(evaluated[1]) < norm:
                break
            size /= 2
        else:
            break  # no descent of the residual along the step: a stationary point
        u, level, weights = candidate
        if weights.min() < 0 and count > 1:
            evaluated = None
            drop = np.argmin(weights)
            active, weights = np.delete(active, drop), np.delete(weights, drop)
            weights = weights / weights.sum()
    value, residual, *_ = rows(u, level, weights, active)
    stationary = bool(np.linalg.norm(residual) <= 1e-9 * abs(level) and weights.min() >= 0
                      and value <= min(level, best) + 1e-9 * abs(level))
    return best, best_u, stationary


def _nelder_mead(function, start, iterations):
    """Return the least value Nelder-Mead meets in ``iterations`` steps from ``start``.

    scipy.optimize.minimize's method (same coefficients, first simplex and stopping
    test), written out so that a sphere's plan needs no scipy.optimize (0.1-0.2 s to
    import).
    """
    size = len(start)
    simplex = np.tile(np.asarray(start, dtype=float), (size + 1, 1))
    for k in range(size):
        simplex[k + 1, k] = 1.05 * simplex[k + 1, k] if simplex[k + 1, k] != 0 else 0.00025
    values = np.array([function(v) for v in simplex])
    least = values.min()
    for _ in range(iterations):
        order = np.argsort(values)
        simplex, values = simplex[order], values[order]
        if np.max(np.abs(simplex[1:] - simplex[0])) <= 1e-10 \
                and values[-1] - values[0] <= 1e-12 * values[0]:
            break  # collapsed (scipy's xatol and fatol as the search used them)
        centroid = simplex[:-1].sum(axis=0) / size
        worst = simplex[-1]
        reflected = 2.0 * centroid - worst
        f_reflected = function(reflected)
        least = min(least, f_reflected)
        if f_reflected < values[0]:
            expanded = 3.0 * centroid - 2.0 * worst
            f_expanded = function(expanded)
            least = min(least, f_expanded)
            simplex[-1], values[-1] = ((expanded, f_expanded) if f_expanded < f_reflected
                                       else (reflected, f_reflected))
            continue
        if f_reflected < values[-2]:
            simplex[-1], values[-1] = reflected, f_reflected
            continue
        # Contract outside the simplex if the reflection helped a little, else inside.
        outside = f_reflected < values[-1]
        contracted = 1.5 * centroid - 0.5 * worst if outside else 0.5 * (centroid + worst)
        f_contracted = function(contracted)
        least = min(least, f_contracted)
        if f_contracted <= f_reflected if outside else f_contracted < values[-1]:
            simplex[-1], values[-1] = contracted, f_contracted
            continue
        simplex[1:] = simplex[0] + 0.5 * (simplex[1:] - simplex[0])  # shrink
        values[1:] = [function(v) for v in simplex[1:]]
        least = min(least, values[1:].min())
    return float(least)


@dataclass(frozen=True)
class ForceClosureCheck:
    """Outcome of verify_force_closure; ``reasons`` is empty exactly when ``ok``.

    ``rank`` is that of G and ``wrench_rank`` that of the primitive wrenches of eq. 22,
    ``equilibrium_residual`` is |G f| / sum |f_i|, ``worst_cone_violation`` the largest
    per-contact violation (negative: strictly inside), ``q1`` / ``q1_reason`` come from
    exact_q1 and ``lp_margin`` from force_closure_lp, both on the primitive wrenches
    (``lp_margin`` is None when Q1 alone decided).
    With nonlinear cones ``q1`` is a lower bound of the cones' Q1 (the exact Q1 of
    inscribed pyramids, their points pulled INSCRIBED_PULL inwards, with a ray where the
    upper bound's plane touches each cone) and ``q1_upper`` an upper bound (the least
    ``disk_support`` met by ``_nonlinear_q1_upper``'s searches); with linearized cones
    ``q1`` is exact and ``q1_upper`` is None.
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
    """Reasons for every ray of ``inscribed_edges`` outside its contact's circular cone."""
    if len(inscribed_edges) != len(axes):
        raise InputError("inscribed_edges", f"need one array per contact ({len(axes)}), got "
                         f"{len(inscribed_edges)}")
    reasons = []
    for i, (rays, axis) in enumerate(zip(inscribed_edges, axes)):
        rays = finite_array(rays, f"inscribed_edges[{i}]", (None, 3))
        slack = _nonlinear_cone_violations(rays, np.tile(axis, (len(rays), 1)), mu)
        if np.any(slack > tol) or not np.all(np.linalg.norm(rays, axis=1) > 0):
            reasons.append(f"an inscribed edge of contact {i} is outside its friction cone")
    return reasons


def _cone_margin(direction, edges):
    """Return max t s.t. direction = E w, w_j >= t (t <= 1) in closed form, None if unproved.

    With w = t 1 + v, v >= 0: the largest t with direction - t s in cone(E), s the edges'
    sum. Upper bound: for any plane a (through two edges, a . e_j >= 0 for every edge),
    a . direction = sum_j w_j a . e_j >= t a . s, so t <= a . direction / a . s. Proof
    that the least such bound t* is reached: direction - t* s = alpha e_a + beta e_b on
    that plane's two edges with alpha, beta >= 0, i.e. weights w >= t*. When either
    fails (flat or wide cones, t* = 1) the LP decides.
    """
    first, second = np.triu_indices(len(edges), 1)
    planes = np.cross(edges[first], edges[second])
    total = edges.sum(axis=0)
    planes *= np.sign(planes @ total)[:, None]
    scale = np.linalg.norm(planes, axis=1)
    valid = (scale > 1e-9) & np.all(planes @ edges.T >= -1e-12 * scale[:, None], axis=1) \
        & (planes @ total > 1e-9 * scale)
    if not valid.any():
        return None
    bounds = np.where(valid, (planes @ direction) / np.where(valid, planes @ total, 1.0), np.inf)
    k = int(np.argmin(bounds))
    margin = bounds[k]
    if not margin < 1:
        return None
    pair = edges[[first[k], second[k]]]
    split, *_ = np.linalg.lstsq(pair.T, direction - margin * total, rcond=None)
    if split.min() < -1e-12 or \
            np.linalg.norm(split @ pair - direction + margin * total) > 1e-12:
        return None
    return float(margin)


def _linearized_cone_violations(forces, edges, tol):
    """How far each f_i is from a combination of its edges with every weight positive (eq. 14).

    Positive: the NNLS residual |E w - f| / |f| of the best nonnegative combination (f is
    outside the cone). Otherwise minus the largest t such that f / |f| = sum_j w_j e^j with
    every w_j >= t: negative iff f is in the cone's relative interior. t comes in closed
    form (``_cone_margin``) where it can be proved so; the other contacts' LPs share no
    variable, so one LP maximising the sum of their t gives every t its own maximum (a
    separable LP: HiGHS is set up once, not once per contact).
    """
    violations = np.zeros(len(forces))
    inside = []  # (contact, unit direction, edges) of forces within tol of their cone
    for i, (force, contact_edges) in enumerate(zip(forces, edges)):
        length = np.linalg.norm(force)
        if length == 0:
            continue  # at the apex, on the cone's boundary: violation 0
        direction = force / length
        margin = _cone_margin(direction, contact_edges)
        if margin is not None and margin >= 0:
            violations[i] = -margin  # inside the cone: its NNLS residual is 0
            continue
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


def _nonlinear_bounds(points, axes, mu, origin, edges, weight, frame_rotation):
    """Return (Q1 of the inscribed rays ``edges``, q1_upper or None, their wrenches).

    The rays gain one per cone where the upper bound's plane touches it, so that the
    lower bound's hull is tight where the upper bound's is (30 planned grasps: bracket
    1.3% wide at the median instead of 6%), added to the first hull rather than a hull
    built anew (``_refined_q1``); the wrenches returned are the unrefined ones.
    """
    wrenches = primitive_wrenches(points, edges, origin)
    q1, hull = _inscribed_q1(wrenches, weight, incremental=True)
    try:
        if not q1.value > 0:
            return q1, None, wrenches
        owners = np.repeat(np.arange(len(points)), [len(e) for e in edges])
        upper, touching = _nonlinear_q1_upper(points, axes, mu, origin, q1.directions, weight,
                                              frame_rotation, q1.offsets, hull, owners)
        refined = _refined_q1(hull, wrenches,
                              primitive_wrenches(points, touching[:, None], origin), weight)
    finally:
        if hull is not None:
            hull.close()
    if refined is not None:
        q1 = max(q1, refined, key=lambda q: q.value)
    return q1, upper, wrenches


def nonlinear_q1_bounds(points, normals, mu, torque_origin, weight=None, frame_rotation=None,
                        extra_edges=None):
    """Return (lower, upper) of the nonlinear cones' Q1 as ``verify_force_closure`` has them.

    For unit ``normals``; ``extra_edges`` (one (k, 3) array of unit rays in the cones per
    contact) join its Q1_CONE_EDGES-edge pyramids, bar those within 1e-9 of a pyramid's
    edge: for a grasp whose pyramids' edges are among those (cone_edges dividing
    Q1_CONE_EDGES), the bounds are then the verification's to the last bit. upper is None
    when lower <= 0.
    """
    tangents = object_tangents(normals, frame_rotation)
    edges = [linearized_cone_edges(a, mu, Q1_CONE_EDGES, t) for a, t in zip(normals, tangents)]
    if extra_edges is not None:
        edges = [np.vstack([e, extra[np.min(np.linalg.norm(extra[:, None] - e[None], axis=2),
                                            axis=1) > 1e-9]])
                 for e, extra in zip(edges, extra_edges)]
    q1, upper, _ = _nonlinear_bounds(points, normals, mu,
                                     finite_array(torque_origin, "torque_origin", (3,)), edges,
                                     weight, frame_rotation)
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
    bounds do not change when the object is rotated, and above by ``disk_support``; the
    lower bound is then raised by a ray in each cone where the upper bound's plane
    touches it.
    ``inscribed_edges`` (nonlinear cones only; one (k, 3) array per contact) adds rays of
    the caller's, each checked to lie in its circular cone, to those pyramids: any rays in
    the cones span a hull inside the cones' wrench hull, so the Q1 of the union is still
    a lower bound, and at least that of either set alone. ``weight`` is Q_w for Q1.
    ok requires G of rank 6 (eq. 8a), |G f| / sum |f_i| <= tol (eq. 8b), every force
    strictly inside its cone (violation < -tol, eq. 8c), unit normals, and the origin
    strictly inside the primitive wrench hull. The hull's facets (qhull's
    H-representation) give that and the exact Q1 together: Q1 > 0 is the origin strictly
    inside a full-dimensional hull. Only when
    Q1 is within LP_CROSS_CHECK_BELOW of the largest wrench, where qhull's round-off
    could matter, must the LP agree too (margin > tol, which with rank 6 alone proves
    force closure).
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
    grasp = grasp_map(points, torque_origin)
    imbalance = grasp @ forces.ravel()
    if gamma > 0:
        torsions = finite_array(torsions, "torsions", (count,))
        imbalance[3:] += torsions @ axes
        grasp = np.hstack([grasp, np.vstack([np.zeros((3, count)), axes.T])])
    rank = _rank(grasp)
    if rank < 6:
        reasons.append(f"grasp map G has rank {rank} < 6 (eq. 8a)")
    total = np.linalg.norm(forces, axis=1).sum()
    residual = float(np.linalg.norm(imbalance) / total) if total > 0 else np.inf
    if not residual <= tol:
        reasons.append(f"equilibrium residual |G f| / sum |f_i| = {residual:.3g} > {tol:g}"
                       " (eq. 8b)")

    nonlinear = edges is None
    if nonlinear:
        violations = _nonlinear_cone_violations(forces, axes, mu)
        tangents = object_tangents(axes, frame_rotation)
        edges = [linearized_cone_edges(a, mu, Q1_CONE_EDGES, t) for a, t in zip(axes, tangents)]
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
        origin = finite_array(torque_origin, "torque_origin", (3,))
        q1, q1_upper, wrenches = _nonlinear_bounds(points, axes, mu, origin, edges, weight,
                                                   frame_rotation)
    else:
        wrenches = primitive_wrenches(points, edges, torque_origin, axes, gamma)
        q1 = _inscribed_q1(wrenches, weight) if nonlinear else exact_q1(wrenches, weight)
    if q1.value <= 0:
        reasons.append(f"Q1 = {q1.value:.3g}: {q1.reason}")
    wrench_rank = _rank(wrenches)
    scale = np.linalg.norm(wrenches @ weight_root(weight), axis=1).max()
    margin = None
    if not q1.value > LP_CROSS_CHECK_BELOW * scale:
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
