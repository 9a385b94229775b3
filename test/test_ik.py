"""Tests for IK by sequential SDP, the reachability map and their commands."""

import csv
import json
import pickle

import numpy as np
import pytest
from scipy.optimize import least_squares
from conftest import SKEW_CHAIN_URDF

from grasp_bmi_ros import cli
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.point_chain import PointChain, ReachBound
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.planner.ik import (IkMethod, IkOptions, IkProblem, IkSolver, RobotPoint,
                                      solve_ik)
from grasp_bmi_ros.planner.reachability import (CSV_NAME, HISTOGRAM_NAME, SCATTER_NAME,
                                                ReachabilityJob, run_reachability,
                                                write_outputs)


@pytest.fixture(scope="module")
def robot():
    return load_robot("irb140_robotiq")


@pytest.fixture(scope="module")
def solver(robot):
    return IkSolver(robot)


def reachable_targets(robot, point, count, seed, link="palm"):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        posture = {name: rng.uniform(lower, upper)
                   for name, (lower, upper) in robot.joint_limits().items()}
        pose = robot.forward_kinematics(posture)[link]
        yield pose[:3, :3] @ point + pose[:3, 3]


def test_reachable_targets_converge_to_postures_that_yourdfpy_confirms(robot, solver):
    for target in reachable_targets(robot, solver.point, 6, seed=5):
        result = solver.solve(target)
        assert result.status == "converged", result.message
        pose = robot.forward_kinematics_yourdfpy(result.joint_positions)["palm"]
        reached = pose[:3, :3] @ solver.point + pose[:3, 3]
        np.testing.assert_allclose(reached, target, atol=1e-3)
        np.testing.assert_allclose(result.reached_point, reached, atol=1e-12)
        for name, (lower, upper) in robot.joint_limits().items():
            assert lower <= result.joint_positions[name] <= upper, name
        assert result.seconds > 0


def test_ik_on_a_robot_with_skewed_prismatic_and_continuous_joints():
    skew = load_robot(SKEW_CHAIN_URDF)
    solver = IkSolver(skew, "e", (0.05, 0.02, 0.01))
    rng = np.random.default_rng(0)
    for _ in range(3):
        posture = {name: rng.uniform(-np.pi, np.pi) if lower is None
                   else rng.uniform(lower, upper)
                   for name, (lower, upper) in skew.joint_limits().items()}
        pose = skew.forward_kinematics(posture)["e"]
        target = pose[:3, :3] @ solver.point + pose[:3, 3]
        result = solver.solve(target)
        assert result.status == "converged", result.message
        pose = skew.forward_kinematics_yourdfpy(result.joint_positions)["e"]
        np.testing.assert_allclose(pose[:3, :3] @ solver.point + pose[:3, 3], target,
                                   atol=1e-3)
    assert solver.solve([3.0, 3.0, 3.0]).status == "infeasible"


def test_a_target_at_joint_limit_corners_is_decided_by_restarts(robot):
    corner = {"joint1": -3.14159265359, "joint2": 1.91986218, "joint3": 0.87266463,
              "joint4": -3.4906585, "joint5": 2.0943951, "joint6": 6.98131701}
    point = np.array([0.05, 0.01, 0.0])
    pose = robot.forward_kinematics(corner)["link_6"]
    target = pose[:3, :3] @ point + pose[:3, 3]
    # Without the polish 2 attempts were not enough (the restarts decided it); now they
    # may be: either way nothing unverified is reported.
    short = IkSolver(robot, "link_6", point, options=IkOptions(attempts=2)).solve(target)
    assert short.status in ("converged", "not_converged")
    if short.status == "converged":
        pose = robot.forward_kinematics_yourdfpy(short.joint_positions)["link_6"]
        np.testing.assert_allclose(pose[:3, :3] @ point + pose[:3, 3], target, atol=1e-3)
    result = IkSolver(robot, "link_6", point).solve(target)
    assert result.status == "converged", result.message
    pose = robot.forward_kinematics_yourdfpy(result.joint_positions)["link_6"]
    np.testing.assert_allclose(pose[:3, :3] @ point + pose[:3, 3], target, atol=1e-3)


