"""optimize(): Algorithms 2 and 3 never end below their start, bounds stay below Q1."""

import argparse
import copy
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

import grasp_bmi_ros.bmi.relaxation as relaxation_module
import grasp_bmi_ros.planner.search as search_module
from grasp_bmi_ros.commands import optimize as optimize_command
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.quality import (exact_q1, linearized_cone_edges, object_tangents,
                                         primitive_wrenches, verify_force_closure)
from grasp_bmi_ros.planner import load_problem, plan, problem_from_dict
from grasp_bmi_ros.planner.facet_search import OUTSIDE_PENALTY, FacetSearch
from grasp_bmi_ros.grasp.unit_frame import UnitFrame
from grasp_bmi_ros.planner.optimization import Grasp, Search, _unit_weight, optimize

CONFIG = Path(__file__).resolve().parents[1] / "config"
DATA = Path(__file__).resolve().parent / "data"
# A rotation of 40 degrees about (1, 2, 3) and a position away from the origin.
TILTED = {"position": [0.4, -0.2, 0.9], "orientation": [0.0911, 0.1822, 0.2733, 0.9397]}
SPHERE = {"object": {"type": "sphere", "radius": 1.0, **TILTED}, "contacts": 3,
          "friction_coefficient": 0.5, "cone": "linearized", "cone_edges": 4}
# The best 3-contact grasp of this sphere: 120 degrees apart on a great circle, each
# pyramid with an edge across the circle (bench/bench_optimization.py searches for it).
BEST_Q1 = 0.230676


@pytest.fixture(scope="module")
def sphere_result():
    return optimize(problem_from_dict(SPHERE), "alternation", iterations=20)


def check_result(problem, result):
    """Re-verify from the JSON alone; bounds never above the exact Q1, never a loss."""
    data = json.loads(json.dumps(result.to_dict()))
    assert data["status"] == "converged", data["message"]
    contacts = data["contacts"]
    points, normals, forces = (np.array([c[key] for c in contacts])
                               for key in ("position", "normal", "force"))
    edges = [np.array(c["cone_edges"]) for c in contacts]
    check = verify_force_closure(points, normals, forces, problem.friction_coefficient,
                                 problem.object.pose.position, edges=edges, tol=1e-5,
                                 weight=problem.wrench_weights)
    assert check.ok, check.reasons
    assert data["q1"] == pytest.approx(check.q1, rel=1e-9)
    assert data["q1"] >= data["initial_q1"]
    assert 0 < data["q1_lower_bound"] <= data["q1"]
    history = data["history"]
    assert history[0]["q1"] == pytest.approx(data["initial_q1"], rel=1e-9)
    assert all(0 < entry["lower_bound"] <= entry["q1"] for entry in history)
    assert all(a["seconds"] <= b["seconds"] and a["sdp_calls"] < b["sdp_calls"]
               for a, b in zip(history, history[1:]))
    return points


def test_alternation_spreads_three_contacts_evenly_on_a_great_circle(sphere_result):
    problem = problem_from_dict(SPHERE)
    points = check_result(problem, sphere_result)
    assert 2 <= len(sphere_result.history) <= 21
    unit = problem.object.pose.to_local(points)
    angles = np.degrees(np.arccos([unit[i] @ unit[(i + 1) % 3] for i in range(3)]))
    assert np.allclose(np.linalg.norm(unit, axis=1), 1.0)
    assert np.all(np.abs(angles - 120.0) < 2.0), angles
    # Evenly spread on a great circle: the contacts' centroid is the sphere's centre.
    assert np.linalg.norm(unit.mean(axis=0)) < 0.02
    assert sphere_result.q1 > 0.98 * BEST_Q1
    assert sphere_result.initial_q1 < 0.6 * BEST_Q1
    # The SOS bound of the evenly spread grasp: within 10% of its exact Q1 (issue 4).
    assert sphere_result.q1_lower_bound > 0.9 * sphere_result.q1


def pyramids_q1(points, normals, edges, problem):
    """Exact Q1 of ``edges``-edge pyramids in the contacts' cones, turned as plan()'s are."""
    tangents = object_tangents(normals, problem.object.pose.rotation)
    cones = [linearized_cone_edges(n, problem.friction_coefficient, edges, t)
             for n, t in zip(normals, tangents)]
    return exact_q1(primitive_wrenches(points, cones, problem.object.pose.position)).value


