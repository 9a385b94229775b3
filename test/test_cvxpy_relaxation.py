"""The relaxation through cvxpy (``solver``): the same optimum and certificates as direct."""

import dataclasses

import numpy as np
import pytest

from grasp_bmi_ros.bmi import BilinearProgram, SemidefiniteRelaxation, dot, solve_bmi
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.force_closure import force_closure_program
from grasp_bmi_ros.grasp.unit_frame import UnitFrame
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict
from grasp_bmi_ros.status import Status

SOLVERS = ("CLARABEL", "SCS")
SPHERE = {"object": {"type": "sphere", "radius": 0.05}, "contacts": 3}


def circle_program(product):
    """x^2 + y^2 = 1 and x y = product: the relaxation is infeasible for |product| > 1/2."""
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_equality_constraint([dot(x, x) - 1.0, x[0] * x[1] - product])
    return program


def grasp_program():
    problem = problem_from_dict(SPHERE)
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    return force_closure_program(frame.unit, problem.contacts, problem.friction_coefficient,
                                 problem.cone, problem.cone_edges, problem.epsilon, 0.0)[0]


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("make", [lambda: circle_program(0.4), grasp_program])
def test_both_paths_reach_the_same_optimum(solver, make):
    program = make()
    direct = SemidefiniteRelaxation(program)
    through = SemidefiniteRelaxation(program, solver=solver)
    rng = np.random.default_rng(1)
    # The trace heuristic, then a new cost: the compiled cvxpy problem is re-solved.
    for q in (direct.trace_cost(), direct.trace_cost() - rng.normal(size=direct.num_lifted)
              * np.r_[np.ones(program.num_variables),
                      np.zeros(direct.num_lifted - program.num_variables)]):
        a, b = direct.solve(q), through.solve(q)
        assert a.status == b.status == Status.FEASIBLE
        assert q @ b.z == pytest.approx(q @ a.z, abs=1e-4 * max(1.0, abs(q @ a.z)))


@pytest.mark.parametrize("solver", SOLVERS)
def test_an_infeasible_relaxation_has_a_checked_certificate_both_ways(solver):
    program = circle_program(0.6)
    for relaxation in (SemidefiniteRelaxation(program),
                       SemidefiniteRelaxation(program, solver=solver)):
        solution = relaxation.solve(relaxation.trace_cost())
        assert solution.status == Status.INFEASIBLE and solution.infeasibility_certified
    result = solve_bmi(SemidefiniteRelaxation(program, solver=solver))
    assert result.status == Status.INFEASIBLE and result.infeasibility_certified


def test_a_wrong_certificate_is_refused():
    relaxation = SemidefiniteRelaxation(circle_program(0.6), solver="SCS")
    solution = relaxation.solve(relaxation.trace_cost())
    assert solution.infeasibility_certified
    # The check is ours, not the solver's: a dual that is not a Farkas ray fails it.
    assert not relaxation.certificate_holds(np.ones(relaxation._A.shape[0]))


def test_tagged_constants_reach_the_cvxpy_problem():
    program = BilinearProgram()
    x = program.new_variables(2, "x")
    program.add_equality_constraint([dot(x, x) - 1.0])
    program.add_equality_constraint([x[0] * x[1] - 0.2], tag="product")
    relaxation = SemidefiniteRelaxation(program, solver="CLARABEL")
    assert solve_bmi(relaxation).status == Status.CONVERGED
    relaxation.update_constants("product", [-0.7])
    assert solve_bmi(relaxation).status == Status.INFEASIBLE


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_cvxpy_solver_plans_a_verified_grasp(solver):
    problem = problem_from_dict({**SPHERE, "solver": solver.lower()})
    assert problem.solver == solver
    result = GraspPlanner().plan(problem)
    assert result.status == Status.CONVERGED, result.message
    # Checked again here, on the reported contacts alone (an LP and a hull, no SDP).
    contacts = result.contacts
    check = verify_force_closure(*(np.array([getattr(c, name) for c in contacts])
                                   for name in ("position", "normal", "force")),
                                 problem.friction_coefficient, [0.0, 0.0, 0.0])
    assert check.ok, check.reasons


def test_a_solver_that_is_not_installed_is_refused_by_name():
    with pytest.raises(InputError) as error:
        problem_from_dict({**SPHERE, "solver": "NO_SUCH_SOLVER"})
    assert error.value.field == "solver"
    assert "CLARABEL" in error.value.reason and "SCS" in error.value.reason
    # Installed, but without PSD cones: cannot take the relaxation.
    with pytest.raises(InputError, match="solver: .*OSQP"):
        problem_from_dict({**SPHERE, "solver": "OSQP"})
    assert dataclasses.replace(problem_from_dict(SPHERE)).solver == "clarabel-direct"
