"""The BMI engine on small problems with known answers (no grasps involved)."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import worst_violation

from grasp_bmi_ros.bmi import (BilinearProgram, DegreeError, SemidefiniteRelaxation,
                               SequentialSdpOptions, dot, solve_bmi)
from grasp_bmi_ros.bmi.linearization import complete, first_order, linearize, residual, restore
from grasp_bmi_ros.bmi.polish import Polisher, polisher_for


def circle_program(product):
    """x^2 + y^2 = 1 and x y = product: feasible iff |product| <= 1/2."""
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_equality_constraint([dot(x, x) - 1.0, x[0] * x[1] - product])
    return program, x


def test_feasible_bmi_converges_to_a_solution():
    program, x = circle_program(0.4)
    result = solve_bmi(program)
    assert result.status == "converged"
    value = result.value(x)
    assert value @ value == pytest.approx(1.0, abs=1e-5)
    assert value[0] * value[1] == pytest.approx(0.4, abs=1e-5)
    assert result.sdp_calls == 1 + len(result.rank_residuals)
    assert result.build_seconds > 0 and result.solver_seconds > 0


def test_infeasible_relaxation_is_reported_with_a_checked_certificate():
    # trace(X) = 1 with X_01 = 0.6 cannot be PSD: the relaxation itself is infeasible.
    program, _ = circle_program(0.6)
    result = solve_bmi(program)
    assert result.status == "infeasible"
    assert result.infeasibility_certified
    assert result.sdp_calls == 1


def test_a_solver_panic_is_a_failed_sdp_and_the_next_one_runs_on_a_new_solver():
    # pyo3 raises a Rust panic as a BaseException that is no Exception; afterwards that
    # Clarabel solver panics on every call.
    class Panic(BaseException):
        pass

    program, _ = circle_program(0.4)
    relaxation = SemidefiniteRelaxation(program)
    cost = relaxation.lift(program.cost)[0]

    class PanickingSolver:
        def update(self, **_):
            pass

        def solve(self):
            raise Panic("called `Option::unwrap()` on a `None` value")

    relaxation._solver = PanickingSolver()
    failed = relaxation.solve(cost)
    assert failed.status == "failed" and "panicked" in failed.solver_status
    assert relaxation.solve(cost).status == "feasible"


def test_infeasible_bmi_whose_relaxation_is_feasible_is_never_converged():
    # x in {-1, 1}^3 (x_i^2 = 1) with x0 x1 = x1 x2 = x0 x2 = -1 has no solution, but its
    # relaxation does (X = 1.5 I - 0.5 11' is PSD with unit diagonal).
    program = BilinearProgram()
    x = program.new_variables(3, "x")
    program.add_equality_constraint([x[i] * x[i] - 1.0 for i in range(3)])
    program.add_equality_constraint([x[0] * x[1] + 0.5, x[1] * x[2] + 0.5, x[0] * x[2] + 0.5])
    result = solve_bmi(program, SequentialSdpOptions(max_iterations=15))
    assert result.status == "not_converged"
    assert len(result.rank_residuals) == 15


def test_rank_residual_is_lemma_1s_t_k_and_stays_nonnegative():
    program, _ = circle_program(0.3)
    result = solve_bmi(program, SequentialSdpOptions(randomize=True, seed=3))
    assert all(t >= -1e-7 for t in result.rank_residuals)


def test_optimisation_under_a_bmi_reaches_the_known_optimum():
    # min x + y on the unit circle: -sqrt(2) at x = y = -1/sqrt(2).
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_equality_constraint([dot(x, x) - 1.0])
    program.set_cost(x[0] + x[1])
    result = solve_bmi(program)
    assert result.status == "converged"
    assert result.cost == pytest.approx(-np.sqrt(2), abs=1e-5)
    assert result.relaxation_lower_bound <= result.cost + 1e-7


def test_blocks_follow_connected_components_of_the_product_graph():
    program = BilinearProgram()
    a = program.new_variables(2, "a")
    b = program.new_variables(3, "b")
    free = program.new_variables(1, "free")
    program.add_equality_constraint([a[0] * a[1] - 1.0, b[0] * b[1] + b[1] * b[2], free[0]])
    relaxation = SemidefiniteRelaxation(program)
    blocks = sorted(tuple(c) for c in relaxation.components)
    assert blocks == [(0, 1), (2, 3, 4)]


def tagged_circle():
    """Return the circle program with x0 x1 = 0.2 tagged "product": (x, its relaxation)."""
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_equality_constraint([dot(x, x) - 1.0])
    program.add_equality_constraint([x[0] * x[1] - 0.2], tag="product")
    return x, SemidefiniteRelaxation(program)


def test_relaxation_is_reused_with_new_constants():
    x, relaxation = tagged_circle()
    assert solve_bmi(relaxation).status == "converged"
    relaxation.update_constants("product", [-0.7])
    assert solve_bmi(relaxation).status == "infeasible"
    relaxation.update_constants("product", [-0.45])
    result = solve_bmi(relaxation)
    assert result.status == "converged"
    assert result.value(x)[0] * result.value(x)[1] == pytest.approx(0.45, abs=1e-5)


def test_cancellation_stops_before_the_next_sdp():
    program, _ = circle_program(0.4)
    result = solve_bmi(program, should_stop=lambda: True)
    assert result.status == "cancelled" and result.sdp_calls == 0


def test_products_above_degree_two_are_refused():
    program = BilinearProgram()
    x = program.new_variables(3, "x")
    with pytest.raises(DegreeError):
        _ = x[0] * x[1] * x[2]


# -- bmi.linearization ---------------------------------------------------------------------

def test_first_order_matches_value_and_gradient_at_the_point():
    program = BilinearProgram()
    x = program.new_variables(3, "x")
    expression = 2.0 * x[0] * x[1] - x[2] * x[2] + 3.0 * x[0] + 1.0
    point = np.array([0.5, -1.5, 2.0])
    model = first_order(expression, point)
    assert model.degree == 1
    step = np.array([1e-3, -2e-3, 5e-4])
    # Exact at the point, wrong only at second order away from it.
    assert model.evaluate(point) == pytest.approx(expression.evaluate(point), abs=1e-12)
    error = abs(model.evaluate(point + step) - expression.evaluate(point + step))
    assert 0 < error < 1e-5


def test_linearize_keeps_the_step_in_its_trust_region():
    # max x + y on the hyperbola x y = 1, expanded about (1, 1): the model is the tangent
    # x + y = 2, so only the trust region bounds the step.
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_equality_constraint([x[0] * x[1] - 1.0])
    program.set_cost(-(x[0] + 2.0 * x[1]))
    point = np.ones(2)
    step = linearize(program, point, [([0, 1], 0.1)])
    relaxation = SemidefiniteRelaxation(step)
    solution = relaxation.solve(relaxation.lift(step.cost)[0])
    z = solution.z[:2]
    assert solution.status == "feasible"
    assert z.sum() == pytest.approx(2.0, abs=1e-7)
    assert np.linalg.norm(z - point) == pytest.approx(0.1, rel=1e-5)
    assert z[1] > 1.0 > z[0]
    with pytest.raises(ValueError):
        linearize(program, np.ones(3))


def test_complete_and_restore_recover_a_feasible_point():
    # y = x^2 (a definition), then |(x, y)| = 1 with the definition kept.
    program = BilinearProgram()
    x, y, z = program.new_variables(3, "v")
    program.add_equality_constraint([y - x * x, z - 2.0 * y])
    point, known = complete(program, np.array([0.7, 0.0, 0.0]), [0])
    assert known.all()
    assert point == pytest.approx([0.7, 0.49, 0.98])
    program.add_equality_constraint([x * x + y * y - 1.0])
    assert residual(program, point) > 0.2
    restored = restore(program, point)
    assert residual(program, restored) <= 1e-8
    assert restored[1] == pytest.approx(restored[0] ** 2, abs=1e-8)
    assert restored[0] ** 2 + restored[1] ** 2 == pytest.approx(1.0, abs=1e-8)
    # A point with no feasible neighbourhood: x^2 = -1.
    impossible = BilinearProgram()
    (w,) = impossible.new_variables(1, "w")
    impossible.add_equality_constraint([w * w + 1.0])
    assert restore(impossible, np.array([0.3])) is None


def polish_program():
    """x0^2 + x1^2 = 1, x0 x1 = 0.4, x0 >= 0.1, |x| <= 1.1 and [[x0, 0.1], [0.1, x1]] >= 0."""
    program, x = circle_program(0.4)
    program.add_inequality_constraint([x[0] - 0.1])
    program.add_lorentz_cone_constraint([1.1, x[0], x[1]])
    program.add_psd_constraint(np.array([[x[0], 0.1], [0.1, x[1]]], dtype=object))
    return program, x


def test_violations_of_many_points_at_once_are_each_points_own():
    program, _ = polish_program()
    polisher = Polisher(program)
    points = np.random.default_rng(4).normal(0.0, 0.8, (40, 2))
    by_hand = [worst_violation(program, p) for p in points]
    batched = polisher._violations(np.array([polisher.values(p) for p in points]))
    assert np.allclose(batched, by_hand, atol=1e-12)
    assert [polisher.violation(p) for p in points] == pytest.approx(by_hand, abs=1e-12)
    # Both ways through the PSD block: positive definite (Cholesky) and not (eigenvalues).
    definite = (points[:, 0] > 0) & (points[:, 0] * points[:, 1] > 0.01)
    assert 0 < definite.sum() < 40
    assert polisher._violations(np.array([polisher.values(np.array([np.nan, 0.5]))]))[0] \
        == np.inf


def test_a_line_search_picks_the_step_a_direct_evaluation_picks():
    program, _ = polish_program()
    polisher = Polisher(program)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, target = rng.normal(0.5, 0.5, 2), rng.normal(0.5, 0.5, 2)
        worst = polisher.violation(x)
        trials = [x + a * (target - x) for a in (1.0, 0.5, 0.25, 0.125)]
        direct = [polisher.violation(t) for t in trials]
        best = 0 if direct[0] <= 0.25 * worst else int(np.argmin(direct))
        point, violation, values = polisher._along(x, target, worst)
        assert np.allclose(point, trials[best]) and violation == pytest.approx(direct[best])
        # The rows' values it hands on are the point's own.
        assert np.allclose(values, polisher.values(point), atol=1e-12)


def test_polish_reaches_the_bmi_from_an_sdp_point():
    program, x = polish_program()
    # max x0 + x1 over the relaxation: x = (0.67, 0.67), which is not on the circle.
    program.set_cost(-(x[0] + x[1]))
    relaxation = SemidefiniteRelaxation(program)
    start = relaxation.solve(relaxation.lift(program.cost)[0]).z[:2]
    assert abs(start @ start - 1.0) > 0.05
    point, steps = polisher_for(program).polish(start, tolerance=1e-9)
    assert point is not None and 1 <= steps <= 8
    assert point @ point == pytest.approx(1.0, abs=1e-9)
    assert point[0] * point[1] == pytest.approx(0.4, abs=1e-9)
    assert point[0] >= 0.1 and np.linalg.norm(point) <= 1.1
    assert np.linalg.eigvalsh([[point[0], 0.1], [0.1, point[1]]])[0] >= -1e-9
    assert np.linalg.norm(point - start) < 0.5


def test_polish_finds_nothing_where_the_bmi_has_no_solution():
    program = BilinearProgram()
    x = program.new_variables(3, "x")
    program.add_equality_constraint([x[i] * x[i] - 1.0 for i in range(3)])
    program.add_equality_constraint([x[0] * x[1] + 0.5, x[1] * x[2] + 0.5, x[0] * x[2] + 0.5])
    rng = np.random.default_rng(0)
    for _ in range(5):
        point, _ = Polisher(program).polish(rng.normal(size=3))
        assert point is None


def test_a_polished_point_the_caller_refuses_does_not_end_the_run():
    program, x = polish_program()
    seen = []

    def refuse(point):
        seen.append(point)
        return False

    result = solve_bmi(program, accept=refuse)
    assert seen, "the polish was tried"
    # Algorithm 1 went on: whatever it reports, it reached on the rank gap alone.
    assert not result.polished
    accepted = solve_bmi(program, accept=lambda point: True)
    assert accepted.status == "converged" and accepted.polished
    assert accepted.sdp_calls < result.sdp_calls


def test_should_stop_interrupts_an_sdp_between_its_interior_point_iterations():
    program, x = circle_program(0.4)
    relaxation = SemidefiniteRelaxation(program)
    solution = relaxation.solve(relaxation.trace_cost(), should_stop=lambda: True)
    assert solution.status == "cancelled" and solution.solver_status == "CallbackTerminated"
    # The solver is left without the callback: the next solve runs to the end.
    assert relaxation.solve(relaxation.trace_cost()).status == "feasible"

    polls = []

    def stop_inside_the_first_sdp():
        polls.append(None)
        return len(polls) > 1  # the poll before the SDP says go, the first inside it stop

    result = solve_bmi(relaxation, should_stop=stop_inside_the_first_sdp)
    assert result.status == "cancelled"
    assert result.sdp_calls == 1 and result.solver_iterations[0] <= 1


def test_a_programs_polisher_goes_with_the_program():
    import gc
    import weakref

    program, _ = circle_program(0.4)
    polisher = weakref.ref(polisher_for(program))
    assert polisher_for(program) is polisher()
    del program
    gc.collect()
    assert polisher() is None


def test_a_loose_first_relaxation_whose_polish_fails_still_converges_on_rank():
    # The first SDP is solved to the loose intermediate tolerance; with every polish
    # refused, Algorithm 1 must still close the rank gap, its last SDPs tight.
    program, x = circle_program(0.4)
    tried = []
    result = solve_bmi(program, accept=lambda point: tried.append(point) and False)
    assert tried and result.status == "converged" and not result.polished
    assert result.rank_gap <= SequentialSdpOptions().rank_tolerance
    value = result.value(x)
    assert value @ value == pytest.approx(1.0, abs=1e-5)
    assert value[0] * value[1] == pytest.approx(0.4, abs=1e-5)


def test_infeasibility_within_the_loose_tolerance_is_still_proved():
    # x y = 0.5 + 1e-6 on the unit circle: infeasible by less than the loose solves'
    # feasibility tolerance, which call it solved. The run cannot converge, and the
    # tight solve at its end gives the certificate a tight first solve would have.
    program, _ = circle_program(0.5 + 1e-6)
    relaxation = SemidefiniteRelaxation(program)
    for tolerance in (SequentialSdpOptions().intermediate_tolerance,
                      SequentialSdpOptions().first_relaxation_tolerance):
        assert relaxation.solve(relaxation.trace_cost(), tolerance).status == "feasible"
    result = solve_bmi(program, SequentialSdpOptions(max_iterations=3))
    assert result.status == "infeasible" and result.infeasibility_certified


def logged_solves(relaxation):
    """Return the list that every later solve of ``relaxation`` appends its tolerance to."""
    calls = []
    solve = relaxation.solve

    def logged(q, tolerance=None, should_stop=None):
        calls.append(tolerance)
        return solve(q, tolerance, should_stop)

    relaxation.solve = logged
    return calls


def test_a_looser_first_relaxation_is_solved_again_only_where_iterations_follow():
    loose = SequentialSdpOptions(first_relaxation_tolerance=3e-3)
    assert loose.first_relaxation_tolerance > loose.iteration_start_tolerance
    # Polished from the loose first relaxation: one SDP.
    program, _ = circle_program(0.4)
    relaxation = SemidefiniteRelaxation(program)
    calls = logged_solves(relaxation)
    result = solve_bmi(relaxation, loose)
    assert result.polished and calls == [loose.first_relaxation_tolerance]
    # x on the unit sphere with every x_i x_j = 0.3 (no solution: 1/3 at best): Algorithm 1
    # iterates and restarts, from the first relaxation solved again, once; with the
    # default first relaxation (not looser), from it.
    program = BilinearProgram()
    x = program.new_variables(3, "x")
    program.add_equality_constraint([dot(x, x) - 1.0, x[0] * x[1] - 0.3, x[1] * x[2] - 0.3,
                                     x[0] * x[2] - 0.3])
    stalling = {"stall_iterations": 1, "restart_floor": 0.0, "max_iterations": 12}
    for options in (replace(loose, **stalling), SequentialSdpOptions(**stalling)):
        relaxation = SemidefiniteRelaxation(program)
        calls = logged_solves(relaxation)
        result = solve_bmi(relaxation, options)
        assert result.status == "not_converged" and result.restarts >= 2
        looser = options.first_relaxation_tolerance > options.iteration_start_tolerance
        assert calls[:2] == [options.first_relaxation_tolerance,
                             options.iteration_start_tolerance if looser
                             else options.intermediate_tolerance]
        # Once either way: the solve again, or the default's first.
        assert calls.count(options.iteration_start_tolerance) == 1


def test_a_loose_solve_that_fails_is_solved_again_tightly():
    program, _ = circle_program(0.6)
    relaxation = SemidefiniteRelaxation(program)
    calls = []
    solve = relaxation.solve

    def flaky(q, tolerance=None, should_stop=None):
        calls.append(tolerance)
        solution = solve(q, tolerance, should_stop)
        if tolerance is not None:  # as if the loose solve had stalled
            solution.status, solution.infeasibility_certified = "failed", False
        return solution

    relaxation.solve = flaky
    result = solve_bmi(relaxation)
    assert calls == [SequentialSdpOptions().first_relaxation_tolerance, None]
    assert result.status == "infeasible" and result.infeasibility_certified


def test_newton_steps_alone_polish_a_point_near_the_bmi(monkeypatch):
    # Near a solution the binding rows settle: Newton steps reach the BMI and no QP is
    # solved, from starts inside every cone, outside the Lorentz cone |x| <= 1.1 and
    # outside the PSD cone (x1 < 0).
    program, _ = polish_program()
    polisher = Polisher(program)
    monkeypatch.setattr(Polisher, "_step", lambda *args: pytest.fail("a QP was solved"))
    for start in ([0.5, 0.8], [0.85, 0.5], [1.0, 0.6], [0.9, -0.05]):
        assert (np.linalg.norm(start) > 1.1) == (start[1] == 0.6)
        point, steps = polisher.polish(np.array(start), tolerance=1e-10)
        assert point is not None and steps <= 6
        assert point @ point == pytest.approx(1.0, abs=1e-10)
        assert point[0] * point[1] == pytest.approx(0.4, abs=1e-10)
        assert polisher.violation(point) <= 1e-10


@pytest.mark.parametrize("implied", [False, True])
def test_newton_steps_at_a_pole_where_a_redundant_bound_binds_unless_implied(monkeypatch, implied):
    # |u| = 1, c the unit normal (c x D u = 0) and the valid bound c.D u <= 1/a_min, which
    # touches the surface only at the minor-axis poles: there the violated bound, binding
    # as an equality, makes the linearisation singular and the last Newton steps converge
    # only linearly (13-16 steps from these starts to 1e-7, none to 1e-10 in 16). Marked
    # implied, it does not bind: the equalities alone converge quadratically (4-5 steps
    # to 1e-10), and the point they reach satisfies the bound too, as it must.
    a = np.array([0.06, 0.04, 0.03])
    program = BilinearProgram()
    u, c = program.new_variables(3, "u"), program.new_variables(3, "c")
    program.add_equality_constraint([u @ u - 1.0, c @ c - 1.0])
    program.add_equality_constraint(np.cross(c, u / a))
    program.add_inequality_constraint([1 / a.min() - c @ (u / a)], implied=implied)
    polisher = Polisher(program)
    monkeypatch.setattr(Polisher, "_step", lambda *args: pytest.fail("a QP was solved"))
    tolerance = 1e-10 if implied else 1e-7
    for start in ([0.04, -0.04, 1.19, 0.03, -0.16, 1.11], [-0.3, -0.06, 0.95, 0.16, 0.06, 1.11],
                  [0.24, -0.14, 1.05, -0.39, -0.14, 1.41]):
        point, steps = polisher.polish(np.array(start), tolerance=tolerance)
        assert point is not None and polisher.violation(point) <= tolerance
        if implied:
            assert steps <= 6 and polisher.values(point)[-1] >= -tolerance  # the bound
        else:
            assert steps > 10
            assert point[[2, 5]] == pytest.approx([1.0, 1.0], abs=1e-6)  # at the pole


def test_an_implied_row_is_kept_by_the_relaxation_and_required_of_the_polish():
    # x >= 0.5 marked implied beside x^2 = 1 (it is not: x = -1): min x over the
    # relaxation stops at the row, 0.5, not at -1; from x = -0.9 Newton, which leaves
    # the row free, reaches x = -1, which the polish refuses.
    program = BilinearProgram()
    x = program.new_variables(1, "x")
    program.add_equality_constraint([x[0] * x[0] - 1.0])
    program.add_inequality_constraint([x[0] - 0.5], implied=True)
    program.set_cost(x[0])
    relaxation = SemidefiniteRelaxation(program)
    solution = relaxation.solve(relaxation.lift(program.cost)[0])
    assert solution.dual_objective == pytest.approx(0.5, abs=1e-6)
    polisher = Polisher(program)
    assert polisher.newton(np.array([-0.9]))[0] is None
    assert polisher.violation(np.array([-1.0])) == pytest.approx(1.5)
    point, _ = polisher.polish(np.array([-0.9]))
    assert point is None or point[0] == pytest.approx(1.0, abs=1e-6)


def test_a_newton_step_that_does_not_progress_hands_over_to_the_qps(monkeypatch):
    # With Newton steps that go nowhere the polish is the QPs' alone, and still lands.
    program, x = polish_program()
    program.set_cost(-(x[0] + x[1]))
    relaxation = SemidefiniteRelaxation(program)
    start = relaxation.solve(relaxation.lift(program.cost)[0]).z[:2]
    polisher = Polisher(program)
    monkeypatch.setattr(Polisher, "_newton_step", lambda self, x, damping, values=None: x)
    qps = []
    step = Polisher._step
    monkeypatch.setattr(Polisher, "_step", lambda *args: qps.append(1) or step(*args))
    point, _ = polisher.polish(start, tolerance=1e-9)
    assert point is not None and qps
    assert point @ point == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("rows, variables", [(5, 9), (9, 5), (130, 116), (116, 130)])
def test_least_norm_step_is_the_levenberg_marquardt_step_in_either_form(rows, variables):
    from grasp_bmi_ros.bmi.polish import _least_norm

    rng = np.random.default_rng(rows)
    jacobian, residual = rng.normal(size=(rows, variables)), rng.normal(size=rows)
    damping = 1e-3
    # min |J d + r|^2 + damping |d|^2
    expected = -np.linalg.solve(jacobian.T @ jacobian + damping * np.eye(variables),
                                jacobian.T @ residual)
    assert np.allclose(_least_norm(jacobian, residual, damping), expected, atol=1e-8)


def test_a_lorentz_cone_at_its_tip_steps_its_head_not_into_nan():
    # |y| has no gradient at y = 0: the step must not divide by it (it gave nan, which
    # max() in the violation passed over as feasible).
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_lorentz_cone_constraint([x[0], x[1] * x[1]])
    program.add_psd_constraint(np.array([[x[0], x[1]], [x[1], x[0]]], dtype=object))
    polisher = Polisher(program)
    assert polisher.violation(np.array([np.nan, 0.0])) == np.inf
    point, _ = polisher.polish(np.array([-0.5, 0.0]))
    assert point is not None and np.all(np.isfinite(point))
    assert polisher.violation(point) <= 1e-6


def test_draws_about_a_relaxation_point_have_its_moments():
    # Two blocks of different sizes (x, y on the circle; u, v, w in a product chain) and
    # a variable in none (t), means pushed off 0: each block's draws have mean x_k and covariance
    # X_k - x_k x_k'; t keeps z's value.
    program, x = circle_program(0.3)
    u = program.new_variables(3, "u")
    t = program.new_variables(1, "t")[0]
    program.add_equality_constraint([u[0] * u[1] - 0.2, u[1] * u[2] + 0.1, dot(u, u) - 2.0])
    program.add_inequality_constraint([t - 0.25, x[0] + x[1] - 1.0, u[0] - 0.5])
    relaxation = SemidefiniteRelaxation(program)
    assert sorted(len(members) for members in relaxation.components) == [2, 3]
    z = relaxation.solve(relaxation.trace_cost()).z
    rng = np.random.default_rng(0)
    draws = np.array([relaxation.draw_variables(z, rng) for _ in range(20000)])
    for members in relaxation.components:
        mean = z[members]
        second = np.array([[z[relaxation.lifted_column(i, j)] for j in members]
                           for i in members])
        spread = second - np.outer(mean, mean)
        # A real spread, and means that X_k alone would not give.
        assert np.abs(spread).max() > 0.05 and np.abs(mean).max() > 0.3
        assert np.allclose(draws[:, members].mean(axis=0), mean, atol=0.03)
        assert np.allclose(np.cov(draws[:, members].T), spread, atol=0.03)
    assert np.all(draws[:, 5] == z[5])