def test_a_target_beyond_the_reach_bound_is_proved_without_an_sdp(robot, solver):
    target = np.array([5.0, 0.0, 0.0])
    result = solver.solve(target)
    assert result.status == "infeasible" and "at least" in result.message
    assert result.joint_positions is None and result.sdp_calls == 0
    assert result.method == IkMethod.REACH_BOUND
    # The bound is a lower bound on the distance of every posture, and a close one: the
    # outstretched arm (found by bounded least squares) gets within 1 cm of it.
    chain = solver.point_chain
    closest = least_squares(lambda v: chain(v)[0] - target, np.zeros(len(chain.names)),
                            jac=lambda v: chain(v)[1], bounds=(chain.lower, chain.upper))
    distance = np.linalg.norm(closest.fun)
    assert distance - 0.01 < result.distance_bound <= distance
    for reached in reachable_targets(robot, solver.point, 100, seed=2):
        assert result.distance_bound <= np.linalg.norm(reached - target)


def test_reach_bound_holds_for_random_postures_of_a_skewed_chain():
    skew = load_robot(SKEW_CHAIN_URDF)
    point = np.array([0.05, 0.02, 0.01])
    bound = ReachBound.of(skew, "e", point, skew.joint_limits())
    rng = np.random.default_rng(1)
    targets = rng.normal(size=(50, 3))
    for _ in range(100):
        posture = {name: rng.uniform(-np.pi, np.pi) if lower is None
                   else rng.uniform(lower, upper)
                   for name, (lower, upper) in skew.joint_limits().items()}
        pose = skew.forward_kinematics(posture)["e"]
        reached = pose[:3, :3] @ point + pose[:3, 3]
        for target in targets:
            assert bound.distance(target) <= np.linalg.norm(reached - target) + 1e-12


@pytest.mark.parametrize("source, link", [(SKEW_CHAIN_URDF, "e"),
                                          ("arm7_parallel_gripper", "right_finger")])
def test_point_chain_matches_forward_kinematics_and_its_jacobian(source, link):
    # The gripper's right finger mimics the left one: its column adds into the leader's.
    robot = load_robot(source)
    point = np.array([0.05, 0.02, 0.01])
    chain = PointChain(robot, link, point, robot.joint_limits())
    rng = np.random.default_rng(4)
    values = rng.uniform(np.maximum(chain.lower, -1.0), np.minimum(chain.upper, 1.0))
    pose = robot.forward_kinematics(dict(zip(chain.names, values)))[link]
    reached, jacobian = chain(values)
    np.testing.assert_allclose(reached, pose[:3, :3] @ point + pose[:3, 3], atol=1e-12)
    for k in range(len(values)):
        step = np.zeros(len(values))
        step[k] = 1e-6
        numeric = (chain(values + step)[0] - chain(values - step)[0]) / 2e-6
        np.testing.assert_allclose(jacobian[:, k], numeric, atol=1e-8)


def test_ik_of_a_mimic_finger_is_confirmed_by_yourdfpy():
    gripper = load_robot("arm7_parallel_gripper")
    solver = IkSolver(gripper, "right_finger", (0.0, 0.0, 0.05))
    assert "left_finger_joint" in solver.point_chain.names
    (target,) = reachable_targets(gripper, solver.point, 1, seed=3, link="right_finger")
    result = solver.solve(target)
    assert result.status == "converged", result.message
    pose = gripper.forward_kinematics_yourdfpy(result.joint_positions)["right_finger"]
    np.testing.assert_allclose(pose[:3, :3] @ solver.point + pose[:3, 3], target, atol=1e-4)