def test_nonlinear_cones_end_above_the_best_pyramid_grasp_with_the_bound_below():
    data = {key: value for key, value in SPHERE.items() if key != "cone_edges"}
    problem = problem_from_dict({**data, "cone": "nonlinear"})
    result = optimize(problem, "alternation", iterations=20)
    data = json.loads(json.dumps(result.to_dict()))
    assert data["status"] == "converged", data["message"]
    points, normals, forces = (np.array([c[key] for c in data["contacts"]])
                               for key in ("position", "normal", "force"))
    # Independently: the circular cones hold the forces, and 8-edge pyramids for the same
    # contacts give no more than the reported lower value (its hull has their edges).
    check = verify_force_closure(points, normals, forces, 0.5, problem.object.pose.position,
                                 tol=1e-5, frame_rotation=problem.object.pose.rotation)
    assert check.ok, check.reasons
    assert pyramids_q1(points, normals, 8, problem) <= data["q1"] * (1 + 1e-6)
    # At or above the best grasp of any 4-edge pyramids, below the cones' upper bound.
    assert BEST_Q1 <= data["q1"] <= data["q1_upper"] < 1.02 * data["q1"]
    assert 0 < data["q1_lower_bound"] < data["q1"]
    assert data["q1_lower_bound"] > 0.9 * BEST_Q1
    # Sound at every entry; positive after the start (a poor start's SOS bound, seed 0's
    # Q1 0.018 grasp, is -0.03: sound but vacuous).
    assert all(entry["lower_bound"] <= entry["q1"] for entry in data["history"])
    assert all(entry["lower_bound"] > 0 for entry in data["history"][1:])
    # The start, valued twice (the plan's check, the search's, from inputs that differ by
    # rounding): both sound lower bounds, whose cut rays come from the same loop of cuts
    # (a round-off apart unless a tie between facets is broken the other way).
    assert data["history"][0]["q1"] == pytest.approx(data["initial_q1"], rel=1e-6)


def test_nonlinear_cones_with_three_edge_pyramids_keep_a_sound_bracket():
    # cone_edges with nonlinear cones: the pyramids the certificate is over.
    problem = problem_from_dict({**SPHERE, "cone": "nonlinear", "cone_edges": 3})
    result = optimize(problem, "alternation", iterations=6)
    data = json.loads(json.dumps(result.to_dict()))
    assert data["status"] == "converged", data["message"]
    assert "optimised 3-edge pyramids" in data["q1_bound"]
    points, normals, forces = (np.array([c[key] for c in data["contacts"]])
                               for key in ("position", "normal", "force"))
    check = verify_force_closure(points, normals, forces, 0.5, problem.object.pose.position,
                                 tol=1e-5, frame_rotation=problem.object.pose.rotation)
    assert check.ok, check.reasons
    assert 0 < data["q1_lower_bound"] <= data["q1"] <= data["q1_upper"]
    assert pyramids_q1(points, normals, 8, problem) <= data["q1"] * (1 + 1e-6)
    assert data["q1"] > 2 * data["initial_q1"]


def test_inscribed_edges_outside_a_cone_are_refused():
    points = np.array([[1.0, 0, 0], [-0.5, 0.866, 0], [-0.5, -0.866, 0]])
    outside = [linearized_cone_edges(-p, 0.8, 4) for p in points]
    check = verify_force_closure(points, points, -points, 0.5, np.zeros(3),
                                 inscribed_edges=outside)
    assert any("inscribed edge" in reason for reason in check.reasons)


def test_inscribed_edges_past_the_cones_rim_of_unit_forces_are_refused():
    # Inside the cones but three times as long: their hull would lift the lower bound
    # above the Q1 of the cones cut at unit forces, which disk_support bounds from above.
    axes = np.array([[1.0, 0, 0], [-0.5, 0.866, 0], [-0.5, -0.866, 0]])
    rim = [linearized_cone_edges(c, 0.5, 4) for c in axes]
    check = verify_force_closure(axes, axes, axes, 0.5, np.zeros(3), inscribed_edges=rim)
    assert not any("inscribed edge" in reason for reason in check.reasons)
    longer = verify_force_closure(axes, axes, axes, 0.5, np.zeros(3),
                                  inscribed_edges=[3 * edges for edges in rim])
    assert any("inscribed edge" in reason for reason in longer.reasons)


