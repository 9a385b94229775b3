"""A robot on a polyhedron: facets chosen first, pinned plans, proofs per finger and facet."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from test_cli_input import one_line, run_cli

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.finger_contacts import finger_geometry
from grasp_bmi_ros.grasp.kinematics import PostureCheck
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.unit_frame import UnitFrame
from grasp_bmi_ros.planner import GraspPlanner, GraspResult, optimization, robot_facets
from grasp_bmi_ros.planner.files import load_problem
from grasp_bmi_ros.planner.optimization import optimize
from grasp_bmi_ros.planner.start_grasp import verified_start
from grasp_bmi_ros.status import Status

ROOT = Path(__file__).resolve().parent
BOX = ROOT.parent / "config" / "robot_box.yaml"
# The plan of config/robot_box.yaml: fingers 1 and 2 on facet 1 (the -y end), the middle
# finger on facet 4 (+y).
START = ROOT / "data" / "robot_box_grasp.json"


def moved(problem, x):
    """Return the problem with the box at world x; the IRB140 reaches about 0.8 m."""
    pose = dataclasses.replace(problem.object.pose,
                               position=np.array([x, *problem.object.pose.position[1:]]))
    return dataclasses.replace(problem, object=dataclasses.replace(problem.object, pose=pose))


def test_a_box_beyond_reach_is_proved_ungraspable_finger_by_finger():
    problem = moved(load_problem(BOX), 1.6)
    result = GraspPlanner().plan(problem)
    assert result.status == Status.INFEASIBLE, result.message
    # Every pair is ruled out by its reach bound before any plan: no Algorithm 1 runs.
    assert result.facet_assignments == [] and result.sdp_calls == 0
    assert result.message.count("cannot reach facet") == 3 * 6
    assert "so no posture within the joint limits puts these fingers on the object's " \
        "admissible polygons" in result.message
    assert "no force-closure grasp exists" not in result.message


def test_a_finger_proved_off_a_facet_is_off_it_at_every_sampled_posture():
    problem = moved(load_problem(BOX), 1.2)
    choice = robot_facets.facet_choice(problem)
    assert (2, 5) in choice.unreachable and (2, 0) not in choice.unreachable
    assert len(choice.ordered) + choice.no_closure + choice.ruled_out == 6 ** 3
    for facets in choice.ordered:
        assert all((i, k) not in choice.unreachable for i, k in enumerate(facets))
    # An independent look: random postures within the limits never bring a proved face
    # nearer its facet's polygon than the gap the message claims.
    robot = problem.robot
    check = PostureCheck(robot.model, robot.limits)
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    rng = np.random.default_rng(0)
    for (i, k), (link, why) in choice.unreachable.items():
        gap = float(why.split("keeps the face ")[1].split(" m")[0]) if "keeps" in why else 0
        corners = finger_geometry(robot.model, link, robot.contact_faces[i][1]).face.vertices
        polygon = frame.to_world(frame.unit.facets[k].shrunk_polygon)
        for _ in range(20):
            joints = {name: rng.uniform(lo, hi) for name, (lo, hi) in robot.limits.items()}
            pose = check.poses(joints, [link])[link]
            face = np.asarray(corners) @ pose[:3, :3].T + pose[:3, 3]
            nearest = min(np.linalg.norm(a - b) for a in face for b in polygon)
            assert nearest >= gap * 0.999


@pytest.fixture(scope="module")
def pinned():
    problem = load_problem(BOX)
    return problem, GraspPlanner().plan(problem, facets=(1, 1, 4))


def test_a_pinned_plan_grasps_on_its_facets_verified_and_clear(pinned):
    problem, result = pinned
    assert result.status == Status.CONVERGED, result.message
    frame = UnitFrame(problem.object.shape, problem.object.pose)
    assert robot_facets.contact_facets(frame, result) == (1, 1, 4)
    for contact, k in zip(result.contacts, (1, 1, 4)):
        facet = frame.unit.facets[k]
        local = frame.from_world([contact.position])[0]
        assert np.linalg.norm(frame.unit.nearest_on_facet(k, local) - local) < 1e-6
        assert np.allclose(frame.vector_to_local([contact.normal])[0], facet.normal,
                           atol=1e-6)
    check = verify_force_closure([c.position for c in result.contacts],
                                 [c.normal for c in result.contacts],
                                 [c.force for c in result.contacts],
                                 problem.friction_coefficient, problem.object.pose.position,
                                 edges=[c.cone_edges for c in result.contacts], tol=1e-5,
                                 weight=problem.wrench_weights)
    assert check.ok, check.reasons
    assert result.min_clearance >= problem.clearance
    robot = problem.robot.model
    poses = robot.forward_kinematics_yourdfpy(result.joint_positions)
    for contact, (link, spec) in zip(result.contacts, problem.robot.contact_faces):
        face, pose = robot.box_face(link, spec.face), poses[link]
        assert np.allclose(pose[:3, :3] @ face.normal, -np.asarray(contact.normal),
                           atol=1e-4)


def test_optimize_on_the_box_climbs_above_its_start_on_its_facets(monkeypatch):
    # Only the start's facets here (the search of others plans them: many seconds).
    monkeypatch.setattr(robot_facets, "ROBOT_KEEP", 0)
    problem = load_problem(BOX)
    start = json.loads(START.read_text())
    reports = []
    result = optimize(problem, iterations=4, start=start, progress=reports.append)
    assert result.status == Status.CONVERGED, result.message
    assert result.q1 > 1.05 * start["q1"]
    assert result.q1_lower_bound <= result.q1
    assert result.contact_facets == [1, 1, 4]
    assert result.verification["posture"] and result.min_clearance >= 0.0
    # The pinned climb's entries count the whole run's SDPs, and the last is the result's
    # grasp, once.
    history = result.history
    assert all(a["sdp_calls"] < b["sdp_calls"] for a, b in zip(history, history[1:]))
    # After the start's certificate (1 SDP), the pinned search's own of it and a step.
    assert history[0]["sdp_calls"] == 1 and history[1]["sdp_calls"] >= 3
    # Its progress too: as one run's, never back in iterations, SDPs or bound.
    for key in ("iteration", "sdp_calls", "lower_bound"):
        values = [getattr(report, key) for report in reports]
        assert values == sorted(values), key
    assert all(report.sdp_calls >= history[report.iteration]["sdp_calls"]
               for report in reports)
    assert history[-1]["q1"] == pytest.approx(result.q1, rel=1e-12)


def _unpinchable_with_only(monkeypatch, ordered):
    """Return the pinch whose pads cannot pinch, planned on ``ordered`` alone, and a log.

    The stem's sides as fitted, not aligned (test_scenario), and the BMI choosing facets
    itself not settling first (it would prove the whole region at once): the
    per-assignment path alone. The log lists the facets planned; stops reach the
    planner between assignments only.
    """
    from grasp_bmi_ros.grasp import point_cloud
    from grasp_bmi_ros.planner.synthesis import new_result

    monkeypatch.setattr(point_cloud, "_aligned", lambda planes, band, size, center: planes)
    real_choice, real_plan = robot_facets.facet_choice, GraspPlanner.plan
    monkeypatch.setattr(robot_facets, "facet_choice", lambda p: dataclasses.replace(
        real_choice(p), ordered=ordered))
    planned = []

    def plan(self, problem, progress=None, should_stop=None, facets=None):
        if facets == ():
            return new_result(problem)
        planned.append(facets)
        return real_plan(self, problem, progress, None, facets)

    monkeypatch.setattr(GraspPlanner, "plan", plan)
    return load_problem(ROOT.parent / "config" / "scenario_pinch.yaml"), planned


def test_an_assignment_whose_relaxation_fails_is_ruled_out_and_no_more(monkeypatch):
    problem, _ = _unpinchable_with_only(monkeypatch, [(1, 3)])
    result = robot_facets.plan_on_facets(GraspPlanner(), problem)
    # The assignment is proved; the object, a cloud whose contact regions leave most of
    # its surface out, is not (synthesis.proof_for_object).
    assert result.status == Status.NOT_CONVERGED, result.message
    assert "that is no proof for the object itself: the contact regions are" in result.message
    [tried] = result.facet_assignments
    claim = tried["message"]
    assert tried["status"] == Status.INFEASIBLE and tried["facets"] == [1, 3]
    assert "left_finger on facet 1, right_finger on facet 3" in claim
    assert "D = blockdiag(I, J), torques about the object's centre" in claim
    assert "other facets, or a smaller G G', are not ruled out" in claim
    assert "puts these fingers on the object's admissible polygons" in result.message


def test_a_stop_between_two_assignments_is_a_cancellation(monkeypatch):
    problem, planned = _unpinchable_with_only(monkeypatch, [(1, 3), (3, 1)])
    # Asked once the first assignment is proved: the second is not planned, and one
    # assignment's proof is not the whole answer.
    result = robot_facets.plan_on_facets(GraspPlanner(), problem,
                                         should_stop=lambda: len(planned) >= 1)
    assert planned == [(1, 3)]
    assert result.status == Status.CANCELLED, result.message
    assert "cancelled on request" in result.message
    assert result.contacts == [] and result.verification is None


@pytest.fixture(scope="module")
def box():
    return load_problem(BOX)


def test_optimize_ranks_the_facet_assignments_once_for_its_plan_and_its_climbs(
        monkeypatch, box):
    monkeypatch.setattr(robot_facets, "ROBOT_KEEP", 0)
    built, given = [], []
    real = robot_facets.facet_choice

    def counted(problem):
        built.append(problem)
        return real(problem)

    monkeypatch.setattr(robot_facets, "facet_choice", counted)
    monkeypatch.setattr(optimization, "facet_choice", counted)
    # The plan (30 s) stands in as the start's grasp; the choice it gets is the climb's.
    start = verified_start(box, json.loads(START.read_text()))

    def plan_on_facets(planner, problem, progress, should_stop, choice):
        given.append(choice)
        return dataclasses.replace(start)

    monkeypatch.setattr(optimization, "plan_on_facets", plan_on_facets)
    result = optimize(box, iterations=1)
    assert result.status == Status.CONVERGED, result.message
    assert len(built) == 1 and given[0] is not None


def test_forgetting_a_grasp_drops_every_field_its_verification_wrote(monkeypatch, box):
    from grasp_bmi_ros.planner.synthesis import new_result

    written = set()
    record = GraspResult.record

    def watched(self, grasp, posture=None):
        before = dataclasses.asdict(self)
        record(self, grasp, posture)
        written.update(k for k, v in dataclasses.asdict(self).items() if v != before[k])

    monkeypatch.setattr(GraspResult, "record", watched)
    result = verified_start(box, json.loads(START.read_text()))
    result.contact_facets = [1, 1, 4]  # plan_on_facets': the grasp's facets
    assert {"contacts", "q1", "verification", "joint_positions", "link_poses",
            "min_clearance"} <= written
    # The pairs the collision check leaves out are the check's, not the grasp's.
    grasp_fields = written - {"self_collision_disabled"} | {"contact_facets"}
    kept = {k: v for k, v in dataclasses.asdict(result).items() if k not in grasp_fields}
    result.forget_grasp()
    blank = dataclasses.asdict(new_result(box))
    for name in grasp_fields:
        assert dataclasses.asdict(result)[name] == blank[name], name
    assert {k: v for k, v in dataclasses.asdict(result).items() if k in kept} == kept
    assert kept["facet_assignments"] and kept["self_collision_disabled"] is not None


def entry(i, **changes):
    """Return a change of the start's facet assignment i (a key None: removed)."""
    def change(start):
        record = start["facet_assignments"][i]
        record.update(changes)
        for key in [k for k, v in changes.items() if v is None]:
            del record[key]
    return change