def test_every_path_to_a_reachable_target_ends_in_a_confirmed_posture(robot, monkeypatch):
    targets = list(reachable_targets(robot, np.array([0.0, 0.046, 0.0]), 5, seed=11))
    local_first, relaxation_first = IkSolver(robot), IkSolver(
        robot, options=IkOptions(local_first=False))
    calls = {}
    for name, solver in [("local", local_first), ("relaxation", relaxation_first)]:
        results = [solver.solve(target) for target in targets]
        calls[name] = [result.sdp_calls for result in results]
        for target, result in zip(targets, results):
            assert result.status == "converged", result.message
            # The method matches the SDP calls: none from the rest posture, one (the loose
            # first relaxation) for a polish from its point.
            assert result.method == {0: IkMethod.REST_POLISH,
                                     1: IkMethod.RELAXATION_POLISH}[result.sdp_calls]
            pose = robot.forward_kinematics_yourdfpy(result.joint_positions)["palm"]
            np.testing.assert_allclose(pose[:3, :3] @ solver.point + pose[:3, 3], target,
                                       atol=1e-4)
    # From the rest posture 3 of these 5 need no SDP, the others (and every one when the
    # relaxation comes first) the loose first relaxation and a polish about its point.
    assert calls["local"].count(0) >= 3 and calls["relaxation"] == [1] * 5
    assert max(calls["local"]) == 1
    # Without the joint-space polish, Algorithm 1 decides as before.
    monkeypatch.setattr(relaxation_first.point_chain, "polish", lambda *args: None)
    result = relaxation_first.solve(targets[0])
    assert result.status == "converged" and result.sdp_calls > 1, result.message
    assert result.method == IkMethod.SEQUENTIAL_SDP
    # polish=False is that path, without the wasted loose relaxation: one SDP fewer.
    alone = IkSolver(robot, options=IkOptions(polish=False)).solve(targets[0])
    assert alone.method == IkMethod.SEQUENTIAL_SDP
    assert alone.sdp_calls == result.sdp_calls - 1, (alone.sdp_calls, result.sdp_calls)
    pose = robot.forward_kinematics_yourdfpy(result.joint_positions)["palm"]
    np.testing.assert_allclose(pose[:3, :3] @ relaxation_first.point + pose[:3, 3],
                               targets[0], atol=1e-3)


def test_an_unreachable_target_within_reach_is_proved_by_the_relaxations(robot):
    # joint1 in [0, 1] cannot turn the arm to -y; the target is well within its reach.
    limits = robot.joint_limits({"joint1": [0.0, 1.0]})
    target = (0.0, -0.8, 0.35)
    solver = IkSolver(robot, limits=limits)
    assert solver.reach.distance(target) < 0
    # The palm centre is 3e-7 m off joint6's axis: joint6 stays out of the SDP, and the
    # proof is the relaxed distance, which must beat twice that offset.
    assert solver.chain.dropped == ("joint6",) and 0 < solver.chain.offset < 1e-6
    result = solver.solve(target)
    assert result.status == "infeasible" and "at least" in result.message
    assert result.joint_positions is None and result.sdp_calls == 2
    assert result.distance_bound > 0.1 and result.method == IkMethod.DISTANCE_RELAXATION
    # With every joint in the SDP an infeasible relaxation (a Farkas certificate) or the
    # distance relaxation proves it.
    off_axis = IkSolver(robot, "link_6", (0.05, 0.01, 0.0), limits=limits)
    assert off_axis.chain.dropped == ()
    proof = off_axis.solve(target)
    assert proof.status == "infeasible" and proof.method in (
        IkMethod.RELAXATION_CERTIFICATE, IkMethod.DISTANCE_RELAXATION)


def test_an_almost_solved_distance_relaxation_bounds_less(robot, monkeypatch):
    # AlmostSolved meets only Clarabel's reduced tolerances: its duality gap (5e-5 absolute
    # and relative) comes off the proved distance.
    limits = robot.joint_limits({"joint1": [0.0, 1.0]})
    target = (0.0, -0.8, 0.35)
    solved = IkSolver(robot, limits=limits).solve(target)
    solver = IkSolver(robot, limits=limits)
    solve = solver.distance_relaxation.solve

    def almost(q, *args, **kwargs):
        solution = solve(q, *args, **kwargs)
        assert solution.solver_status == "Solved"
        solution.solver_status = "AlmostSolved"
        return solution

    monkeypatch.setattr(solver.distance_relaxation, "solve", almost)
    almost_result = solver.solve(target)
    assert solved.status == almost_result.status == "infeasible"
    assert almost_result.distance_bound == pytest.approx(
        solved.distance_bound - 5e-5 * (1 + solved.distance_bound), abs=1e-9)


