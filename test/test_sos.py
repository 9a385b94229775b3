"""The SOS certificate (28a)-(28b): identities, bounds against the exact Q1, bad input."""

import numpy as np
import pytest

from grasp_bmi_ros.bmi import BilinearProgram, SemidefiniteRelaxation, evaluate
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.quality import (exact_q1, force_closure_lp, linearized_cone_edges,
                                         primitive_wrenches)
from grasp_bmi_ros.grasp.sos import (LINEAR_BASIS, QUADRATIC_BASIS, add_certificate,
                                     certified_radius, certifies,
                                     set_radius)

ORIGIN = np.zeros(3)
ROUND_OFF = 1e-6


def unit_rows(vectors):
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def equilateral_wrenches(mu=0.5, tangent=(0.0, 0.0, 1.0)):
    """3 contacts 120 degrees apart on the unit sphere's equator, pyramids turned alike."""
    angles = 2 * np.pi * np.arange(3) / 3
    points = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(3)])
    edges = [linearized_cone_edges(p, mu, 4, first_tangent=tangent) for p in points]
    return primitive_wrenches(points, edges, ORIGIN)


def random_force_closure_wrenches(seed, contacts=3, mu=0.5):
    rng = np.random.default_rng(seed)
    while True:
        points = unit_rows(rng.normal(size=(contacts, 3)))
        edges = [linearized_cone_edges(p, mu, 4, first_tangent=rng.normal(size=3))
                 for p in points]
        wrenches = primitive_wrenches(points, edges, ORIGIN)
        if force_closure_lp(wrenches) > 1e-4:
            return wrenches


def monomial_values(a, basis):
    return np.array([np.prod(a[list(monomial)]) for monomial in basis])


@pytest.mark.parametrize("seed", range(3))
def test_bound_is_positive_and_below_the_exact_q1_on_force_closure_grasps(seed):
    wrenches = random_force_closure_wrenches(seed)
    bound = certified_radius(wrenches)
    exact = exact_q1(wrenches).value
    assert bound.solver_status in ("Solved", "AlmostSolved")
    assert 0 < bound.radius <= exact + ROUND_OFF


def test_symmetric_grasp_has_a_gap_and_weights_are_honoured():
    wrenches = equilateral_wrenches()
    exact = exact_q1(wrenches).value
    bound = certified_radius(wrenches).radius
    assert exact == pytest.approx(0.230676, abs=1e-6)
    assert 0.9 * exact < bound < exact
    # Heavier torques shrink the ball along torques (Q1 grows): Q^-1 is what is passed.
    weight = np.diag([1.0, 1, 1, 4, 4, 4])
    weighted = certified_radius(wrenches, np.linalg.inv(weight)).radius
    assert bound < weighted <= exact_q1(wrenches, weight).value + ROUND_OFF


def test_fixed_radius_feasibility_agrees_with_the_largest_radius():
    wrenches = random_force_closure_wrenches(4)
    best = certified_radius(wrenches).radius
    assert certifies(wrenches, 0.8 * best) == "feasible"
    # Above the largest r Clarabel may prove infeasibility or fail to decide.
    assert certifies(wrenches, 1.2 * best) in ("infeasible", "failed")


def test_grasps_without_force_closure_get_no_positive_bound():
    points = unit_rows(np.column_stack([np.cos([0, 2, 4]), np.sin([0, 2, 4]), 2 * np.ones(3)]))
    wrenches = primitive_wrenches(points, [linearized_cone_edges(p, 0.5, 4) for p in points],
                                  ORIGIN)
    assert exact_q1(wrenches).value < 0
    assert certified_radius(wrenches).radius < 0


def solved_certificate(wrenches, constrain=None):
    program = BilinearProgram()
    certificate = add_certificate(program, wrenches, np.eye(6))
    if constrain is not None:
        constrain(program, certificate)
    program.set_cost(-certificate.radius)
    relaxation = SemidefiniteRelaxation(program)
    solution = relaxation.solve(relaxation.lift(program.cost)[0])
    assert solution.status == "feasible"
    return lambda e: evaluate(e, solution.z[:program.num_variables]), certificate


def test_the_solved_certificate_satisfies_identities_i_and_ii():
    wrenches = random_force_closure_wrenches(5)
    value, certificate = solved_certificate(wrenches)
    r = value([certificate.radius])[0]
    multipliers = value(certificate.multipliers)
    lagrange, gram = value(certificate.lagrange), value(certificate.gram)
    assert min(np.linalg.eigvalsh(h)[0] for h in multipliers) > -1e-7
    assert np.linalg.eigvalsh(gram)[0] > -1e-7
    for a in np.random.default_rng(0).normal(size=(5, 6)):
        m1, m2 = monomial_values(a, LINEAR_BASIS), monomial_values(a, QUADRATIC_BASIS)
        ellipsoid = a @ a - 1
        weights = np.array([m1 @ h @ m1 for h in multipliers])
        # (i) and (ii) as polynomials of a: they must hold at any a, not just |a| = 1.
        assert weights.sum() + lagrange[-1] * ellipsoid == pytest.approx(1.0, abs=1e-6)
        assert (-r - (lagrange[:-1] @ m2) * ellipsoid - weights @ (wrenches @ a)
                == pytest.approx(m2 @ gram @ m2, abs=1e-6 * (1 + a @ a) ** 2))


def test_constant_multipliers_cannot_certify_a_positive_radius():
    # The docstring's argument for L2 of degree 2: with constant L2_k the bound is <= 0.
    def constant(program, certificate):
        program.add_equality_constraint([h[p, q] for h in certificate.multipliers
                                         for p in range(7) for q in range(p, 7) if q > 0])

    value, certificate = solved_certificate(equilateral_wrenches(), constant)
    assert value([certificate.radius])[0] <= 1e-7


def test_set_radius_moves_a_fixed_radius_without_a_rebuild():
    # With r fixed, the largest margin of sigma's Gram matrix shrinks to 0 as r -> r*.
    wrenches = random_force_closure_wrenches(2)
    best = certified_radius(wrenches).radius
    program = BilinearProgram()
    certificate = add_certificate(program, wrenches, np.eye(6), radius=0.5 * best)
    (margin,) = program.new_variables(1, "margin")
    program.add_psd_constraint(certificate.gram - margin * np.eye(len(QUADRATIC_BASIS)))
    program.set_cost(-margin)
    relaxation = SemidefiniteRelaxation(program)
    cost = relaxation.lift(program.cost)[0]
    margins = []
    for fraction in (0.5, 0.9, 1.0):
        set_radius(relaxation, fraction * best)
        solution = relaxation.solve(cost)
        assert solution.status == "feasible"
        margins.append(-cost @ solution.z)
    assert margins[0] > margins[1] > 1e-4 > abs(margins[2])


@pytest.mark.parametrize("vertices, weight_inverse, field", [
    (np.zeros((4, 5)), None, "vertices"),
    ([[np.nan] * 6], None, "vertices"),
    (np.eye(6), -np.eye(6), "wrench_weights"),
    (np.eye(6), np.ones((3, 3)), "wrench_weights"),
])
def test_bad_input_names_the_field(vertices, weight_inverse, field):
    with pytest.raises(InputError) as error:
        certified_radius(vertices, weight_inverse)
    assert error.value.field == field
