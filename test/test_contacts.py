"""Soft-finger contacts: a two-finger pinch is force closure, two point contacts are not."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import linprog

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.quality import primitive_wrenches, verify_force_closure
from grasp_bmi_ros.planner import GraspPlanner, optimize, problem_from_dict

CONFIG = Path(__file__).resolve().parents[1] / "config"
GRASPCHECK = Path(__file__).resolve().parents[2] / "shared" / "tools" / "graspcheck.py"
PLANNER = GraspPlanner()


def pinch(**changes):
    data = yaml.safe_load((CONFIG / "soft_pinch.yaml").read_text())
    data.update(changes)
    return {k: v for k, v in data.items() if v is not None}


def soft_wrenches(points, normals, mu, gamma, origin, n_edges=16):
    """[e; p x e +- gamma (e.n) n] of a 16-edge pyramid per contact, written out here."""
    rows = []
    for p, n in zip(points - origin, normals):
        t1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        for angle in 2 * np.pi * np.arange(n_edges) / n_edges:
            e = n + mu * (np.cos(angle) * t1 + np.sin(angle) * t2)
            e /= np.linalg.norm(e)
            for sign in (1.0, -1.0):
                rows.append(np.r_[e, np.cross(p, e) + sign * gamma * (e @ n) * n])
    return np.array(rows)


def origin_margin(wrenches):
    """Return max t: 0 = sum l_k w_k, sum l = 1, l >= t (the LP of force closure)."""
    m = len(wrenches)
    result = linprog(np.r_[np.zeros(m), -1.0],
                     A_ub=np.hstack([-np.eye(m), np.ones((m, 1))]), b_ub=np.zeros(m),
                     A_eq=np.vstack([np.c_[wrenches.T, np.zeros(6)], np.r_[np.ones(m), 0]]),
                     b_eq=np.r_[np.zeros(6), 1.0], bounds=(None, None), method="highs")
    return -result.fun if result.status == 0 else -np.inf


@pytest.mark.parametrize("cone", ["nonlinear", "linearized"])
def test_soft_two_finger_pinch_of_a_cube_is_verified(cone, tmp_path):
    problem = problem_from_dict(pinch(cone=cone))
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    data = result.to_dict()
    assert data["contact_model"] == "soft" and data["torsional_friction"] == 0.01
    points = np.array([c["position"] for c in data["contacts"]])
    normals = np.array([c["normal"] for c in data["contacts"]])
    forces = np.array([c["force"] for c in data["contacts"]])
    torsions = np.array([c["torsion"] for c in data["contacts"]])
    origin = problem.object.pose.position
    # Opposite faces, and the soft-finger wrench hull holds the origin strictly inside.
    assert normals[0] @ normals[1] == pytest.approx(-1.0, abs=1e-6)
    wrenches = soft_wrenches(points, normals, 0.5, 0.01, origin)
    assert np.linalg.matrix_rank(wrenches) == 6 and origin_margin(wrenches) > 1e-9
    assert np.all(np.abs(torsions) < 0.01 * np.sum(forces * normals, axis=1))
    check = verify_force_closure(points, normals, forces, 0.5, origin,
                                 edges=[np.array(c["cone_edges"]) for c in data["contacts"]]
                                 if cone == "linearized" else None, tol=1e-5,
                                 torsional_friction=0.01, torsions=torsions)
    assert check.ok, check.reasons
    assert data["q1"] == pytest.approx(check.q1, rel=1e-9)
    # Without the torsion the same contacts are no grasp: the soft model does the work.
    assert not verify_force_closure(points, normals, forces, 0.5, origin, tol=1e-5).ok
    if GRASPCHECK.exists():
        (tmp_path / "r.json").write_text(json.dumps(data))
        (tmp_path / "p.yaml").write_text(yaml.safe_dump(pinch(cone=cone)))
        second = subprocess.run([sys.executable, str(GRASPCHECK), str(tmp_path / "r.json"),
                                 "--problem", str(tmp_path / "p.yaml")],
                                capture_output=True, text=True)
        assert second.returncode == 0, second.stdout


def test_two_point_contacts_on_the_cube_are_never_a_grasp():
    problem = problem_from_dict(pinch(contact_model=None, torsional_friction=None,
                                      max_iterations=15, attempts=1))
    assert problem.contact_model == "point"
    assert PLANNER.plan(problem).status != "converged"


def test_soft_primitive_wrenches_add_the_torsion_about_the_normal():
    edges = [np.array([[0.6, 0.0, 0.8], [-0.6, 0.0, 0.8]])]
    point, normal = np.array([[0.1, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]])
    rows = primitive_wrenches(point, edges, np.zeros(3), normal, 0.02)
    assert rows.shape == (4, 6)
    assert np.allclose(rows[0, 3:] - rows[2, 3:], [0, 0, 2 * 0.02 * 0.8])  # +- torsion
    assert np.allclose(rows[0, 3:] + rows[2, 3:], 2 * np.cross(point[0], edges[0][0]))


@pytest.mark.parametrize("changes, field", [
    ({"contact_model": "sticky"}, "contact_model"),
    ({"torsional_friction": None}, "torsional_friction"),
    ({"torsional_friction": 0.0}, "torsional_friction"),
    ({"torsional_friction": -0.01}, "torsional_friction"),
    ({"torsional_friction": "high"}, "torsional_friction"),
    ({"contact_model": "point"}, "torsional_friction"),
])
def test_bad_contact_model_input_names_its_field(changes, field):
    with pytest.raises(InputError) as error:
        problem_from_dict(pinch(**changes))
    assert error.value.field == field


def test_optimisation_refuses_soft_contacts():
    with pytest.raises(InputError) as error:
        optimize(problem_from_dict(pinch(cone="linearized")))
    assert error.value.field == "contact_model"
