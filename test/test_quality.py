"""Grasp map, friction cones, exact Q1 (Appendix), the LP test and verify_force_closure."""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.quality import (
    Q1_BRACKET, Q1_CONE_EDGES, balancing_weights, canonical_cone_edges, disk_support, exact_q1,
    force_closure_lp, grasp_map, linearized_cone_edges, object_tangents, primitive_wrenches,
    skew, verify_force_closure)

CROSS_POLYTOPE = np.vstack([np.eye(6), -np.eye(6)])
HYPERCUBE = np.array(list(itertools.product([-1.0, 1.0], repeat=6)))
ORIGIN = np.zeros(3)


def unit_rows(vectors):
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def equilateral(radius=1.0):
    angles = 2 * np.pi * np.arange(3) / 3
    return radius * np.column_stack([np.cos(angles), np.sin(angles), np.zeros(3)])


def random_grasp_wrenches(seed, contacts=4, mu=0.8, n_edges=6):
    """Primitive wrenches of random force-closure contacts on the unit sphere (by the LP)."""
    rng = np.random.default_rng(seed)
    while True:
        points = unit_rows(rng.normal(size=(contacts, 3)))
        edges = [linearized_cone_edges(point, mu, n_edges) for point in points]
        wrenches = primitive_wrenches(points, edges, ORIGIN)
        if force_closure_lp(wrenches) > 1e-6:
            return wrenches


def random_sphere_grasp(seed):
    """Random 4 force-closure contacts on the unit sphere (by the LP) and balanced forces."""
    rng = np.random.default_rng(seed)
    while True:
        points = unit_rows(rng.normal(size=(4, 3)))
        edges = [linearized_cone_edges(p, 0.8, 8) for p in points]
        margin, weights = balancing_weights(primitive_wrenches(points, edges, ORIGIN))
        if margin > 1e-6:
            return points, np.array([w @ e for w, e in zip(weights.reshape(4, 8), edges)])


def support_minimum(wrenches, weight_inverse, seed, samples=4000, starts=30):
    """Brute-force Q1 upper bound: min over a' Q_w^-1 a = 1 of max_k a . w_k (eq. 26-27).

    The ball {w' Q_w w <= r^2} has support r sqrt(a' Q_w^-1 a) in direction a, so it lies
    in the hull iff max_k a . w_k >= r on that ellipsoid of directions. Sampled
    directions, the best refined by SLSQP on the epigraph; every value is an upper bound.
    """
    directions = np.random.default_rng(seed).normal(size=(samples, 6))
    directions /= np.sqrt(np.einsum("ij,jk,ik->i", directions, weight_inverse,
                                    directions))[:, None]
    support = np.max(directions @ wrenches.T, axis=1)
    best = support.min()
    constraints = [
        {"type": "ineq", "fun": lambda x: x[6] - wrenches @ x[:6],
         "jac": lambda x: np.hstack([-wrenches, np.ones((len(wrenches), 1))])},
        {"type": "eq", "fun": lambda x: x[:6] @ weight_inverse @ x[:6] - 1,
         "jac": lambda x: np.append(2 * weight_inverse @ x[:6], 0.0)}]
    for start in directions[np.argsort(support)[:starts]]:
        result = minimize(lambda x: x[6], np.append(start, np.max(wrenches @ start)),
                          jac=lambda x: np.eye(7)[6], constraints=constraints,
                          method="SLSQP", options={"ftol": 1e-12, "maxiter": 200})
        direction = result.x[:6] / np.sqrt(result.x[:6] @ weight_inverse @ result.x[:6])
        best = min(best, np.max(wrenches @ direction))
    return best


def test_skew_and_grasp_map_match_cross_products():
    rng = np.random.default_rng(0)
    v, f = rng.normal(size=(2, 3))
    np.testing.assert_allclose(skew(v) @ f, np.cross(v, f))
    points, forces, origin = rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), rng.normal(size=3)
    grasp = grasp_map(points, origin)
    assert grasp.shape == (6, 12)
    np.testing.assert_allclose(grasp @ forces.ravel(),
                               np.hstack([forces.sum(axis=0),
                                          np.cross(points - origin, forces).sum(axis=0)]))


