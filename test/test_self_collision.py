"""Self-collision: the pairs checked, the keys that change them, and a planner kept off it."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.collision import CollisionCheck, CollisionModel, collision_elements
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.grasp.self_collision import (SelfSeparation, placed, self_collision_pairs,
                                                signed_distance)
from grasp_bmi_ros.planner import GraspPlanner, load_problem, problem_from_dict

CONFIG = Path(__file__).resolve().parents[1] / "config"
SHIPPED = Path(__file__).resolve().parents[1] / "grasp_bmi_ros" / "robots"
FINGER = "finger_middle_link_2"


def camera_urdf(poses, robot, overlap):
    """Return the shipped robot with a 12 mm camera cube fixed to the palm.

    The cube sits ``overlap`` m into the middle finger's second phalanx (its box's +y
    side) as it is at ``poses``.
    """
    box = robot.first_box(FINGER)
    shift = np.eye(4)
    shift[1, 3] = box.size[1] / 2 + 0.006 - overlap
    in_palm = np.linalg.inv(poses["palm"]) @ poses[FINGER] @ box.origin @ shift
    xyz = " ".join(map(str, in_palm[:3, 3]))
    rpy = " ".join(map(str, Rotation.from_matrix(in_palm[:3, :3]).as_euler("xyz")))
    camera = (f'<link name="palm_camera"><collision><origin xyz="{xyz}" rpy="{rpy}"/>'
              '<geometry><box size="0.012 0.012 0.012"/></geometry></collision></link>'
              '<joint name="palm_camera_joint" type="fixed"><parent link="palm"/>'
              '<child link="palm_camera"/></joint></robot>')
    return (SHIPPED / "irb140_robotiq.urdf").read_text().replace("</robot>", camera)


@pytest.fixture(scope="module")
def camera_scene():
    """Return the Fig. 21 can problem, a camera on the palm where its grasp puts a finger."""
    problem = load_problem(CONFIG / "robot_cylinder.yaml")
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    poses = problem.robot.model.forward_kinematics_yourdfpy(result.joint_positions)
    data = yaml.safe_load((CONFIG / "robot_cylinder.yaml").read_text())
    data["robot"]["urdf"] = camera_urdf(poses, problem.robot.model, overlap=0.003)
    data.update(max_iterations=40, attempts=1)
    return data


def camera_penetration(problem, joints):
    """Signed FCL distance of the camera cube to the middle finger's box at ``joints``."""
    robot = problem.robot.model
    poses = robot.forward_kinematics_yourdfpy(joints)
    elements = {e.link: e for e in collision_elements(robot)}
    return signed_distance(placed(elements["palm_camera"], poses["palm_camera"]),
                           placed(elements[FINGER], poses[FINGER]))


def with_robot(data, **robot):
    data = dict(data, robot={**data["robot"], **robot})
    return problem_from_dict(data)


def test_without_self_collision_the_finger_goes_through_the_camera(camera_scene):
    problem = with_robot(camera_scene, self_collision=False)
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    assert camera_penetration(problem, result.joint_positions) < -0.002
    assert result.min_self_clearance is None and result.self_collision_disabled == []


def test_the_planner_keeps_the_finger_off_the_camera(camera_scene):
    problem = with_robot(camera_scene)
    result = GraspPlanner().plan(problem)
    # Never converged with the finger in the camera: either kept off it, or not converged.
    if result.status == "converged":
        assert camera_penetration(problem, result.joint_positions) >= -1e-4
        assert result.min_self_clearance >= -1e-4
    else:
        assert result.min_self_clearance < 0
    assert result.status == "converged", result.message  # measured: 4 SDPs
    assert ["palm", "palm_camera", "adjacent"] in result.self_collision_disabled


def test_an_allowed_pair_is_not_checked_and_is_reported(camera_scene):
    problem = with_robot(camera_scene, allowed_collisions=[["palm_camera", FINGER]])
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    assert camera_penetration(problem, result.joint_positions) < -0.002
    assert sorted(["palm_camera", FINGER]) + ["allowed"] in result.self_collision_disabled
    assert result.min_self_clearance_pair != sorted(["palm_camera", FINGER])


def test_a_self_collision_is_reported_with_its_links_and_a_separating_plane(camera_scene):
    problem = with_robot(camera_scene, self_collision=False)
    joints = GraspPlanner().plan(problem).joint_positions
    checked = with_robot(camera_scene)
    model = CollisionModel.of_problem(checked)
    poses = checked.robot.model.forward_kinematics_yourdfpy(joints)
    report = CollisionCheck(model).check(poses)
    assert any(f.startswith(f"{FINGER} is -") and "palm_camera (self-collision)" in f
               for f in report.failures)
    assert report.min_self_clearance < -0.002
    assert set(report.min_self_clearance_pair) == {FINGER, "palm_camera"}
    (pair, plane), = [(k, v) for k, v in report.overlapping.items()
                      if isinstance(v, SelfSeparation)]
    # The plane separates the support sets once both move off it; here they straddle it.
    first, second = (model.elements[k] for k in (plane.first, plane.second))
    assert {first.link, second.link} == {FINGER, "palm_camera"}
    assert plane.moving == (True, True)
    assert abs(np.linalg.norm(plane.normal) - 1) < 1e-12