def test_binary_search_never_ends_below_its_start(monkeypatch):
    # One bisection step with a short Algorithm 1 keeps this test fast.
    monkeypatch.setattr(search_module, "SEARCH_ITERATIONS", 4)
    problem = problem_from_dict(SPHERE)
    result = optimize(problem, "binary-search", iterations=1)
    check_result(problem, result)
    assert len(result.history) == 2


def test_cancel_is_honoured_before_the_next_sdp(monkeypatch):
    solves, asked = [], []
    solve = relaxation_module.SemidefiniteRelaxation.solve

    def counted(self, q, *args, **kwargs):
        solves.append(1)
        return solve(self, q, *args, **kwargs)

    monkeypatch.setattr(relaxation_module.SemidefiniteRelaxation, "solve", counted)

    def should_stop():
        # Stop once the optimisation has made a few SDP calls of its own.
        if len(solves) > 12 and not asked:
            asked.append(len(solves))
        return bool(asked)

    problem = problem_from_dict(SPHERE)
    result = optimize(problem, "alternation", iterations=50, should_stop=should_stop)
    assert result.status == "cancelled"
    assert len(solves) == asked[0]
    assert result.q1 >= result.initial_q1
    assert result.verification["force_closure"]


@pytest.mark.parametrize("obj", [
    {"type": "sphere", "radius": 0.3},
    # Off its local origin: the unit frame's torques are about the centre, the world's
    # about object.position.
    {"type": "polyhedron", "vertices": (np.array([[x, y, z] for x in (0, 1) for y in (0, 1)
                                                  for z in (0, 1)]) * 0.2 + 0.7).tolist()},
])
def test_unit_weight_makes_the_unit_frame_q1_the_world_q1(obj):
    problem = problem_from_dict({**SPHERE, "object": {**obj, **TILTED}})
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    weight = np.diag([1.0, 2.0, 3.0, 40.0, 50.0, 60.0])
    unit_points = np.random.default_rng(0).normal(size=(3, 3))
    unit_points /= np.linalg.norm(unit_points, axis=1, keepdims=True)
    edges = [linearized_cone_edges(p, 0.5, 4) for p in unit_points]
    world = primitive_wrenches(frame.to_world(unit_points),
                               [frame.vector_to_world(e) for e in edges],
                               problem.object.pose.position)
    unit = primitive_wrenches(unit_points, edges, np.zeros(3))
    assert exact_q1(unit, _unit_weight(weight, frame)).value == pytest.approx(
        exact_q1(world, weight).value, rel=1e-9)


@pytest.mark.parametrize("changes, kwargs, field", [
    ({}, {"method": "gradient"}, "method"),
    ({}, {"iterations": 0}, "iterations"),
    ({}, {"iterations": 2.5}, "iterations"),
    ({"contact_model": "soft", "torsional_friction": 0.1}, {}, "contact_model"),
])
def test_bad_input_names_the_field(changes, kwargs, field):
    data = {**SPHERE, **changes}
    with pytest.raises(InputError) as error:
        optimize(problem_from_dict(data), **kwargs)
    assert error.value.field == field


def test_a_robot_grasp_from_the_cans_tip_gains_towards_the_middle_and_stays_verified():
    # The start: plan() on the can cut to its +y half (seed 6; bench_optimization.py's
    # robot start), contacts 25-75 mm up the axis; the problem: the whole can, torques
    # weighed against its radius (the shipped config's wrench_weights).
    problem = load_problem(CONFIG / "robot_cylinder_linearized.yaml")
    start = json.loads((DATA / "robot_can_tip_grasp.json").read_text())
    result = optimize(problem, "alternation", iterations=10, start=start)
    check_result(problem, result)
    # Its 9th-10th steps' postures sink finger_2_link_2 into the can unless the climb
    # learns that link's face plane (hand_posture): without, the result stayed at 0.2106.
    assert result.initial_q1 < 0.07 and result.q1 > 0.22, (result.initial_q1, result.q1)
    assert result.verification["posture"], result.verification["reasons"]
    assert result.min_clearance >= -1e-4 and result.min_self_clearance >= -1e-4
    axial = problem.object.pose.to_local(
        [c.position for c in result.contacts])[:, 2]
    assert abs(np.mean(axial)) < 0.04  # the start's centroid: 50 mm from the middle
    # Independently of the planner: yourdfpy puts every finger face on its contact.
    robot = problem.robot.model
    poses = robot.forward_kinematics_yourdfpy(result.joint_positions)
    for contact, (link, spec) in zip(result.contacts, problem.robot.contact_faces):
        face, pose = robot.box_face(link, spec.face), poses[link]
        corners = face.vertices @ pose[:3, :3].T + pose[:3, 3]
        normal = pose[:3, :3] @ face.normal
        point = np.array(contact.position)
        sides = [np.cross(end - start, point - start) @ normal
                 for start, end in zip(corners, np.roll(corners, -1, axis=0))]
        assert min(sides) > -1e-8 and abs((point - corners[0]) @ normal) < 1e-4
        assert np.allclose(normal, -np.array(contact.normal), atol=1e-4)
    for joint, value in result.joint_positions.items():
        lower, upper = problem.robot.limits[joint]
        assert lower - 1e-9 <= value <= upper + 1e-9, joint