def test_cone_edges_are_unit_and_on_the_friction_cone():
    mu = 0.6
    canonical = canonical_cone_edges(mu, 5)
    np.testing.assert_allclose(canonical[0], [mu, 0, 1] / np.sqrt(1 + mu**2))
    np.testing.assert_allclose(np.linalg.norm(canonical, axis=1), 1.0)
    normal = unit_rows(np.array([[0.2, -0.9, 0.4]]))[0]
    for tangent in (None, [1.0, 0.0, 0.0]):
        edges = linearized_cone_edges(normal * 3, mu, 5, tangent)
        np.testing.assert_allclose(np.linalg.norm(edges, axis=1), 1.0)
        np.testing.assert_allclose(edges @ normal, 1 / np.sqrt(1 + mu**2))
        np.testing.assert_allclose(unit_rows(edges.mean(axis=0)[None])[0], normal, atol=1e-12)
    # e^0 leans towards the tangent's component orthogonal to the normal.
    lean = edges[0] - (edges[0] @ normal) * normal
    tangent = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    np.testing.assert_allclose(unit_rows(lean[None])[0], unit_rows(tangent[None])[0])
    down = linearized_cone_edges([0.0, 0.0, -1.0], mu, 4)
    np.testing.assert_allclose(down[:, 2], -1 / np.sqrt(1 + mu**2))


@pytest.mark.parametrize("call, field", [
    (lambda: canonical_cone_edges(-0.1, 4), "mu"),
    (lambda: canonical_cone_edges(0.5, 2), "n_edges"),
    (lambda: canonical_cone_edges(0.5, 4.0), "n_edges"),
    (lambda: linearized_cone_edges([0, 0, 0], 0.5, 4), "normal"),
    (lambda: linearized_cone_edges([0, 0, 1], 0.5, 4, [0, 0, 2]), "first_tangent"),
    (lambda: exact_q1(np.zeros((5, 3))), "wrenches"),
    (lambda: exact_q1(CROSS_POLYTOPE, np.eye(5)), "wrench_weights"),
    (lambda: exact_q1(CROSS_POLYTOPE, np.triu(np.ones((6, 6)))), "wrench_weights"),
    (lambda: exact_q1(CROSS_POLYTOPE, -np.eye(6)), "wrench_weights"),
    (lambda: exact_q1(CROSS_POLYTOPE, np.diag([1, 1, 1, 1, 1, 0.0])), "wrench_weights"),
    (lambda: force_closure_lp(np.zeros((0, 6))), "wrenches"),
    (lambda: primitive_wrenches(equilateral(), [np.eye(3)], ORIGIN), "edges"),
    (lambda: verify_force_closure(equilateral(), equilateral()[:2], equilateral(), 0.5,
                                  ORIGIN), "normals"),
    (lambda: verify_force_closure(equilateral(), np.zeros((3, 3)), equilateral(), 0.5,
                                  ORIGIN), "normals"),
    (lambda: verify_force_closure(equilateral(), equilateral(), equilateral(), "a",
                                  ORIGIN), "mu"),
    (lambda: verify_force_closure(equilateral(), equilateral(), equilateral(), 0.5,
                                  [0, 0]), "torque_origin"),
])
def test_bad_input_names_the_field(call, field):
    with pytest.raises(InputError) as error:
        call()
    assert error.value.field == field


def test_primitive_wrenches_rows():
    points = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    edges = [np.eye(3)[:2], np.eye(3)[2:]]
    origin = np.array([0.0, 0.0, 1.0])
    wrenches = primitive_wrenches(points, edges, origin)
    np.testing.assert_allclose(wrenches, [[1, 0, 0, 0, -1, 0], [0, 1, 0, 1, 0, 1],
                                          [0, 0, 1, 2, 0, 0]])


def test_q1_of_hand_computable_hulls():
    # Cross-polytope |w|_1 <= 1: facets s . w <= 1 over sign vectors s, at 1/sqrt(6).
    assert exact_q1(CROSS_POLYTOPE).value == pytest.approx(1 / np.sqrt(6))
    assert exact_q1(HYPERCUBE).value == pytest.approx(1.0)
    # Weighted: b / sqrt(a' Q^-1 a) for a = s (cross-polytope) or a = e_k (cube).
    q = np.array([1.0, 2.0, 3.0, 0.5, 4.0, 9.0])
    assert exact_q1(CROSS_POLYTOPE, np.diag(q)).value == pytest.approx(1 / np.sqrt(np.sum(1 / q)))
    assert exact_q1(HYPERCUBE, np.diag(q)).value == pytest.approx(np.sqrt(q.min()))
    # The metric scales with the wrenches and does not depend on their order or repeats.
    assert exact_q1(3 * HYPERCUBE[::-1]).value == pytest.approx(3.0)
    assert exact_q1(np.vstack([CROSS_POLYTOPE, 0.1 * CROSS_POLYTOPE])).value == pytest.approx(
        1 / np.sqrt(6))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_q1_matches_the_brute_force_support_function(seed):
    wrenches = random_grasp_wrenches(seed)
    q1 = exact_q1(wrenches)
    assert q1.value > 0 and q1.reason == ""
    upper = support_minimum(wrenches, np.eye(6), seed)
    assert q1.value <= upper + 1e-9
    assert upper == pytest.approx(q1.value, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1])
