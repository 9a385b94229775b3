"""Every shipped problem in config/ plans as its comments say.

That is a converged, verified grasp, or (the two no-grasp examples) a proof that none
exists.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.planner import GraspPlanner
from grasp_bmi_ros.planner.files import load_problem

CONFIG = Path(__file__).resolve().parent.parent / "config"
NOT_PROBLEMS = {"grasp_planner.yaml"}  # the node's ROS 2 parameters file
NO_GRASP = {"two_contacts.yaml", "frictionless_sphere.yaml"}
PROBLEMS = sorted(p.name for p in CONFIG.glob("*.yaml") if p.name not in NOT_PROBLEMS)


@pytest.mark.parametrize("name", PROBLEMS)
def test_each_shipped_problem_plans_as_documented(name):
    problem = load_problem(CONFIG / name)
    result = GraspPlanner().plan(problem)
    if name in NO_GRASP:
        assert result.status == "infeasible", result.message
        assert result.contacts == [] and result.sdp_calls == 0
        return
    assert result.status == "converged", result.message
    # Re-checked here from the reported contacts alone, not from the planner's verdict.
    torsions = [c.torsion for c in result.contacts] if problem.contact_model == "soft" else None
    edges = None if problem.cone == "nonlinear" else [c.cone_edges for c in result.contacts]
    check = verify_force_closure([c.position for c in result.contacts],
                                 [c.normal for c in result.contacts],
                                 [c.force for c in result.contacts],
                                 problem.friction_coefficient, problem.object.pose.position,
                                 edges=edges, tol=1e-5,
                                 torsional_friction=problem.torsional_friction,
                                 torsions=torsions, weight=problem.wrench_weights)
    assert check.ok, check.reasons
    assert np.isclose(check.q1, result.q1)


def test_warm_plans_of_the_linearized_can_keep_converging():
    # A node serves one problem with many seeds from one planner. These postures are
    # sensitive to the last bit of the cone rows (friction.add_rotated_edges): the
    # regression this guards against left seeds 1-3 not converged after 100 iterations.
    problem = load_problem(CONFIG / "robot_cylinder_linearized.yaml")
    planner = GraspPlanner()
    for seed in range(4):
        result = planner.plan(dataclasses.replace(problem, seed=seed))
        assert result.status == "converged", (seed, result.message)
