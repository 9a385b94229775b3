"""Contacts pinned to facets: each row once, and the rows keep a point on its polygon."""

from pathlib import Path

import numpy as np
import pytest

from grasp_bmi_ros.bmi import evaluate
from grasp_bmi_ros.bmi.polynomial import variable
from grasp_bmi_ros.grasp.facet_pins import on_facet_rows, pinned_grasp_program
from grasp_bmi_ros.grasp.unit_frame import UnitFrame
from grasp_bmi_ros.planner.files import load_problem
from grasp_bmi_ros.planner.synthesis import _build

CONFIG = Path(__file__).resolve().parents[1] / "config"


def row_key(row):
    """Return the row as (monomials, coefficients), its largest coefficient scaled to 1."""
    terms = sorted(row.linear.items()) + sorted(row.quadratic.items())
    values = np.array([row.constant] + [c for _, c in terms])
    scale = np.abs(values).max() or 1.0  # a row of zeros (none here) stays one
    return tuple(m for m, _ in terms), tuple(np.round(values / scale, 9))


def repeated_rows(program):
    """Return the equality and inequality rows that stand in the program more than once."""
    seen = {}
    for constraint in program.constraints:
        for row in constraint.rows:
            key = row_key(row)
            if constraint.kind == "zero":  # r == 0 and -r == 0 are one row
                key = min(key, row_key(-1.0 * row))
            if constraint.kind in ("zero", "nonnegative"):
                seen.setdefault((constraint.kind, key), []).append(row)
    return [rows for rows in seen.values() if len(rows) > 1]


@pytest.mark.parametrize("config, facets", [("polyhedron.yaml", (0, 1, 2, 2)),
                                            ("robot_box.yaml", (1, 1, 4))])
def test_every_pinned_program_poses_each_row_once(config, facets):
    problem = load_problem(CONFIG / config)
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    program, _ = pinned_grasp_program(frame.unit, facets, problem.friction_coefficient,
                                      problem.cone_edges)
    assert repeated_rows(program) == []
    # The planner's pinned BMI (eq. 15-17 and the pins, with the robot's kinematics).
    assert repeated_rows(_build(problem, facets=facets).relaxation.program) == []


def test_the_facet_rows_hold_on_the_polygon_and_fail_off_it():
    problem = load_problem(CONFIG / "polyhedron.yaml")
    shape = UnitFrame(problem.object.shape, problem.object.pose).unit
    facet = shape.facets[3]
    plane, inside = on_facet_rows(facet, np.array([variable(k) for k in range(3)],
                                                  dtype=object))
    centre = facet.shrunk_polygon.mean(axis=0)
    corner = facet.shrunk_polygon[0]
    # Inside the shrunk polygon and on its plane: every row holds.
    for point in (centre, 0.5 * (centre + corner)):
        assert abs(evaluate(plane, point)) < 1e-12
        assert min(evaluate(row, point) for row in inside) > 0
    # Off the plane, or past a corner of the shrunk polygon (still on the plane).
    assert abs(evaluate(plane, centre + 0.01 * facet.normal)) > 1e-3
    assert min(evaluate(row, centre + 1.1 * (corner - centre)) for row in inside) < 0