def test_weighted_q1_matches_brute_force_and_the_appendix_formula(seed):
    wrenches = random_grasp_wrenches(seed)
    root = np.random.default_rng(10 + seed).normal(size=(6, 6))
    weight = root @ root.T + 0.5 * np.eye(6)
    q1 = exact_q1(wrenches, weight)
    inverse = np.linalg.inv(weight)
    upper = support_minimum(wrenches, inverse, seed)
    assert q1.value <= upper + 1e-9
    assert upper == pytest.approx(q1.value, rel=1e-6)
    # The Appendix directly: H-representation of conv(w) itself, then b / sqrt(a' Q^-1 a).
    equations = ConvexHull(wrenches).equations
    normals, offsets = equations[:, :6], -equations[:, 6]
    appendix = np.min(offsets / np.sqrt(np.einsum("ij,jk,ik->i", normals, inverse, normals)))
    assert q1.value == pytest.approx(appendix, rel=1e-9)
    assert q1.value != pytest.approx(exact_q1(wrenches).value, rel=1e-3)


def test_q1_of_hulls_that_do_not_hold_the_origin_inside():
    flat = exact_q1(CROSS_POLYTOPE[np.arange(12) % 6 != 5])
    assert flat.value == 0.0 and flat.reason == "wrenches span only rank 5"
    shifted = CROSS_POLYTOPE + [2.0, 0, 0, 0, 0, 0]
    outside = exact_q1(shifted)
    assert outside.value < 0 and outside.reason == "origin outside the wrench hull"
    # A flat hull on a hyperplane that misses the origin spans rank 6 all the same.
    spread = np.vstack([np.eye(5), -np.eye(5), np.ones(5), np.zeros(5)])
    on_plane = np.hstack([np.ones((12, 1)), spread])
    affine = exact_q1(on_plane)
    assert affine.value <= 0 and "outside" in affine.reason and "flat" in affine.reason
    boundary = exact_q1(HYPERCUBE + [1.0, 0, 0, 0, 0, 0])
    assert boundary.value == 0.0 and "boundary" in boundary.reason


def test_lp_margin_agrees_with_qhull():
    # By symmetry the best convex combination of the 12 wrenches gives each 1/12.
    assert force_closure_lp(CROSS_POLYTOPE) == pytest.approx(1 / 12)
    assert force_closure_lp(CROSS_POLYTOPE + [2.0, 0, 0, 0, 0, 0]) < 0
    assert force_closure_lp(HYPERCUBE + [1.0, 0, 0, 0, 0, 0]) == pytest.approx(0, abs=1e-9)
    rng = np.random.default_rng(7)
    signs = []
    for _ in range(20):
        wrenches = rng.normal(size=(20, 6)) + rng.uniform(0, 1.5) * rng.normal(size=6)
        signs.append((exact_q1(wrenches).value > 0, force_closure_lp(wrenches) > 1e-9))
        assert signs[-1][0] == signs[-1][1]
    assert len(set(signs)) == 2, "the sample should hold hulls with and without the origin"


def test_equilateral_grasp_on_a_sphere_is_force_closure():
    points = equilateral()
    check = verify_force_closure(points, points, points, 0.5, ORIGIN)
    assert check.ok and check.reasons == []
    assert check.rank == 6
    assert check.equilibrium_residual < 1e-12
    assert check.worst_cone_violation == pytest.approx(1 / np.sqrt(1.25) - 1)
    # Q1 is far above qhull's round-off: the hull decides, the LP is not run.
    assert check.q1 > 0 and check.lp_margin is None and check.q1_reason == ""
    # The cuts only add rays to the Q1_CONE_EDGES-edge pyramids: Q1 grows from theirs
    # (bar the pull) towards the nonlinear cone's.
    pyramids = primitive_wrenches(points, [linearized_cone_edges(p, 0.5, Q1_CONE_EDGES, t)
                                           for p, t in zip(points, object_tangents(points, None))],
                                  ORIGIN)
    assert exact_q1(pyramids).value * (1 - 1e-6) < check.q1 < check.q1_upper
    edges = [linearized_cone_edges(p, 0.5, 6) for p in points]
    linearized = verify_force_closure(points, points, points, 0.5, ORIGIN, edges=edges)
    assert linearized.ok
    assert linearized.q1 == pytest.approx(exact_q1(primitive_wrenches(points, edges,
                                                                      ORIGIN)).value)
    # Torques about another origin change Q1 but not force closure.
    assert verify_force_closure(points + 5, points, points, 0.5, [5.0, 5.0, 5.0]).q1 \
        == pytest.approx(check.q1)
    assert verify_force_closure(points, points, points, 0.5, [0.3, 0.0, 0.0]).ok


