"""Collision-free postures: the exact distance check, obstacles input, the Fig. 21 scene."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

from conftest import box_distances
import numpy as np
import pytest
import yaml

from grasp_bmi_ros.bmi import BilinearProgram
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.collision import (BehindFace, CollisionCheck, CollisionModel, Element,
                                           collision_elements)
from grasp_bmi_ros.grasp.kinematics import add_robot_kinematics, assign_joints
from grasp_bmi_ros.planner import GraspPlanner, load_problem, problem_from_dict

CONFIG = Path(__file__).resolve().parents[1] / "config"
COLLISIONCHECK = Path(__file__).resolve().parents[2] / "shared" / "tools" / "collisioncheck.py"
PLANNER = GraspPlanner()


@pytest.fixture(scope="module")
def table_result():
    problem = load_problem(CONFIG / "robot_cylinder_table.yaml")
    return problem, PLANNER.plan(problem)


def box_corners(robot, poses):
    """Base-frame corners of every link's collision box, from yourdfpy's FK."""
    for link, (size, origin) in robot.collision_boxes.items():
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        transform = poses[link] @ origin
        yield link, (local * np.asarray(size) / 2) @ transform[:3, :3].T + transform[:3, 3]


def test_fig21_can_with_table_and_clearance_is_collision_free(table_result, tmp_path):
    problem, result = table_result
    assert result.status == "converged", result.message
    data = result.to_dict()
    assert data["clearance"] == 0.005 and data["obstacles"][0]["type"] == "plane"
    assert data["min_clearance"] >= 0.005 - 1e-4 and data["min_clearance_link"]
    poses = problem.robot.model.forward_kinematics_yourdfpy(data["joint_positions"])
    for link, corners in box_corners(problem.robot.model, poses):
        assert corners[:, 2].min() >= 0.005 - 1e-9, link  # above the table
    if COLLISIONCHECK.exists():
        (tmp_path / "r.json").write_text(json.dumps(data))
        second = subprocess.run([sys.executable, str(COLLISIONCHECK), str(tmp_path / "r.json"),
                                 "--table-z", "0.0"], capture_output=True, text=True)
        assert second.returncode == 0, second.stdout


def scene(**changes):
    data = yaml.safe_load((CONFIG / "robot_cylinder_table.yaml").read_text())
    data.update(changes)
    return problem_from_dict(data)


def test_a_penetrating_posture_is_rejected_with_the_link_named(table_result):
    problem, result = table_result
    poses = problem.robot.model.forward_kinematics_yourdfpy(result.joint_positions)
    # A 1 cm ball where finger 1's middle phalanx is, and a table through the arm.
    centre = (poses["finger_1_link_2"] @ problem.robot.model.collision_boxes[
        "finger_1_link_2"][1])[:3, 3]
    ball = scene(object={"type": "sphere", "radius": 0.01, "position": centre.tolist()},
                 obstacles=[{"type": "plane", "point": [0, 0, 0.65], "normal": [0, 0, 1]}])
    report = CollisionCheck(CollisionModel.of_problem(ball)).check(poses)
    assert any(f.startswith("finger_1_link_2 is -") and "from object" in f
               for f in report.failures)
    lowest = min((corners[:, 2].min(), link)
                 for link, corners in box_corners(problem.robot.model, poses))
    assert lowest[0] < 0.65
    assert any(f.startswith(f"{lowest[1]} is -") and "obstacles[0]" in f
               for f in report.failures)
    assert report.min_clearance < -0.01 and report.min_clearance_link
    # The posture itself, at its own problem, passes with the contact elements touching.
    clean = CollisionCheck(CollisionModel.of_problem(problem)).check(poses)
    assert clean.failures == [] and clean.min_clearance == pytest.approx(
        result.min_clearance)


def test_plane_distance_is_exact_for_a_tilted_cylinder():
    origin = np.eye(4)
    origin[:3, :3] = [[1, 0, 0], [0, 0.6, -0.8], [0, 0.8, 0.6]]
    cylinder = Element("link", "cylinder", (0.05, 0.3), origin)
    angle = np.linspace(0, 2 * np.pi, 2001)
    rim = np.stack([0.05 * np.cos(angle), 0.05 * np.sin(angle), np.zeros_like(angle)], 1)
    ends = np.vstack([rim + [0, 0, 0.15], rim - [0, 0, 0.15]]) @ origin[:3, :3].T
    normal = np.array([0.0, 0.0, 1.0])
    exact = cylinder.plane_distance(np.eye(4), normal, -1.0)
    assert exact == pytest.approx(ends[:, 2].min() + 1.0, abs=1e-6)


def test_collision_elements_read_boxes_spheres_and_cylinders():
    urdf = """<robot name="r"><link name="a">
      <collision><geometry><box size="1 2 3"/></geometry></collision>
      <collision><origin xyz="0 0 1"/><geometry><sphere radius="0.5"/></geometry></collision>
      <collision><geometry><cylinder radius="0.1" length="2"/></geometry></collision>
    </link></robot>"""
    from grasp_bmi_ros.grasp.robot_model import load_robot
    elements = collision_elements(load_robot(urdf))
    assert [e.kind for e in elements] == ["box", "sphere", "cylinder"]
    assert elements[1].support()[0][0] == pytest.approx([0, 0, 1])
    # A cylinder: the octagons circumscribing its end disks (apothem r), flush with its
    # flat ends, hold it; a capsule would reach r past either end.
    points, radius = elements[2].support()
    assert radius == 0.0 and len(points) == 16
    assert np.allclose(np.abs(points[:, 2]), 1.0)
    assert np.allclose(np.linalg.norm(points[:, :2], axis=1) * np.cos(np.pi / 8), 0.1)
    from scipy.spatial import ConvexHull
    hull = ConvexHull(points)
    angle = np.linspace(0, 2 * np.pi, 720)
    rims = np.concatenate([np.column_stack([0.1 * np.cos(angle), 0.1 * np.sin(angle),
                                            np.full_like(angle, z)]) for z in (-1, 1)])
    assert np.max(rims @ hull.equations[:, :3].T + hull.equations[:, 3]) <= 1e-12


@pytest.mark.parametrize("obstacles, field", [
    ({"type": "plane"}, "obstacles"),
    ([{"type": "wall", "point": [0, 0, 0]}], "obstacles[0].type"),
    ([{"type": "plane", "normal": [0, 0, 1]}], "obstacles[0].point"),
    ([{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]}], "obstacles[0].normal"),
    ([{"type": "plane", "point": [0, 0], "normal": [0, 0, 1]}], "obstacles[0].point"),
    ([{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "size": 1}],
     "obstacles[0].size"),
    ([{"type": "box", "position": [0, 0, 0]}], "obstacles[0].size"),
    ([{"type": "box", "size": [1, -1, 1]}], "obstacles[0].size"),
    ([{"type": "box", "size": [1, 1, 1], "orientation": [0, 0, 0, 2]}],
     "obstacles[0].orientation"),
    (["table"], "obstacles[0]"),
])
def test_bad_obstacles_name_their_field(obstacles, field):
    with pytest.raises(InputError) as error:
        scene(obstacles=obstacles)
    assert error.value.field == field


@pytest.mark.parametrize("obstacles, field, words", [
    ([{"type": "plane", "point": [0, 0], "normal": [0, 0, 1]}], "obstacles[0].point",
     "3 numbers"),
    ([{"type": "box", "size": [1, 1, 1], "position": [0, float("nan"), 0]}],
     "obstacles[0].position", "finite"),
    ([{"type": "box", "size": "big"}], "obstacles[0].size", "3 numbers"),
])
def test_bad_obstacle_vectors_say_why(obstacles, field, words):
    with pytest.raises(InputError) as error:
        scene(obstacles=obstacles)
    assert error.value.field == field and words in error.value.reason


@pytest.mark.parametrize("key, value", [("obstacles", []), ("clearance", 0.01)])
def test_obstacles_and_clearance_need_a_robot(key, value):
    with pytest.raises(InputError) as error:
        problem_from_dict({"object": {"type": "sphere", "radius": 0.05}, key: value})
    assert error.value.field == key


def test_negative_clearance_is_refused():
    with pytest.raises(InputError) as error:
        scene(clearance=-0.01)
    assert error.value.field == "clearance"


def test_a_relaxation_infeasible_under_chosen_half_spaces_proves_nothing():
    # A box just under the palm: the first posture cuts it, the half-spaces picked from
    # that posture leave no grasp; that is no proof that no collision-free grasp exists.
    problem = scene(obstacles=[{"type": "box", "size": [0.1, 0.2, 0.05],
                                "position": [0.7, 0.0, 0.6]}], clearance=0.0)
    result = GraspPlanner().plan(problem)
    assert result.status != "infeasible"
    if result.status != "converged":
        # The last posture checked is reported, with the link closest to (or deepest in)
        # the object or the box.
        assert result.min_clearance < 0
        assert any(reason.startswith(f"{result.min_clearance_link} is {result.min_clearance:.3g}")
                   for reason in result.verification["reasons"])
    else:
        assert result.min_clearance >= -1e-4


def test_a_finger_link_inside_the_can_is_kept_behind_its_fingertips_face(tmp_path):
    # Seed 2's first posture has finger_1_link_2 3 mm and finger_2_link_2 0.3 mm inside the
    # can; behind their fingertips' face planes, the re-solve (warm-started from that
    # posture) is clear of it.
    problem = dataclasses.replace(load_problem(CONFIG / "robot_cylinder_linearized.yaml"),
                                  seed=2)
    planner = GraspPlanner()
    result = planner.plan(problem)
    assert result.status == "converged", result.message
    assert result.min_clearance >= -1e-4
    model = CollisionModel.of_problem(problem)
    # Which postures the polish and Algorithm 1 meet first depends on the path: when the
    # first one collided, what was learned is the fingertips' face planes.
    for structure in planner._built.values():
        pairs = structure.collisions.model.pairs
        behind = {model.elements[index].link for (index, _), half_space in pairs.items()
                  if isinstance(half_space, BehindFace)}
        assert behind <= {"finger_1_link_2", "finger_2_link_2", "finger_middle_link_2"}
    # Every link, by an independent FK and FCL, is clear of the can.
    poses = problem.robot.model.forward_kinematics_yourdfpy(result.joint_positions)
    report = CollisionCheck(model).check(poses)
    assert report.failures == [] and report.min_clearance >= -1e-4
    if COLLISIONCHECK.exists():
        (tmp_path / "r.json").write_text(json.dumps(result.to_dict()))
        second = subprocess.run([sys.executable, str(COLLISIONCHECK), str(tmp_path / "r.json")],
                                capture_output=True, text=True)
        assert second.returncode == 0, second.stdout


def test_behind_face_rows_are_the_parent_links_distance_behind_the_face_plane():
    problem = load_problem(CONFIG / "robot_cylinder_linearized.yaml")
    robot = problem.robot.model
    model = CollisionModel.of_problem(problem)
    face = model.faces["finger_1_link_2"]
    assert face.link == "finger_1_link_3"
    (index, element), = [(k, e) for k, e in enumerate(model.elements)
                         if e.link == "finger_1_link_2"]
    program = BilinearProgram()
    variables = add_robot_kinematics(program, robot, links=["finger_1_link_3"])
    rows = face.rows(program, variables, element, 0.001)
    rng = np.random.default_rng(0)
    for _ in range(3):
        joints = {name: rng.uniform(lower, upper)
                  for name, (lower, upper) in robot.joint_limits().items()}
        point = np.zeros(program.num_variables)
        assign_joints(point, variables, joints)
        poses = robot.forward_kinematics_yourdfpy(joints)
        to_tip = np.linalg.inv(poses["finger_1_link_3"]) @ poses["finger_1_link_2"]
        corners, _ = element.support()
        in_tip = corners @ to_tip[:3, :3].T + to_tip[:3, 3]
        expected = -(in_tip - face.point) @ face.normal - 0.001
        assert np.allclose([row.evaluate(point) for row in rows], expected, atol=1e-9)


def test_a_box_obstacle_is_passed_on_the_objects_side():
    # A link 27 mm deep in a 50 mm table top under the can leaves by the top, the can's
    # side, though the bottom is nearer.
    problem = load_problem(Path(__file__).parent / "data" / "robot_cylinder_box_table.yaml")
    model = CollisionModel.of_problem(problem)
    table = model.targets["obstacles[0]"]
    points = np.array([[0.8, 0.05, 0.6919 - 0.027], [0.82, 0.05, 0.6919 - 0.027]])
    normal = table.separating_direction(points[0], points, model.targets["object"].centre)
    assert np.allclose(normal, [0, 0, 1]) and table.support_value(normal) == \
        pytest.approx(0.6919)
    assert np.allclose(table.separating_direction(points[0], points), [0, 0, -1])


def test_fig21_can_on_a_box_table_is_clear_of_can_table_and_itself(tmp_path):
    import fcl
    problem = load_problem(CONFIG / "robot_cylinder_box_table.yaml")
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    assert result.min_clearance >= 0.002 - 1e-4 and result.min_self_clearance >= -1e-4
    # Re-measured here with FCL objects of our own, at yourdfpy's poses of the reported
    # joints: every link 2 mm from the table top (a finger passes under the can) ...
    table = problem.obstacles[0]
    table_object = fcl.CollisionObject(fcl.Box(*table.size),
                                       fcl.Transform(np.eye(3), table.pose.position))
    least = box_distances(problem.robot.model, result.joint_positions, table_object)
    lowest = min(least, key=least.get)
    assert least[lowest] >= 0.002 - 1e-4 and lowest.startswith("finger_"), (lowest, least)
    assert least[lowest] < 0.004  # the table is what shapes this grasp
    # ... and the can, by the shared checker.
    if COLLISIONCHECK.exists():
        (tmp_path / "r.json").write_text(json.dumps(result.to_dict()))
        second = subprocess.run([sys.executable, str(COLLISIONCHECK), str(tmp_path / "r.json")],
                                capture_output=True, text=True)
        assert second.returncode == 0 and "collision-free" in second.stdout, second.stdout