@pytest.mark.parametrize("change, field", [
    (lambda start: start.update(facet_assignments="none"), "start.facet_assignments"),
    (entry(2, facets=[0, 9, 1]), "start.facet_assignments[2].facets"),
    (entry(0, facets=[0, 1]), "start.facet_assignments[0].facets"),
    (entry(0, facets=[True, 1, 1]), "start.facet_assignments[0].facets"),
    (entry(1, status="maybe"), "start.facet_assignments[1].status"),
    (entry(3, message=None), "start.facet_assignments[3]"),
    (entry(4, message=5), "start.facet_assignments[4].message"),
])
def test_a_start_with_a_malformed_facet_assignment_is_refused(box, change, field):
    start = json.loads(START.read_text())
    change(start)
    with pytest.raises(InputError) as error:
        optimize(box, start=start)
    assert error.value.field == field


def test_the_command_refuses_a_malformed_facet_assignment_in_one_line(tmp_path):
    start = json.loads(START.read_text())
    start["facet_assignments"][2]["facets"] = [0, 9, 1]
    path = tmp_path / "start.json"
    path.write_text(json.dumps(start))
    line = one_line(run_cli("optimize", "--problem", str(BOX), "--start", str(path)))
    assert "start.facet_assignments[2].facets: must list 3 facet indices in [0, 5]" in line