def test_lp_cross_checks_qhull_near_the_boundary(monkeypatch):
    import grasp_bmi_ros.grasp.quality as quality
    points = equilateral()
    # Every Q1 below the largest wrench counts as near the boundary: the LP must run.
    monkeypatch.setattr(quality, "LP_CROSS_CHECK_BELOW", 1.0)
    check = verify_force_closure(points, points, points, 0.5, ORIGIN)
    assert check.ok and check.lp_margin > 0


def test_two_antipodal_contacts_are_not_force_closure():
    points = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    check = verify_force_closure(points, points, points, 0.5, ORIGIN)
    assert not check.ok
    assert check.rank == 5
    assert any("rank 5" in reason for reason in check.reasons)
    assert check.q1 <= 0 and check.q1_reason == "wrenches span only rank 5"
    # The origin is inside the flat hull (relative interior): only the rank says no.
    assert check.lp_margin > 0 and not any("disagree" in reason for reason in check.reasons)


def test_contacts_on_one_side_fail_both_hull_tests():
    points = unit_rows(equilateral() + [0.0, 0.0, 2.0])
    check = verify_force_closure(points, points, points, 0.5, ORIGIN)
    assert check.rank == 6 and check.q1 < 0 and check.q1_reason == "origin outside the wrench hull"
    assert check.lp_margin < 0 and any(reason.startswith("LP margin") for reason in check.reasons)


def test_frictionless_contacts_are_not_force_closure():
    points = equilateral()
    check = verify_force_closure(points, points, points, 0.0, ORIGIN)
    assert not check.ok
    assert check.rank == 6  # G has full rank; the frictionless cones are what fail
    assert check.q1 <= 0 and "rank" in check.q1_reason
    assert any("friction cone" in reason for reason in check.reasons)
    assert not any("disagree" in reason for reason in check.reasons)


def test_planted_cone_violations_are_caught():
    points = equilateral()
    forces = points.copy()
    # Contact 1 also pushes along z, 60 degrees off its normal: outside a mu = 0.5 cone.
    forces[1] += [0.0, 0.0, np.sqrt(3)]
    forces[2] -= [0.0, 0.0, np.sqrt(3)]
    check = verify_force_closure(points, points, forces, 0.5, ORIGIN)
    assert not check.ok
    assert check.worst_cone_violation == pytest.approx(1 / np.sqrt(1.25) - 0.5)
    assert [reason.split(" is ")[0] for reason in check.reasons
            if reason.startswith("force")] == ["force 1", "force 2"]
    edges = [linearized_cone_edges(p, 0.5, 4) for p in points]
    linearized = verify_force_closure(points, points, forces, 0.5, ORIGIN, edges=edges)
    assert not linearized.ok and linearized.worst_cone_violation > 1e-3
    # Pulling instead of pushing violates the cone; flipping normals as well is fine again.
    pulling = verify_force_closure(points, points, -points, 0.5, ORIGIN)
    assert not pulling.ok and pulling.worst_cone_violation == pytest.approx(1 / np.sqrt(1.25) + 1)
    assert verify_force_closure(points, -points, -points, 0.5, ORIGIN).ok
    # Along an edge: in the cone but on its boundary, so not strictly inside (eq. 14).
    on_edge = np.vstack([edges[0][0], points[1:]])
    boundary = verify_force_closure(points, points, on_edge, 0.5, ORIGIN, edges=edges)
    assert any(reason.startswith("force 0") for reason in boundary.reasons)


def test_non_unit_normals_and_zero_forces_fail_with_reasons():
    points = equilateral()
    check = verify_force_closure(points, 2 * points, points, 0.5, ORIGIN)
    assert not check.ok and check.reasons[0].startswith("normal 0 is not unit length")
    assert check.q1 > 0  # the cones themselves are still right
    still = verify_force_closure(points, points, np.zeros((3, 3)), 0.5, ORIGIN)
    assert not still.ok and np.isinf(still.equilibrium_residual)


def test_weight_changes_q1_but_not_the_verdict():
    points = equilateral()
    plain = verify_force_closure(points, points, points, 0.5, ORIGIN)
    heavy = verify_force_closure(points, points, points, 0.5, ORIGIN,
                                 weight=np.diag([1, 1, 1, 100, 100, 100.0]))
    # Heavier torque weights shrink the ball w' Q_w w <= r^2 along torques: r grows.
    assert heavy.ok and heavy.q1 > plain.q1


def tetrahedral_grasp():
    """Four contacts on the unit sphere, forces along the normals: force closure at mu 0.5."""
    points = unit_rows(np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]))
    return points, points, points