def test_a_target_just_past_the_relaxations_boundary_is_proved_by_a_tight_sdp(robot):
    # The fast path's loose first relaxation does not decide; the tight one in Algorithm 1
    # (or the distance relaxation) does, within a few SDPs and without restarts.
    limits = robot.joint_limits({"joint1": [0.0, 1.0]})
    direction = np.array([0.6, -0.3, 0.5]) / np.linalg.norm([0.6, -0.3, 0.5])
    result = IkSolver(robot, limits=limits).solve(1.104 * direction)
    assert result.status == "infeasible" and result.sdp_calls <= 4
    assert result.method in (IkMethod.RELAXATION_CERTIFICATE, IkMethod.DISTANCE_RELAXATION)


def test_solve_ik_with_another_link_point_and_limits():
    problem = IkProblem(target=(0.4, 0.2, 0.6), link="link_6", point=(0.05, 0, 0),
                        joint_limits_override={"joint1": [0.0, 1.0]})
    result = solve_ik(problem)
    assert result.status == "converged", result.message
    assert 0.0 <= result.joint_positions["joint1"] <= 1.0
    assert result.link == "link_6" and result.link_point == [0.05, 0, 0]
    # joint1 cannot turn the outstretched arm to the other side of the base.
    assert solve_ik(IkProblem(target=(-0.85, 0.0, 0.35), link="link_6",
                              joint_limits_override={"joint1": [0.0, 1.0]},
                              point=(0.05, 0, 0))).status == "infeasible"


@pytest.mark.parametrize("problem, field, words", [
    (IkProblem(target=(0.5, 0, 0.5), robot="<robot name='x'><link name='a'></robot>"),
     "robot.urdf", "not well-formed"),
    (IkProblem(target=(0.5, 0, 0.5), link="nowhere"), "ik.link", "unknown link"),
    (IkProblem(target=(np.nan, 0, 0.5)), "ik.target", "finite"),
    (IkProblem(target=(0.5, 0)), "ik.target", "3 numbers"),
    (IkProblem(target=(0.5, 0, 0.5), point=("a", 0, 0)), "ik.point", "3 numbers"),
    (IkProblem(target=(0.5, 0, 0.5), joint_limits_override={"joint9": [0, 1]}),
     "robot.joint_limits_override", "unknown joint"),
])
def test_bad_input_names_its_field(problem, field, words):
    with pytest.raises(InputError) as caught:
        solve_ik(problem)
    assert caught.value.field == field
    assert words in caught.value.reason


def test_a_face_that_does_not_exist_is_bad_input(robot):
    with pytest.raises(InputError) as caught:
        robot.box_face("finger_1_link_3", "+q")
    assert caught.value.field == "robot.contact_faces"


def test_ik_on_a_link_without_a_box_moves_its_origin_and_says_so(robot, main, capsys):
    assert robot.first_box("link_5") is None
    solver = IkSolver(robot, "link_5")
    assert solver.point.tolist() == [0.0, 0.0, 0.0]
    (target,) = reachable_targets(robot, np.zeros(3), 1, seed=8, link="link_5")
    result = solver.solve(target)
    assert result.status == "converged", result.message
    assert "link_5 has no collision box: its point is the link frame's origin" \
        in result.message
    pose = robot.forward_kinematics_yourdfpy(result.joint_positions)["link_5"]
    np.testing.assert_allclose(pose[:3, 3], target, atol=1e-3)
    argv = ["ik", "--link", "link_5", "--target", ",".join(f"{v:.6f}" for v in target)]
    assert main(argv) == 0
    assert "link frame's origin" in capsys.readouterr().err


def test_small_reachability_map_writes_csv_and_pictures(tmp_path):
    job = ReachabilityJob(samples=20, box_center=(0.9, 0.0, 0.35), box_size=0.6, seed=3,
                          workers=2)
    seen = []
    reach_map = run_reachability(job, lambda done, total: seen.append((done, total)))
    assert seen[-1] == (20, 20)
    paths = write_outputs(reach_map, job, tmp_path)
    with open(tmp_path / CSV_NAME) as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 20
    assert {row["status"] for row in rows} <= {"converged", "infeasible", "not_converged"}
    for row in rows:
        # A decided sample names its method, an undecided one none.
        assert (row["method"] in set(IkMethod)) == (row["status"] != "not_converged"), row
    summary = reach_map.summary()
    assert summary["counts"]["converged"] > 0 and summary["counts"]["infeasible"] > 0
    for name in (SCATTER_NAME, HISTOGRAM_NAME):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(paths) == {"csv", "scatter", "histogram"}