def test_command_writes_the_result_and_both_pictures(tmp_path):
    problem_file = tmp_path / "sphere.yaml"
    problem_file.write_text(json.dumps(SPHERE))
    parser = argparse.ArgumentParser()
    optimize_command.register(parser.add_subparsers())
    out, plot = tmp_path / "result.json", tmp_path / "history.png"
    args = parser.parse_args(["optimize", "--problem", str(problem_file), "--iterations", "1",
                              "--out", str(out), "--progress-plot", str(plot)])
    assert args.func(args) == 0
    data = json.loads(out.read_text())
    assert {"q1_lower_bound", "initial_q1", "history"} <= set(data)
    assert len(data["history"]) == 2
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    args = parser.parse_args(["optimize", "--problem", str(problem_file), "--method", "newton"])
    with pytest.raises(InputError) as error:
        args.func(args)
    assert error.value.field == "--method"


def test_command_starts_from_a_result_file_and_refuses_a_doctored_one(tmp_path):
    problem_file = tmp_path / "sphere.yaml"
    problem_file.write_text(json.dumps(SPHERE))
    problem = problem_from_dict(SPHERE)
    start = plan(problem)
    start_file = tmp_path / "start.json"
    start_file.write_text(json.dumps(start.to_dict()))
    parser = argparse.ArgumentParser()
    optimize_command.register(parser.add_subparsers())
    out = tmp_path / "result.json"
    args = parser.parse_args(["optimize", "--problem", str(problem_file), "--iterations", "2",
                              "--start", str(start_file), "--out", str(out)])
    assert args.func(args) == 0
    data = json.loads(out.read_text())
    assert data["initial_q1"] == pytest.approx(start.q1, rel=1e-9)
    assert data["history"][0]["sdp_calls"] == 1  # no planning: the start is certified
    check_result(problem, optimize(problem, iterations=1, start=data))
    # A contact pushed 1 cm off the sphere is refused, not projected back.
    doctored = start.to_dict()
    doctored["contacts"][1]["position"] = (np.array(doctored["contacts"][1]["position"])
                                           * 1.01).tolist()
    with pytest.raises(InputError) as error:
        optimize(problem, start=doctored)
    assert error.value.field == "start.contacts[1].position"
    doctored = start.to_dict()
    doctored["contacts"][0]["force"] = [0.0, 0.0, 0.0]
    with pytest.raises(InputError) as error:
        optimize(problem, start=doctored)
    assert error.value.field == "start"
    start_file.write_text("{not json")
    with pytest.raises(InputError) as error:
        args.func(args)
    assert error.value.field == "--start"


def facets_of(shape, normals):
    facet_normals = np.array([f.normal for f in shape.facets])
    return [int(np.argmax(facet_normals @ n)) for n in normals]


def diamond_search():
    """Return a search on the diamond (its unit frame) and its facet search."""
    problem = load_problem(CONFIG / "diamond.yaml")
    search = Search(problem, plan(problem), None, None, 0.0)
    return search, FacetSearch(search.shape, 3, search.base, search.weight, 0.5)


def test_the_facet_bound_holds_and_the_scored_q1_is_the_exact_q1():
    search, finder = diamond_search()
    rng = np.random.default_rng(0)
    rows = rng.integers(0, len(search.shape.facets), size=(40, 3))
    bounds = finder.upper_bounds(rows)
    for facets, bound in zip(rows, bounds):
        for _ in range(5):
            parameters = rng.normal(scale=[0.3, 0.3, 2.0] * 3)
            points, normals, edges, outside = finder.grasp_parts(tuple(facets), parameters)
            assert np.all(search.shape.region_distance(points) < 1e-9)
            assert facets_of(search.shape, normals) == list(facets)
            # Independently: qhull on the world frame's wrenches (quality.exact_q1).
            q1 = search.exact_q1(Grasp(points, normals, edges))
            assert finder.q1(tuple(facets), parameters) == pytest.approx(
                q1 - OUTSIDE_PENALTY * outside, abs=1e-9)
            # No force closure where the bound is not positive.
            assert q1 <= max(bound, 0.0) + 1e-12
    # And for polished grasps, most with force closure.
    positive = 0
    for assignment in list(finder.ranked())[::40]:
        finder.polish(assignment, 60)
        assert assignment.q1 <= assignment.bound + 1e-12
        positive += assignment.q1 > 0
    assert positive > 10