@pytest.mark.parametrize("seed", range(3))
def test_nonlinear_cone_q1_turns_with_the_object(seed):
    # The same grasp on an object turned by a random rotation: the pyramids are fixed in
    # the object's frame, so q1 is the same to round-off, and the upper bound's local
    # search (run in that frame too) to its tolerance.
    points, normals, forces = tetrahedral_grasp()
    rotation = Rotation.random(random_state=seed).as_matrix()
    still = verify_force_closure(points, normals, forces, 0.5, ORIGIN)
    turned = verify_force_closure(points @ rotation.T, normals @ rotation.T,
                                  forces @ rotation.T, 0.5, ORIGIN, frame_rotation=rotation)
    assert still.ok and turned.ok
    assert turned.q1 == pytest.approx(still.q1, rel=1e-9, abs=0)
    assert turned.q1_upper == pytest.approx(still.q1_upper, rel=1e-6)
    assert still.q1 < still.q1_upper and turned.q1 < turned.q1_upper


def test_nonlinear_cone_q1_bounds_hold_the_circular_cone_tightly():
    # Inscribed pyramids of 4x as many edges are below the upper bound: they approach the
    # circular cone from inside.
    points, normals, forces = tetrahedral_grasp()
    check = verify_force_closure(points, normals, forces, 0.5, ORIGIN)
    tangents = object_tangents(normals, None)
    finer = [linearized_cone_edges(n, 0.5, 4 * Q1_CONE_EDGES, t)
             for n, t in zip(normals, tangents)]
    nearer = exact_q1(primitive_wrenches(points, finer, ORIGIN)).value
    assert nearer < check.q1_upper
    # Its symmetry ties a dozen nearest facets: Q1_CUTS rounds of cuts leave the bracket
    # under 4% wide here (on planned grasps within Q1_BRACKET).
    assert check.q1 < check.q1_upper < 1.04 * check.q1
    edges = [linearized_cone_edges(n, 0.5, 4) for n in normals]
    assert verify_force_closure(points, normals, forces, 0.5, ORIGIN, edges=edges).q1_upper \
        is None


def test_disk_support_is_the_support_of_the_cones_unit_force_disks():
    rng = np.random.default_rng(3)
    points, normals, mu = rng.normal(size=(3, 3)), unit_rows(rng.normal(size=(3, 3))), 0.7
    directions = rng.normal(size=(5, 6))
    # Brute force: many forces on each disk's rim (its support is attained there).
    rims = [linearized_cone_edges(n, mu, 720) for n in normals]
    wrenches = primitive_wrenches(points, rims, ORIGIN)
    assert np.allclose(disk_support(points, normals, mu, ORIGIN, directions),
                       np.max(directions @ wrenches.T, axis=1), rtol=1e-4)


def test_one_lp_for_every_cone_gives_each_force_its_own_margin():
    # The contacts' cone margins share one separable LP; each must equal the margin of
    # its own LP (max t: f / |f| = E w, w_j >= t, t <= 1), and a force outside its cone
    # keeps its NNLS residual.
    from scipy.optimize import linprog

    from grasp_bmi_ros.grasp.quality import _linearized_cone_violations

    rng = np.random.default_rng(4)
    edges = [linearized_cone_edges(rng.normal(size=3), 0.5, int(k)) for k in (3, 4, 6, 8)]
    forces = np.array([e.T @ rng.uniform(0.1, 1.0, len(e)) for e in edges])
    forces[2] = -forces[2]  # outside its cone
    violations = _linearized_cone_violations(forces, edges, 1e-6)
    for i in (0, 1, 3):
        count = len(edges[i])
        alone = linprog(np.append(np.zeros(count), -1.0),
                        A_ub=np.hstack([-np.eye(count), np.ones((count, 1))]),
                        b_ub=np.zeros(count), A_eq=np.hstack([edges[i].T, np.zeros((3, 1))]),
                        b_eq=forces[i] / np.linalg.norm(forces[i]),
                        bounds=[(None, None)] * count + [(None, 1.0)])
        assert violations[i] == pytest.approx(alone.fun, abs=1e-9) and violations[i] < 0
    assert violations[2] > 0.1