def test_a_problem_and_a_job_are_the_robot_point_their_solvers_are_built_from():
    point = RobotPoint(link="link_6", point=(0.05, 0.0, 0.0),
                       joint_limits_override={"joint1": [0.0, 1.0]})
    problem = IkProblem(target=(0.4, 0.2, 0.6), **vars(point))
    job = ReachabilityJob(samples=1, box_center=(0.9, 0.0, 0.35), box_size=0.6, **vars(point))
    # A worker process or Ray actor receives the pickled job and builds its own solver.
    for spec in (problem, pickle.loads(pickle.dumps(job))):
        assert isinstance(spec, RobotPoint)
        solver = spec.build()
        assert solver.link == "link_6" and solver.point.tolist() == [0.05, 0.0, 0.0]
        assert solver.limits["joint1"] == (0.0, 1.0)


def test_reachability_runs_on_a_local_ray_instance(tmp_path):
    ray = pytest.importorskip("ray")
    job = ReachabilityJob(samples=4, box_center=(0.9, 0.0, 0.35), box_size=0.6,
                          ray_address="local", workers=1)
    try:
        reach_map = run_reachability(job)
    finally:
        ray.shutdown()
    assert len(reach_map.statuses) == 4


@pytest.fixture
def main():
    """Return the real ``grasp-bmi`` entry point (it registers every subcommand)."""
    return cli.main


def test_ik_command_exit_codes_and_json(main, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["ik", "--target", "0.6,0.1,0.5", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["status"] == "converged" and data["link"] == "palm"
    assert data["method"] == "rest_polish" and data["sdp_calls"] == 0
    # The paper's path: the first relaxation before any local solve.
    assert main(["ik", "--target", "0.6,0.1,0.5", "--relaxation-first", "--out",
                 str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["status"] == "converged" and data["sdp_calls"] >= 1
    assert data["method"] in ("relaxation_polish", "sequential_sdp")
    assert set(data["joint_positions"]) == set(load_robot("irb140_robotiq").movable_joints)
    assert main(["ik", "--target", "5,0,0", "--out", str(out)]) == 1
    assert json.loads(out.read_text())["status"] == "infeasible"
    assert json.loads(out.read_text())["method"] == "reach_bound"
    capsys.readouterr()
    for argv, field in [(["ik", "--target", "nan,0,0"], "--target"),
                        (["ik", "--target", "1,0"], "--target"),
                        (["ik", "--target", "1,0,0", "--link", "nowhere"], "ik.link"),
                        (["ik", "--target", "1,0,0", "--robot", "/no/such.urdf"],
                         "robot.urdf"),
                        (["ik", "--target", "1,0,0", "--out", "/no/such/dir/r.json"],
                         "--out")]:
        assert main(argv) == 2
        errors = capsys.readouterr().err.strip().splitlines()
        assert len(errors) == 1 and field in errors[0], errors


def test_reachability_command(main, tmp_path, capsys):
    assert main(["reachability", "--samples", "6", "--box-center", "0.9,0,0.35",
                 "--out", str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["samples"] == 6
    assert (tmp_path / CSV_NAME).exists()
    assert main(["reachability", "--samples", "6", "--box-center", "0.9,0,0.35",
                 "--relaxation-first", "--out", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    # Relaxation first, no sample is polished from the rest posture.
    assert summary["methods"]["rest_polish"] == 0
    assert sum(summary["methods"].values()) == 6 - summary["counts"]["not_converged"]
    with open(tmp_path / CSV_NAME) as stream:
        rows = list(csv.DictReader(stream))
    reachable = [row for row in rows if row["status"] == "converged"]
    assert reachable and all(int(row["sdp_calls"]) >= 1 for row in reachable)
    assert main(["reachability", "--samples", "0", "--box-center", "0.9,0,0.35",
                 "--out", str(tmp_path)]) == 2
    assert "samples" in capsys.readouterr().err
