"""Tests for the maximal-coordinate kinematics (eq. 18a-21) against yourdfpy."""

import numpy as np
import pytest
from conftest import random_postures
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.bmi import BilinearProgram, SequentialSdpOptions, evaluate, solve_bmi
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.kinematics import (PostureCheck, add_face_contact,
                                            add_half_angle_range, add_robot_kinematics,
                                            face_polygon, joint_positions, solver_window,
                                            HalfAngleArc)
from grasp_bmi_ros.grasp.quaternion import hamilton_product
from grasp_bmi_ros.grasp.robot_model import Face, load_robot


def index(expression):
    (i,) = expression.linear
    return i


def quaternion_of(pose):
    return Rotation.from_matrix(pose[:3, :3]).as_quat(scalar_first=True)


def assignment(program, rv, robot, posture):
    """Return the variable values of a posture, read off yourdfpy's link poses.

    The one thing yourdfpy cannot say is the sign of each quaternion variable: it is the
    sign that continues the chain of eq. 18b from the parent.
    """
    x = np.zeros(program.num_variables)
    poses = robot.forward_kinematics_yourdfpy(posture)
    signed = {robot.base_link: np.array([1.0, 0, 0, 0])}
    for joint in robot.joints:
        if joint.child not in rv.quaternions:
            continue
        theta = posture.get(joint.name, 0.0)
        expected = quaternion_of(poses[joint.child])
        if joint.name in rv.half_angles:
            lower, upper = solver_window(*rv.limits[joint.name])
            # The same rotation, moved into the window the program encodes.
            theta = lower + np.mod(theta - lower, 2 * np.pi)
            c, s = rv.half_angles[joint.name]
            x[index(c)], x[index(s)] = np.cos(theta / 2), np.sin(theta / 2)
            z_theta = np.array([np.cos(theta / 2), 0, 0, np.sin(theta / 2)])
            conj = joint.axis_frame_quat * np.array([1, -1, -1, -1])
            chain = hamilton_product(hamilton_product(hamilton_product(hamilton_product(
                signed[joint.parent], joint.origin_quat), joint.axis_frame_quat), z_theta), conj)
        else:
            chain = hamilton_product(signed[joint.parent], joint.origin_quat)
        signed[joint.child] = expected * np.sign(expected @ chain)
        if joint.name in rv.displacements:
            x[index(rv.displacements[joint.name])] = theta
        q = rv.quaternions[joint.child]
        if getattr(q[0], "degree", 0) == 1 and len(q[0].linear) == 1 \
                and program.variable_names[index(q[0])].startswith(f"{joint.child}.q"):
            x[[index(e) for e in q]] = signed[joint.child]
    for i, name in enumerate(program.variable_names):
        if name.endswith(".axis[0]"):
            joint = next(j for j in robot.joints if name == f"{j.name}.axis[0]")
            origin = Rotation.from_quat(joint.origin_quat, scalar_first=True)
            x[i:i + 3] = poses[joint.parent][:3, :3] @ origin.apply(np.array(joint.axis))
    return x, poses


def violations(program, x):
    """Return the worst violation of each constraint kind at x."""
    worst = {"zero": 0.0, "nonnegative": 0.0, "lorentz": 0.0}
    for constraint in program.constraints:
        values = evaluate(list(constraint.rows), x)
        if constraint.kind == "zero":
            worst["zero"] = max(worst["zero"], np.max(np.abs(values)))
        elif constraint.kind == "nonnegative":
            worst["nonnegative"] = max(worst["nonnegative"], -np.min(values))
        else:
            worst["lorentz"] = max(worst["lorentz"], np.linalg.norm(values[1:]) - values[0])
    return worst


@pytest.mark.parametrize("model_name", ["shipped", "skew_chain"])
def test_every_real_posture_satisfies_the_constraints_and_matches_yourdfpy(model_name,
                                                                           request):
    robot = request.getfixturevalue(model_name)
    program = BilinearProgram()
    rv = add_robot_kinematics(program, robot)
    for posture in random_postures(robot, 10, seed=2):
        x, poses = assignment(program, rv, robot, posture)
        assert all(v < 1e-9 for v in violations(program, x).values())
        for link in robot.link_names:
            np.testing.assert_allclose(evaluate(rv.positions[link], x), poses[link][:3, 3],
                                       atol=1e-9, err_msg=link)
            np.testing.assert_allclose(evaluate(rv.rotation(link), x), poses[link][:3, :3],
                                       atol=1e-9, err_msg=link)
        recovered = joint_positions(x, rv)
        check = PostureCheck(robot, tolerance=1e-9)
        assert check.failures(recovered) == []
        mine = check.poses(recovered)
        for link in robot.link_names:
            np.testing.assert_allclose(mine[link], poses[link], atol=1e-9, err_msg=link)


def test_only_the_chain_to_the_requested_links_is_modelled(shipped):
    program = BilinearProgram()
    rv = add_robot_kinematics(program, shipped, links=["palm"])
    assert set(rv.half_angles) == {f"joint{i}" for i in range(1, 7)}
    assert "finger_1_link_1" not in rv.positions
    values = joint_positions(np.zeros(program.num_variables), rv)
    assert values["finger_1_joint_2"] == 0.0 and set(values) == set(shipped.movable_joints)
    with pytest.raises(InputError) as caught:
        add_robot_kinematics(BilinearProgram(), shipped, links=["nowhere"])
    assert caught.value.field == "robot.link"


@pytest.mark.parametrize("lower, upper", [(-1.2, 2.0), (0.0, 0.1), (2.5, 3.6), (-3.5, -2.9),
                                          (-np.pi, np.pi), (-7.0, 5.0), (None, None),
                                          (0.4, 0.4)])