# The best grasp of the diamond an independent search found (bench/bench_optimization.py:
# differential evolution of the exact Q1 over every facet triple, not the optimiser).
DIAMOND_REFERENCE = 0.1491


def test_the_diamond_ends_within_2_percent_of_its_reference_from_several_starts(monkeypatch):
    # The facet search never sees the start (nor the problem's seed): it runs once here and
    # is reused for the other starts, which keeps this test to ~1 minute.
    best, found = FacetSearch.best, []

    def once(self, should_stop):
        found[:] = found or [best(self, should_stop)]
        return copy.deepcopy(found[0])  # best_on_facets polishes the kept assignments

    monkeypatch.setattr(FacetSearch, "best", once)
    problem = load_problem(CONFIG / "diamond.yaml")
    shape = problem.object.shape
    for plan_seed, problem_seed in [(0, 0), (2, 0), (5, 2)]:
        start = plan(dataclasses.replace(problem, seed=plan_seed))
        seeded = dataclasses.replace(problem, seed=problem_seed)
        result = optimize(seeded, "alternation", iterations=3, start=start)
        check_result(seeded, result)
        assert result.q1 >= 0.98 * DIAMOND_REFERENCE, (plan_seed, problem_seed, result.q1)
        assert facets_of(shape, [c.normal for c in start.contacts]) != \
            facets_of(shape, [c.normal for c in result.contacts])
        assert "facet search: assignments 2925" in result.message


def test_a_binary_search_without_its_bmi_ends_once_a_climb_leaves_its_grasp(
        monkeypatch, short_facet_search):
    # On a cube the facet search's grasp stops the BMI (no Algorithm 1 step): each r is a
    # climb from the best grasp, which does not depend on r. Once one ends where it
    # began, the search ends: before, every later r climbed the same way again and
    # recorded the same grasp (its history repeated its last entry).
    climbs = []
    climb = search_module._climb

    def watched(step, evaluation):
        climbs.append(evaluation)
        return climb(step, evaluation)

    monkeypatch.setattr(search_module, "_climb", watched)
    cube = [[x, y, z] for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)]
    problem = problem_from_dict({"object": {"type": "polyhedron", "vertices": cube},
                                 "contacts": 3, "friction_coefficient": 0.5,
                                 "cone": "linearized", "cone_edges": 4})
    result = optimize(problem, "binary-search", iterations=8)
    check_result(problem, result)
    history = result.history
    assert all((a["lower_bound"], a["q1"]) != (b["lower_bound"], b["q1"])
               for a, b in zip(history, history[1:]))
    # No climb twice from one grasp, and it stopped before its 8 iterations.
    assert len({id(e) for e in climbs}) == len(climbs)
    assert len(history) - 1 < 8
    assert result.message.startswith(f"{len(history) - 1} iterations")


def test_a_climb_that_learned_collision_planes_is_climbed_again(monkeypatch,
                                                                short_facet_search):
    # A robot's climb may learn face planes (hand_posture.separations) and climb otherwise
    # next time though it left its grasp unmoved: the search goes on. Stood in for here by
    # a count of planes that grows at every climb.
    learned, climbs = itertools.count(), []
    climb = search_module._climb

    def watched(step, evaluation):
        climbs.append(evaluation)
        return climb(step, evaluation)

    monkeypatch.setattr(search_module, "_climb", watched)
    monkeypatch.setattr(search_module, "_separations", lambda search: next(learned))
    cube = [[x, y, z] for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)]
    problem = problem_from_dict({"object": {"type": "polyhedron", "vertices": cube},
                                 "contacts": 3, "friction_coefficient": 0.5,
                                 "cone": "linearized", "cone_edges": 4})
    check_result(problem, optimize(problem, "binary-search", iterations=8))
    assert len({id(e) for e in climbs}) < len(climbs)  # climbed again from a grasp