@pytest.mark.parametrize("count", [3, 4, 6])
def test_closed_form_cone_margin_equals_the_lp(count):
    # max t: d = E w, w_j >= t (t <= 1), by the edge-pair planes and their proof, against
    # HiGHS on the LP itself; forces inside, near the boundary and outside.
    from scipy.optimize import linprog

    from grasp_bmi_ros.grasp.quality import _cone_margins

    rng = np.random.default_rng(count)
    for trial in range(20):
        edges = linearized_cone_edges(rng.normal(size=3), rng.uniform(0.2, 1.5), count,
                                      rng.normal(size=3))
        weights = rng.uniform(-0.3, 1.0, count) if trial % 2 else rng.uniform(0, 1, count)
        direction = unit_rows((weights @ edges)[None])[0]
        alone = linprog(np.append(np.zeros(count), -1.0),
                        A_ub=np.hstack([-np.eye(count), np.ones((count, 1))]),
                        b_ub=np.zeros(count), A_eq=np.hstack([edges.T, np.zeros((3, 1))]),
                        b_eq=direction, bounds=[(None, None)] * count + [(None, 1.0)])
        margin = _cone_margins(direction[None], edges[None])[0]
        assert margin is not None and margin == pytest.approx(-alone.fun, abs=1e-9)
    # A frictionless cone (every edge the normal) is flat: left to the LP.
    flat = np.tile([0.0, 0.0, 1.0], (1, 4, 1))
    assert np.isnan(_cone_margins(np.array([[0.0, 0.0, 1.0]]), flat)[0])


def test_pulled_hull_q1_is_just_below_the_exact_one():
    from grasp_bmi_ros.grasp.quality import INSCRIBED_PULL, _inscribed_q1

    for seed in range(3):
        wrenches = random_grasp_wrenches(seed, n_edges=8)
        exact = exact_q1(wrenches).value
        pulled = _inscribed_q1(wrenches, None).value
        assert exact * (1 - 10 * INSCRIBED_PULL) <= pulled <= exact


def support_ratio_searches(points, normals, mu, weight_inverse, starts):
    """Least disk support over d' Q_w^-1 d = 1 met by SLSQP from each of ``starts`` (k, 6).

    Independent of the package's searches: the epigraph min t, t >= support_n(d) for each
    contact n (cos(t) (g . c) + sin(t) |g - (g . c) c| with g = d_f + d_tau x x_n), on the
    ellipsoid; every value met is an upper bound of the circular cones' Q1.
    """
    scale = 1 / np.sqrt(1 + mu**2)

    def contact_supports(d):
        g = d[:3] + np.cross(d[3:], points)
        along = np.sum(g * normals, axis=1)
        across = np.sqrt(np.maximum(np.sum(g * g, axis=1) - along**2, 0.0))
        return scale * (along + mu * across)

    constraints = [{"type": "ineq", "fun": lambda x: x[6] - contact_supports(x[:6])},
                   {"type": "eq", "fun": lambda x: x[:6] @ weight_inverse @ x[:6] - 1}]
    best = np.inf
    for start in starts:
        start = start / np.sqrt(start @ weight_inverse @ start)
        result = minimize(lambda x: x[6], np.append(start, contact_supports(start).max()),
                          constraints=constraints, method="SLSQP",
                          options={"ftol": 1e-12, "maxiter": 200})
        d = result.x[:6] / np.sqrt(result.x[:6] @ weight_inverse @ result.x[:6])
        best = min(best, contact_supports(d).max(), contact_supports(start).max())
    return best