def test_pairs_exclude_adjacent_allowed_and_default_overlapping_links():
    urdf = """<robot name="r">
      <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry>
        </collision></link>
      <link name="a"><collision><geometry><box size="0.1 0.1 0.1"/></geometry>
        </collision></link>
      <link name="b"><collision><origin xyz="0.3 0 0"/><geometry><sphere radius="0.02"/>
        </geometry></collision></link>
      <link name="c"><collision><origin xyz="0 0.3 0"/><geometry><sphere radius="0.02"/>
        </geometry></collision></link>
      <link name="d"><collision><geometry><sphere radius="0.02"/></geometry></collision></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>
      <joint name="j3" type="revolute"><parent link="base"/><child link="c"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>
      <joint name="j4" type="fixed"><parent link="b"/><child link="d"/></joint>
      <link name="flange"/>
      <link name="e"><collision><origin xyz="0.3 0.3 0"/><geometry><sphere radius="0.02"/>
        </geometry></collision></link>
      <joint name="j5" type="fixed"><parent link="c"/><child link="flange"/></joint>
      <joint name="j6" type="revolute"><parent link="flange"/><child link="e"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>
    </robot>"""
    robot = load_robot(urdf)
    elements = collision_elements(robot)
    checked, disabled = self_collision_pairs(robot, elements, frozenset({("b", "c")}))
    # d's sphere sits in the boxes of base and a at the zero posture (every joint 0); c
    # and e are neighbours through the flange, which has no collision element.
    assert disabled == [("a", "b", "adjacent"), ("a", "base", "adjacent"),
                        ("a", "d", "default in collision"), ("b", "c", "allowed"),
                        ("b", "d", "adjacent"), ("base", "c", "adjacent"),
                        ("base", "d", "default in collision"), ("c", "e", "adjacent")]
    assert {frozenset((elements[i].link, elements[j].link)) for i, j in checked} == {
        frozenset(pair) for pair in (("base", "b"), ("a", "c"), ("c", "d"), ("base", "e"),
                                     ("a", "e"), ("b", "e"), ("d", "e"))}


@pytest.mark.parametrize("value, field", [
    ("palm", "robot.allowed_collisions"),
    ([["palm"]], "robot.allowed_collisions[0]"),
    ([["palm", "nose"]], "robot.allowed_collisions[0]"),
    ([["palm", "palm"]], "robot.allowed_collisions[0]"),
])
def test_bad_allowed_collisions_name_their_field(value, field):
    data = yaml.safe_load((CONFIG / "robot_cylinder.yaml").read_text())
    data["robot"]["allowed_collisions"] = value
    with pytest.raises(InputError) as error:
        problem_from_dict(data)
    assert error.value.field == field


def test_self_collision_must_be_a_boolean():
    data = yaml.safe_load((CONFIG / "robot_cylinder.yaml").read_text())
    data["robot"]["self_collision"] = "yes"
    with pytest.raises(InputError) as error:
        problem_from_dict(data)
    assert error.value.field == "robot.self_collision"


def test_the_shipped_robots_disable_only_adjacent_links_and_the_closed_jaws():
    reasons = {}
    for name in ("irb140_robotiq", "arm7_parallel_gripper"):
        robot = load_robot(name)
        _, disabled = self_collision_pairs(robot, collision_elements(robot))
        reasons[name] = [pair for pair in disabled if pair[2] != "adjacent"]
    # The parallel jaws touch when closed (joint 0), as MoveIt would find them.
    assert reasons == {"irb140_robotiq": [], "arm7_parallel_gripper": [
        ("left_finger", "right_finger", "default in collision")]}


def test_a_camera_deep_in_the_finger_is_never_converged_through(camera_scene):
    data = dict(camera_scene, max_iterations=10)
    problem = problem_from_dict(data)
    poses = problem.robot.model.forward_kinematics_yourdfpy(
        GraspPlanner().plan(with_robot(data, self_collision=False)).joint_positions)
    data["robot"] = dict(data["robot"], urdf=camera_urdf(poses, problem.robot.model, 0.012))
    problem = problem_from_dict(data)
    result = GraspPlanner().plan(problem)
    if result.status == "converged":
        assert camera_penetration(problem, result.joint_positions) >= -1e-4
    else:
        assert "palm_camera (self-collision)" in result.message, result.message


def test_a_folded_wrist_is_unfolded_where_its_links_touched():
    # arm7 pinching a horizontal rod 0.3 m up: the first posture folds the wrist until
    # link5 and link7 overlap 3.9 mm. Their collision cylinders, modelled as capsules,
    # overlapped whatever joint6 did and no grasp was left; modelled by their end
    # octagons, the planner unfolds the wrist.
    problem = problem_from_dict({
        "object": {"type": "cylinder", "radius": 0.02, "height": 0.25,
                   "position": [0.45, 0.1, 0.3], "orientation": [0.7071068, 0, 0, 0.7071068]},
        "contacts": 2, "friction_coefficient": 0.5, "contact_model": "soft",
        "torsional_friction": 0.008,
        "robot": {"urdf": "arm7_parallel_gripper", "contact_faces": [
            {"link": "left_finger", "face": "-y", "collision": 3},
            {"link": "right_finger", "face": "-y", "collision": 3}]}})
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    # Re-measured with FCL objects of our own at yourdfpy's poses: the wrist's links apart.
    robot = problem.robot.model
    poses = robot.forward_kinematics_yourdfpy(result.joint_positions)
    elements = {e.link: e for e in collision_elements(robot)}
    gap = signed_distance(placed(elements["link5"], poses["link5"]),
                          placed(elements["link7"], poses["link7"]))
    assert gap >= -1e-4 and result.min_self_clearance >= -1e-4