def test_half_angle_range_is_exact_on_the_circle(lower, upper):
    window = solver_window(lower, upper)
    assert window[1] - window[0] <= 2 * np.pi + 1e-12
    if lower is not None:
        assert lower <= window[0] and window[1] <= upper
    program = BilinearProgram()
    u = program.new_variables(2, "u")
    arc = HalfAngleArc.of_range(*window)
    add_half_angle_range(program, u, arc)
    for theta in np.linspace(window[0] - 1.0, window[1] + 1.0, 401):
        x = np.array([np.cos(theta / 2), np.sin(theta / 2)])
        inside = window[0] - 1e-12 <= theta <= window[1] + 1e-12
        worst = violations(program, x)
        assert (max(worst.values()) < 1e-12) == inside, theta
        if inside:
            assert arc.angle(*x) == pytest.approx(theta)


def face_point(pose, face, weights):
    """Return the base-frame point of these convex weights of the face vertices, and -n."""
    vertices = face.vertices @ pose[:3, :3].T + pose[:3, 3]
    return weights @ vertices, -(pose[:3, :3] @ face.normal)


def test_face_contact_holds_exactly_on_the_face(shipped):
    program = BilinearProgram()
    rv = add_robot_kinematics(program, shipped, links=["finger_1_link_3"])
    point, normal = program.new_variables(3, "x"), program.new_variables(3, "c")
    contact = add_face_contact(program, rv, "finger_1_link_3", "+y", point, normal)
    posture = next(random_postures(shipped, 1, seed=4))
    x, poses = assignment(program, rv, shipped, posture)
    face = shipped.box_face("finger_1_link_3", "+y")
    pose = poses["finger_1_link_3"]
    polygon = face_polygon(face)
    for weights, on_face in [([0.1, 0.2, 0.3, 0.4], True), ([1, 0, 0, 0], True),
                             ([1.2, -0.2, 0, 0], False)]:
        target, c = face_point(pose, face, np.array(weights, dtype=float))
        x[[index(e) for e in point]], x[[index(e) for e in normal]] = target, c
        local = pose[:3, :3].T @ (target - pose[:3, 3]) - polygon.centre
        x[[index(e) for e in contact.coordinates]] = polygon.axes @ local
        axes = pose[:3, :3] @ polygon.axes.T
        x[[index(e) for e in contact.plane_axes.ravel()]] = axes.T.ravel()
        assert (max(violations(program, x).values()) < 1e-9) == on_face
        check = PostureCheck(shipped, tolerance=1e-9)
        contacts = [("finger_1_link_3", face, target, c)]
        assert (check.failures(joint_positions(x, rv), contacts=contacts)
                == []) == on_face
    np.testing.assert_allclose(evaluate(contact.vertices, x), face.vertices @ pose[:3, :3].T
                               + pose[:3, 3], atol=1e-9)


def test_fingertip_face_reaches_a_contact_by_sequential_sdp():
    """The grasp-posture building block: a finger face touches a given point and normal."""
    hand = load_robot("irb140_robotiq", base_link="palm")
    face = hand.box_face("finger_middle_link_3", "+y")
    posture = {"finger_middle_joint_0": 0.5, "finger_middle_joint_1": 0.6,
               "finger_middle_joint_2": -0.3}
    pose = hand.forward_kinematics(posture)["finger_middle_link_3"]
    target, normal = face_point(pose, face, np.array([0.4, 0.3, 0.2, 0.1]))
    program = BilinearProgram()
    rv = add_robot_kinematics(program, hand, links=["finger_middle_link_3"])
    add_face_contact(program, rv, "finger_middle_link_3", face, target, normal)
    result = solve_bmi(program, SequentialSdpOptions(seed=1))
    assert result.status == "converged"
    values = joint_positions(result.x, rv)
    check = PostureCheck(hand, tolerance=1e-4)
    assert check.failures(values, contacts=[("finger_middle_link_3", face, target,
                                             normal)]) == []


def test_bad_faces_are_refused(shipped, skew_chain):
    program = BilinearProgram()
    rv = add_robot_kinematics(program, shipped, links=["finger_1_link_3"])
    point = program.new_variables(3, "x")
    cases = [("finger_1_link_3", "+w", "unknown face"),
             ("finger_2_link_3", "+y", "not in the kinematic program"),
             ("finger_1_link_3", Face(np.zeros((4, 3)), np.array([0, 0, 1.0])), "a face"),
             ("finger_1_link_3", Face(np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0.0]]),
                                      np.array([0, 0, 1.0])), "counter-clockwise")]
    for link, face, words in cases:
        with pytest.raises(InputError) as caught:
            add_face_contact(program, rv, link, face, point, -point)
        assert caught.value.field == "robot.contact_faces"
        assert words in caught.value.reason
    with pytest.raises(InputError) as caught:
        add_face_contact(BilinearProgram(), add_robot_kinematics(BilinearProgram(), skew_chain),
                         "a", "+x", point, point)
    assert "no box" in caught.value.reason


def test_posture_check_reports_limits_and_misses(shipped):
    check = PostureCheck(shipped, tolerance=1e-6)
    posture = dict.fromkeys(shipped.movable_joints, 0.0)
    pose = check.poses(posture, ["palm"])["palm"]
    assert check.failures(posture, points=[("palm", np.zeros(3), pose[:3, 3])]) == []
    posture["joint2"] = 3.0
    problems = check.failures(posture, points=[("palm", np.zeros(3), pose[:3, 3])])
    assert len(problems) == 2 and "joint2" in problems[0] and "palm point" in problems[1]