@pytest.mark.parametrize("seed", range(4))
def test_nonlinear_bracket_holds_dense_inscribed_and_sampled_bounds(seed):
    # Random 4-contact force-closure grasps on a sphere (balanced by the LP weights): the
    # lower bound is below every support sampled on the ellipsoid d' Q_w^-1 d = 1 and the
    # least that 8 SLSQP searches find (each an upper bound of the cones' Q1), the upper
    # bound above the exact Q1 of 16-edge inscribed pyramids (a lower bound), and the
    # cutting-plane loop closes the bracket to Q1_BRACKET.
    rng = np.random.default_rng(20 + seed)
    mu = 0.6
    while True:
        points = unit_rows(rng.normal(size=(4, 3)))
        edges = [linearized_cone_edges(p, mu, 8) for p in points]
        margin, weights = balancing_weights(primitive_wrenches(points, edges, ORIGIN))
        if margin > 1e-3:
            break
    forces = np.array([w @ e for w, e in zip(weights.reshape(4, 8), edges)])
    root = rng.normal(size=(6, 6))
    weight = None if seed % 2 else root @ root.T + np.eye(6)
    check = verify_force_closure(points, points, forces, mu, ORIGIN, weight=weight)
    assert check.ok and 0 < check.q1 < check.q1_upper
    inverse = np.eye(6) if weight is None else np.linalg.inv(weight)
    directions = rng.normal(size=(20000, 6))
    directions /= np.sqrt(np.einsum("ij,jk,ik->i", directions, inverse, directions))[:, None]
    assert check.q1 <= disk_support(points, points, mu, ORIGIN, directions).min()
    assert check.q1_upper <= check.q1 * (1 + Q1_BRACKET)
    searched = support_ratio_searches(points, points, mu, inverse, rng.normal(size=(8, 6)))
    assert check.q1 <= searched and check.q1_upper <= searched * (1 + Q1_BRACKET)
    dense = [linearized_cone_edges(p, mu, 16, rng.normal(size=3)) for p in points]
    assert exact_q1(primitive_wrenches(points, dense, ORIGIN), weight).value <= check.q1_upper
    # Circumscribed 24-edge pyramids, cut at the same height: their hull holds the disks',
    # so its exact Q1 is an upper bound too, taken at every direction at once.
    wide = mu / np.cos(np.pi / 24)
    outer = [linearized_cone_edges(p, wide, 24, rng.normal(size=3))
             * np.sqrt((1 + wide**2) / (1 + mu**2)) for p in points]
    assert check.q1 <= exact_q1(primitive_wrenches(points, outer, ORIGIN), weight).value
    # Never below the Q1_CONE_EDGES-edge pyramids' own exact Q1 (bar the pull).
    fixed = [linearized_cone_edges(p, mu, Q1_CONE_EDGES, t)
             for p, t in zip(points, object_tangents(points, None))]
    assert check.q1 >= exact_q1(primitive_wrenches(points, fixed, ORIGIN), weight).value \
        * (1 - 1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_cut_points_added_to_the_hull_give_the_q1_of_a_hull_built_anew(seed):
    # The loop adds rim points to qhull's open hull of the pyramids: its lower bound is
    # the Q1 of the hull of every point it returns, pulled as that hull's were, built
    # anew; the cut points lie on the rims of the cones (unit forces at atan(mu)).
    from grasp_bmi_ros.grasp.quality import _nonlinear_bounds, _pulled, _pyramids

    rng = np.random.default_rng(seed)
    mu = 0.6
    while True:
        points = unit_rows(rng.normal(size=(4, 3)))
        edges = _pyramids(points, object_tangents(points, None), mu, Q1_CONE_EDGES)
        if exact_q1(primitive_wrenches(points, list(edges), ORIGIN)).value > 0:
            break
    root = rng.normal(size=(6, 6))
    weight = None if seed == 0 else root @ root.T / 6 + np.eye(6)
    q1, upper, wrenches = _nonlinear_bounds(points, points, mu, ORIGIN, list(edges), weight)
    first = len(points) * Q1_CONE_EDGES
    assert len(wrenches) > first  # it cut
    forces = wrenches[first:, :3]
    contacts = [np.flatnonzero(np.all(np.isclose(np.cross(points, f[None]), wrench[3:]),
                                      axis=1)) for f, wrench in zip(forces, wrenches[first:])]
    assert all(len(c) == 1 for c in contacts)
    assert np.allclose(np.linalg.norm(forces, axis=1), 1)
    assert np.allclose(np.sum(forces * points[np.concatenate(contacts)], axis=1),
                       1 / np.sqrt(1 + mu**2))
    anew = exact_q1(_pulled(wrenches, wrenches[:first].mean(axis=0)), weight).value
    assert q1.value == pytest.approx(anew, rel=1e-9)
    assert exact_q1(primitive_wrenches(points, list(edges), ORIGIN), weight).value \
        * (1 - 1e-6) <= q1.value < upper


def test_a_first_hull_without_the_origin_is_cut_until_it_holds_it():
    # Four contacts whose 4-edge pyramids miss the origin while the circular cones hold
    # it: the cuts find force closure (and the bracket) without the LP.
    rng = np.random.default_rng(0)
    while True:  # ~20 draws
        points = unit_rows(rng.normal(size=(4, 3)))
        coarse = [linearized_cone_edges(p, 0.3, Q1_CONE_EDGES, t)
                  for p, t in zip(points, object_tangents(points, None))]
        if exact_q1(primitive_wrenches(points, coarse, ORIGIN)).value > 0:
            continue
        fine = [linearized_cone_edges(p, 0.3, 32) for p in points]
        margin, weights = balancing_weights(primitive_wrenches(points, fine, ORIGIN))
        if margin > 1e-4:
            break
    forces = np.array([w @ e for w, e in zip(weights.reshape(4, 32), fine)])
    check = verify_force_closure(points, points, forces, 0.3, ORIGIN)
    assert check.ok and check.lp_margin is None and 0 < check.q1 < check.q1_upper


def test_hull_has_convexhulls_facets_to_the_bit_also_after_adding_points():
    from grasp_bmi_ros.grasp.quality import _Hull

    rng = np.random.default_rng(5)
    points = rng.normal(size=(30, 6))
    assert np.array_equal(_Hull(points).equations, ConvexHull(points).equations)
    ours, theirs = _Hull(points[:16], incremental=True), ConvexHull(points[:16], incremental=True)
    for first in range(16, 30, 3):
        ours.add_points(points[first:first + 3])
        theirs.add_points(points[first:first + 3])
        assert np.array_equal(ours.equations, theirs.equations)
    ours.close()
    theirs.close()
    ours.close()  # closing twice is harmless (the loop's finally after a failure)
    in_3d = rng.normal(size=(12, 3))  # below 5-D ConvexHull runs qhull without Qx
    assert np.array_equal(_Hull(in_3d).equations, ConvexHull(in_3d).equations)


@pytest.mark.parametrize("weighted", [False, True])
def test_bisector_support_is_the_least_disk_support_between_facet_normals(weighted):
    from grasp_bmi_ros.grasp.quality import _IDENTITY, _bisector_support, _DiskSupport, weight_root

    rng = np.random.default_rng(6)
    points, mu = unit_rows(rng.normal(size=(4, 3))), 0.6
    root = rng.normal(size=(6, 6))
    weight = root @ root.T + np.eye(6) if weighted else None
    root = weight_root(weight)
    assert (root is _IDENTITY) != weighted
    support = _DiskSupport(points, points, mu, ORIGIN)
    normals = unit_rows(rng.normal(size=(4, 6)))
    expected = min(disk_support(points, points, mu, ORIGIN,
                                (unit_rows((normals[i] + normals[j])[None]) @ root))[0]
                   for i, j in itertools.combinations(range(4), 2))
    assert _bisector_support(support, normals, root) == pytest.approx(expected, rel=1e-12)
    assert _bisector_support(support, normals[:1], root) == np.inf
    # Opposite normals have no bisector: the others' remain.
    opposite = np.vstack([normals[:2], -normals[:1]])
    assert np.isfinite(_bisector_support(support, opposite, root))


def ellipsoid_contacts(rng):
    """Random points and outward unit normals on the ellipsoid x'diag(1, 1/4, 1/9)x = 1."""
    axes = np.array([1.0, 2.0, 3.0])
    points = axes * unit_rows(rng.normal(size=(4, 3)))
    return points, unit_rows(points / axes**2)


def cylinder_contacts(rng):
    """Random points on a cylinder's side (radius 1, |z| <= 1) and one on a cap."""
    angles = rng.uniform(0, 2 * np.pi, 3)
    side = np.column_stack([np.cos(angles), np.sin(angles), rng.uniform(-1, 1, 3)])
    cap = np.append(rng.uniform(-0.5, 0.5, 2), rng.choice([-1.0, 1.0]))
    normals = np.vstack([side * [1, 1, 0], [0, 0, cap[2]]])
    return np.vstack([side, cap]), normals


@pytest.mark.parametrize("shape, seed", [(ellipsoid_contacts, 0), (ellipsoid_contacts, 1),
                                         (cylinder_contacts, 0), (cylinder_contacts, 1)])
def test_nonlinear_bracket_holds_the_q1_of_a_turned_ellipsoid_and_a_cylinder(shape, seed):
    # Force-closure grasps (the LP's weights balance them) on a turned ellipsoid and a
    # cylinder (side and cap): the lower bound is below the least support of 20000
    # sampled directions and of SLSQP searches (each an upper bound of the cones' Q1),
    # the upper bound above the exact Q1 of 24-edge inscribed pyramids (a lower bound),
    # and the bracket closes to Q1_BRACKET.
    rng = np.random.default_rng(40 + seed)
    mu, rotation = 0.5, Rotation.random(random_state=seed).as_matrix()
    while True:
        points, normals = shape(rng)
        points, normals = points @ rotation.T, normals @ rotation.T
        edges = [linearized_cone_edges(n, mu, 8) for n in normals]
        margin, weights = balancing_weights(primitive_wrenches(points, edges, ORIGIN))
        if margin > 1e-3:
            break
    forces = np.array([w @ e for w, e in zip(weights.reshape(4, 8), edges)])
    check = verify_force_closure(points, normals, forces, mu, ORIGIN, frame_rotation=rotation)
    assert check.ok and 0 < check.q1 <= check.q1_upper <= check.q1 * (1 + Q1_BRACKET)
    directions = unit_rows(rng.normal(size=(20000, 6)))
    assert check.q1 <= disk_support(points, normals, mu, ORIGIN, directions).min()
    searched = support_ratio_searches(points, normals, mu, np.eye(6), rng.normal(size=(8, 6)))
    assert check.q1 <= searched and check.q1_upper <= searched * (1 + Q1_BRACKET)
    dense = [linearized_cone_edges(n, mu, 24, rng.normal(size=3)) for n in normals]
    assert exact_q1(primitive_wrenches(points, dense, ORIGIN)).value <= check.q1_upper
