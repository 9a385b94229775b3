"""Grasp postures of the shipped 15-joint robot, re-checked by yourdfpy and an LP."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.planner import GraspPlanner, load_problem, problem_from_dict

CONFIG = Path(__file__).resolve().parents[1] / "config"
PLANNER = GraspPlanner()


def face_in_world(robot, pose, link, face_name):
    face = robot.box_face(link, face_name)
    vertices = face.vertices @ pose[:3, :3].T + pose[:3, 3]
    return vertices, pose[:3, :3] @ face.normal


def edge_fractions(point, vertices, normal):
    """Distance of an in-plane point from each edge of a rectangle, over the side across.

    The point is on the rectangle when all are >= 0, off its edges by the margin m when
    all are >= m.
    """
    edges = np.roll(vertices, -1, axis=0) - vertices
    inward = np.cross(normal, edges)
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    distances = np.sum(inward * (point - vertices), axis=1)
    across = np.linalg.norm(np.roll(edges, 1, axis=0), axis=1)
    return distances / across


@pytest.mark.parametrize("name", ["robot_cylinder.yaml", "robot_sphere.yaml"])
def test_grasp_posture_passes_forward_kinematics_and_force_closure(name):
    problem = load_problem(CONFIG / name)
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    data = result.to_dict()
    robot, limits = problem.robot.model, problem.robot.limits
    joints = data["joint_positions"]
    assert sorted(joints) == sorted(robot.movable_joints) and len(joints) == 15
    for joint, value in joints.items():
        lower, upper = limits[joint]
        assert lower - 1e-9 <= value <= upper + 1e-9, joint
    poses = robot.forward_kinematics_yourdfpy(joints)
    contacts = data["contacts"]
    for contact, (link, spec) in zip(contacts, problem.robot.contact_faces):
        assert contact["link"] == link and spec.margin == 0.1
        vertices, face_normal = face_in_world(robot, poses[link], link, spec.face)
        point = np.array(contact["position"])
        assert abs((point - vertices[0]) @ face_normal) < 1e-4
        # Off every edge by the default margin, 10% of the side across (FK tolerance:
        # 1e-4 m on sides of 25-30 mm).
        assert np.min(edge_fractions(point, vertices, face_normal)) >= 0.1 - 5e-3
        assert np.allclose(face_normal, -np.array(contact["normal"]), atol=1e-4)
    check = verify_force_closure([c["position"] for c in contacts],
                                 [c["normal"] for c in contacts],
                                 [c["force"] for c in contacts], problem.friction_coefficient,
                                 problem.object.pose.position, tol=1e-5)
    assert check.ok, check.reasons
    for link, pose in data["link_poses"].items():
        assert np.allclose(pose["position"], poses[link][:3, 3], atol=1e-9)


def robot_problem(**robot):
    data = yaml.safe_load((CONFIG / "robot_cylinder.yaml").read_text())
    data["robot"].update(robot)
    return data


@pytest.mark.parametrize("robot, field", [
    ({"urdf": "<robot name='x'><link name='a'></robot"}, "robot.urdf"),
    ({"urdf": "no_such_robot"}, "robot.urdf"),
    ({"base_link": "nowhere"}, "robot.base_link"),
    ({"contact_faces": [{"link": "finger_1_link_3", "face": "+w"}] * 3},
     "robot.contact_faces[0].face"),
    ({"contact_faces": [{"link": "finger_1_link_3", "face": "+y", "collision": 1}] * 3},
     "robot.contact_faces[0]"),
    ({"contact_faces": [{"link": "finger_1_link_3", "face": "+y", "margin": 0.5}] * 3},
     "robot.contact_faces[0].margin"),
    ({"contact_faces": [{"link": "finger_1_link_3"}] * 3}, "robot.contact_faces[0]"),
    ({"contact_faces": [{"link": "finger_1_link_3", "face": "+y", "pad": {}}] * 3},
     "robot.contact_faces[0]"),
    ({"contact_faces": [{"link": "thumb", "face": "+y"}] * 3}, "robot.contact_faces[0]"),
    ({"contact_faces": [{"link": "finger_1_link_3", "face": "+y"}]}, "robot.contact_faces"),
    ({"joint_limits_override": {"joint9": [0, 1]}}, "robot.joint_limits_override"),
    ({"gripper": "left"}, "robot.gripper"),
])
def test_bad_robot_input_names_its_field(robot, field):
    with pytest.raises(InputError) as error:
        problem_from_dict(robot_problem(**robot), base_dir=CONFIG)
    assert error.value.field == field
