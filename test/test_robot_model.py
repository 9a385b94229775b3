"""Tests for the URDF robot model: FK against yourdfpy, Fig. 6 joint form, faces, errors."""

import numpy as np
import pytest
from conftest import random_postures, SKEW_URDF
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.robot_model import FACES, load_robot
from grasp_bmi_ros.robots import SHIPPED_ROBOTS, shipped_robot_path

REFERENCE_LIMITS = {
    "joint1": (-3.14159265359, 3.14159265359),
    "joint2": (-1.57079633, 1.91986218),
    "joint3": (-4.01425728, 0.87266463),
    "joint4": (-3.49065850, 3.49065850),
    "joint5": (-2.09439510, 2.09439510),
    "joint6": (-6.98131701, 6.98131701),
}
for _finger in ("finger_1", "finger_2", "finger_middle"):
    REFERENCE_LIMITS.update({
        f"{_finger}_joint_0": (0.0, 1.055),
        f"{_finger}_joint_1": (0.0, 1.5708),
        f"{_finger}_joint_2": (-0.7854, 3.1416),
    })


def hamilton(p, q):
    """Hamilton product of (w, x, y, z) quaternions, written out as the BMI code will."""
    pw, pv, qw, qv = p[0], np.asarray(p[1:]), q[0], np.asarray(q[1:])
    return np.concatenate([[pw * qw - pv @ qv], pw * qv + qw * pv + np.cross(pv, qv)])


def conjugate(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


@pytest.mark.parametrize("model_name", ["shipped", "skew"])
def test_fk_matches_yourdfpy(model_name, request):
    model = request.getfixturevalue(model_name)
    for q in random_postures(model, 50, seed=1):
        mine = model.forward_kinematics(q)
        theirs = model.forward_kinematics_yourdfpy(q)
        assert mine.keys() == theirs.keys() == set(model.link_names)
        for link in model.link_names:
            np.testing.assert_allclose(mine[link], theirs[link], atol=1e-9, err_msg=link)


def test_shipped_robot_has_the_reference_joints(shipped):
    assert shipped.name == "irb140_robotiq"
    assert shipped.base_link == "base_link"
    assert shipped.movable_joints == list(REFERENCE_LIMITS)
    assert all(j.type == "revolute" for j in shipped.joints if j.name in REFERENCE_LIMITS)
    fixed = [j.name for j in shipped.joints if j.type == "fixed"]
    assert fixed == ["robotiq_hand_joint", "palm_finger_1_joint", "palm_finger_2_joint",
                     "palm_finger_middle_joint"]
    assert shipped.joint_limits() == REFERENCE_LIMITS
    assert len(shipped.link_names) == 20


def test_shipped_geometry_is_the_reference_boxes(shipped):
    size, origin = shipped.collision_box("palm")
    np.testing.assert_allclose(size, [0.1, 0.01, 0.1])
    np.testing.assert_allclose(origin[:3, :3], np.eye(3))
    np.testing.assert_allclose(origin[:3, 3], [0, 0.046, 0])
    point, kind = shipped.link_point_default("palm")
    np.testing.assert_allclose(point, [0, 0.046, 0])
    assert kind == "box centre"
    size, origin = shipped.collision_box("finger_middle_link_1")
    np.testing.assert_allclose(size, [0.028, 0.01, 0.03])
    np.testing.assert_allclose(origin[:3, 3], [0.03, -0.0145, 0])
    np.testing.assert_allclose(origin[:3, :3], Rotation.from_euler("z", -0.52).as_matrix())


def test_joint_origins_follow_urdf_rpy(skew):
    rpy = {"skew_revolute": (0.4, -0.7, 1.1), "spin": (-2.0, 0.3, 0.9),
           "slide": (1.3, 0.2, -0.4), "weld": (0.5, 1.0, -1.5), "branch": (3.0, -0.1, 0.2)}
    for joint in skew.joints:
        # URDF rpy is extrinsic x-y-z, scipy's lowercase "xyz".
        expected = Rotation.from_euler("xyz", rpy[joint.name])
        actual = Rotation.from_quat(joint.origin_quat, scalar_first=True)
        assert (actual * expected.inv()).magnitude() < 1e-12, joint.name
        assert joint.origin_quat[0] >= 0


def test_joint_records(skew):
    joints = {joint.name: joint for joint in skew.joints}
    assert [j.name for j in skew.joints][0] == "skew_revolute"
    np.testing.assert_allclose(joints["skew_revolute"].axis, np.array([0.3, -0.5, 0.81])
                               / np.linalg.norm([0.3, -0.5, 0.81]))
    assert (joints["spin"].lower, joints["spin"].upper) == (None, None)
    assert (joints["slide"].lower, joints["slide"].upper) == (-0.1, 0.3)
    np.testing.assert_allclose(joints["weld"].axis, [0, 0, 1])
    np.testing.assert_allclose(joints["weld"].axis_frame_quat, [1, 0, 0, 0])
    assert skew.movable_joints == ["skew_revolute", "spin", "slide", "branch"]
    assert skew.joint_limits()["spin"] == (None, None)


@pytest.mark.parametrize("model_name", ["shipped", "skew"])
def test_fig6_axis_frame_decomposition(model_name, request):
    model = request.getfixturevalue(model_name)
    for q in random_postures(model, 5, seed=3):
        reference = model.forward_kinematics_yourdfpy(q)
        for joint in model.joints:
            theta = q.get(joint.name, 0.0)
            r_a = Rotation.from_quat(joint.axis_frame_quat, scalar_first=True)
            np.testing.assert_allclose(r_a.apply([0, 0, 1]), joint.axis, atol=1e-12)
            origin = np.eye(4)
            origin[:3, :3] = Rotation.from_quat(joint.origin_quat, scalar_first=True).as_matrix()
            origin[:3, 3] = joint.origin_xyz
            axis_frame = np.eye(4)
            axis_frame[:3, :3] = r_a.as_matrix()
            motion = np.eye(4)
            if joint.type == "prismatic":
                motion[2, 3] = theta
            else:
                motion[:3, :3] = Rotation.from_euler("z", theta).as_matrix()
            child = reference[joint.parent] @ origin @ axis_frame @ motion @ axis_frame.T
            np.testing.assert_allclose(child, reference[joint.child], atol=1e-9)
            if joint.type in ("revolute", "continuous"):
                # Eq. (18b) with the trailing R_a^T: q_child = q_parent o z o z_theta o q_a*.
                q_parent = Rotation.from_matrix(reference[joint.parent][:3, :3])
                q_parent = q_parent.as_quat(scalar_first=True)
                z_theta = np.array([np.cos(theta / 2), 0, 0, np.sin(theta / 2)])
                q_child = hamilton(hamilton(hamilton(hamilton(
                    q_parent, joint.origin_quat), joint.axis_frame_quat), z_theta),
                    conjugate(joint.axis_frame_quat))
                expected = Rotation.from_matrix(reference[joint.child][:3, :3])
                assert (Rotation.from_quat(q_child, scalar_first=True) * expected.inv()
                        ).magnitude() < 1e-9


def test_fingertip_plus_y_face(shipped):
    face = shipped.box_face("finger_1_link_3", "+y")
    assert face.vertices.shape == (4, 3)
    edges = np.diff(np.vstack([face.vertices, face.vertices[:1]]), axis=0)
    plane_normal = np.cross(edges[0], edges[1])
    plane_normal /= np.linalg.norm(plane_normal)
    np.testing.assert_allclose(plane_normal, face.normal, atol=1e-12)
    np.testing.assert_allclose((face.vertices - face.vertices[0]) @ face.normal, 0, atol=1e-12)
    centre, _ = shipped.link_point_default("finger_1_link_3")
    np.testing.assert_allclose(centre, [0.02, 0.015, 0])
    assert (face.vertices.mean(axis=0) - centre) @ face.normal == pytest.approx(0.005)
    np.testing.assert_allclose(face.normal, [-np.sin(0.52), np.cos(0.52), 0], atol=1e-12)
    rot = Rotation.from_euler("z", 0.52)
    expected = {tuple(np.round(centre + rot.apply([sx * 0.0125, 0.005, sz * 0.015]), 12))
                for sx in (-1, 1) for sz in (-1, 1)}
    assert {tuple(v) for v in np.round(face.vertices, 12)} == expected


@pytest.mark.parametrize("face_name", FACES)
def test_every_face_winds_around_its_outward_normal(skew, face_name):
    face = skew.box_face("b", face_name)
    size, origin = skew.collision_box("b")
    edges = np.diff(np.vstack([face.vertices, face.vertices[:1]]), axis=0)
    for first, second in zip(edges, np.roll(edges, -1, axis=0)):
        turn = np.cross(first, second)
        np.testing.assert_allclose(turn / np.linalg.norm(turn), face.normal, atol=1e-12)
    axis = "xyz".index(face_name[1])
    assert (face.vertices.mean(axis=0) - origin[:3, 3]) @ face.normal == pytest.approx(
        size[axis] / 2)


def test_loads_from_path_text_and_name(tmp_path):
    path = shipped_robot_path()
    assert path.is_file() and SHIPPED_ROBOTS == ("irb140_robotiq", "arm7_parallel_gripper")
    assert shipped_robot_path("arm7_parallel_gripper").is_file()
    from_text = load_robot(path.read_text())
    from_path = load_robot(path)
    from_str_path = load_robot(str(path))
    q = {"joint2": 0.4, "finger_2_joint_1": 0.7}
    for model in (from_text, from_path, from_str_path):
        assert model.movable_joints == list(REFERENCE_LIMITS)
        np.testing.assert_allclose(model.forward_kinematics(q)["finger_2_link_3"],
                                   from_text.forward_kinematics_yourdfpy(q)["finger_2_link_3"],
                                   atol=1e-12)
    written = tmp_path / "skew.urdf"
    written.write_text(SKEW_URDF)
    assert load_robot(written).movable_joints == ["skew_revolute", "spin", "slide", "branch"]


def test_base_link_keeps_the_subtree(shipped):
    hand = load_robot("irb140_robotiq", base_link="palm")
    assert hand.base_link == "palm"
    assert hand.movable_joints == list(REFERENCE_LIMITS)[6:]
    q = {"finger_1_joint_0": 0.3}
    full = shipped.forward_kinematics(q)
    np.testing.assert_allclose(hand.forward_kinematics(q)["finger_1_link_3"],
                               np.linalg.inv(full["palm"]) @ full["finger_1_link_3"],
                               atol=1e-12)


def _broken(old, new):
    assert old in SKEW_URDF
    return SKEW_URDF.replace(old, new)


MIMIC = _broken('<axis xyz="0 0 -1"/>',
                '<axis xyz="0 0 -1"/><mimic joint="skew_revolute" multiplier="2"/>')
LOOP = _broken('<parent link="a"/><child link="e"/>', '<parent link="a"/><child link="c"/>')
CYCLE = _broken('<parent link="a"/><child link="e"/>', '<parent link="e"/><child link="e"/>')
FLOATING = _broken('type="continuous"', 'type="floating"')
PLANAR = _broken('type="continuous"', 'type="planar"')
NO_LIMIT = _broken('<limit lower="-0.1" upper="0.3" effort="1" velocity="1"/>', "")
BAD_LIMIT = _broken('lower="-0.1" upper="0.3"', 'lower="0.3" upper="-0.1"')
ZERO_AXIS = _broken('<axis xyz="0 0.6 -0.8"/>', '<axis xyz="0 0 0"/>')
GHOST_LINK = _broken('<parent link="b"/>', '<parent link="ghost"/>')
TWO_ROOTS = _broken('<link name="e"/>', '<link name="e"/><link name="lonely"/>')
# What a ROS package's *.urdf.xacro looks like before xacro expands it: read as URDF it
# was a robot of one link, and the error was about the contact link, not the file.
XACRO_MACRO = """<robot name="g" xmlns:xacro="http://www.ros.org/wiki/xacro"><link name="world"/>
<xacro:include filename="$(find g)/urdf/g_macro.xacro"/><xacro:g parent="world"/></robot>"""
XACRO_ARGS = """<robot name="g"><link name="base"/>
<link name="${side}_finger"/></robot>"""


@pytest.mark.parametrize("source, base_link, field, words", [
    ("<robot name='x'><link name='a'></robot>", None, "robot.urdf", "not well-formed XML"),
    ("<notarobot/>", None, "robot.urdf", "<notarobot>"),
    ("no_such_robot", None, "robot.urdf", "existing file"),
    (42, None, "robot.urdf", "expected a path"),
    (SKEW_URDF, "nowhere", "robot.base_link", "unknown link 'nowhere'"),
    (TWO_ROOTS, None, "robot.base_link", "several root links"),
    (MIMIC, "a", "robot.urdf", "mimics 'skew_revolute', which is no joint of the tree"),
    (LOOP, None, "robot.urdf", "kinematic loop"),
    (CYCLE, None, "robot.urdf", "kinematic loop"),
    (FLOATING, None, "robot.urdf", "floating joints are not supported"),
    (PLANAR, None, "robot.urdf", "planar joints are not supported"),
    (NO_LIMIT, None, "robot.urdf", "needs a <limit>"),
    (BAD_LIMIT, None, "robot.urdf", "lower limit"),
    (ZERO_AXIS, None, "robot.urdf", "bad axis"),
    (GHOST_LINK, None, "robot.urdf", "unknown link 'ghost'"),
    (XACRO_MACRO, None, "robot.urdf", "unexpanded xacro (<xacro:include> at line 2)"),
    (XACRO_ARGS, None, "robot.urdf", "unexpanded xacro ('${side}_finger' at line 2)"),
])
def test_bad_urdf_is_refused(source, base_link, field, words):
    with pytest.raises(InputError) as caught:
        load_robot(source, base_link=base_link)
    assert caught.value.field == field
    assert words in caught.value.reason


def test_expanded_xacro_output_loads():
    # xacro keeps the namespace declaration and the comments with ${...} (the Allegro
    # hand's URDF has both): only unexpanded elements and attributes are refused.
    text = SKEW_URDF.replace("<robot ", '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" ', 1)
    text = text.replace("</robot>", "<!-- <box size='${links_x} 1 1'/> --><gazebo><plugin "
                                    "filename='$(find g)/lib.so'/></gazebo></robot>")
    assert "xmlns:xacro" in text and "${links_x}" in text and "$(find" in text
    assert load_robot(text).link_names == load_robot(SKEW_URDF).link_names


def test_mimic_outside_the_chosen_subtree_is_ignored():
    assert load_robot(MIMIC, base_link="b").movable_joints == ["slide"]


def test_any_mimic_loads_and_follows_its_leader_in_forward_kinematics():
    mimic = load_robot(MIMIC)
    assert mimic.movable_joints == ["skew_revolute", "spin", "slide"]
    assert [j.name for j in mimic.mimic_joints] == ["branch"]
    # branch = 2 skew_revolute must stay in [-0.5, 0.5]: skew_revolute in [-0.25, 0.25].
    assert mimic.joint_limits()["skew_revolute"] == (-0.25, 0.25)
    for posture in random_postures(mimic, 3, seed=4):
        ours = mimic.forward_kinematics(posture)
        theirs = mimic.forward_kinematics_yourdfpy(posture)
        for link in mimic.link_names:
            np.testing.assert_allclose(ours[link], theirs[link], atol=1e-12)


def test_bad_queries_name_their_field(skew):
    cases = [
        (lambda: skew.box_face("b", "+w"), "robot.contact_faces", "unknown face"),
        (lambda: skew.box_face("nowhere", "+x"), "robot.contact_faces", "unknown link"),
        (lambda: skew.collision_box("nowhere"), "robot.link", "unknown link"),
        (lambda: skew.collision_box("d"), "robot.link", "no box"),
        (lambda: skew.collision_box("b", index=1), "robot.link", "no index 1"),
        (lambda: skew.box_face("d", "+x", index=0), "robot.contact_faces", "not a box"),
        (lambda: skew.forward_kinematics({"weld": 0.1}), "q", "unknown joint"),
        (lambda: skew.forward_kinematics({"spin": float("nan")}), "q", "finite"),
    ]
    for call, field, words in cases:
        with pytest.raises(InputError) as caught:
            call()
        assert caught.value.field == field
        assert words in caught.value.reason


def test_collision_elements_are_typed_records_in_urdf_order(skew, shipped):
    (box,) = skew.collision_elements("b")
    assert (box.link, box.index, box.type) == ("b", 0, "box")
    np.testing.assert_allclose(box.size, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(box.origin[:3, 3], [0.01, 0.02, 0.03])
    np.testing.assert_allclose(box.origin[:3, :3],
                               Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix())
    (cylinder,) = skew.collision_elements("d")
    assert (cylinder.type, cylinder.radius, cylinder.length) == ("cylinder", 0.1, 0.2)
    assert skew.collision_elements("a") == () and skew.first_box("d") is None
    with pytest.raises(ValueError):
        box.origin[0, 0] = 2.0
    assert set(shipped.collision_boxes) == {
        link for link in shipped.link_names if shipped.first_box(link) is not None}


def test_joint_limit_overrides(skew):
    limits = skew.joint_limits({"spin": [-1.0, 1.0], "slide": (0.0, 0.1)})
    assert limits["spin"] == (-1.0, 1.0) and limits["slide"] == (0.0, 0.1)
    assert limits["branch"] == (-0.5, 0.5)
    assert skew.joint_limits()["spin"] == (None, None)
    for overrides, words in [({"weld": [0, 1]}, "unknown joint"),
                             ({"nowhere": [0, 1]}, "unknown joint"),
                             ({"spin": [1.0, -1.0]}, "lower 1.0 > upper -1.0"),
                             ({"spin": [0.0]}, "expected [lower, upper]"),
                             ({"spin": [0.0, float("inf")]}, "finite"),
                             ([["spin", 0, 1]], "expected {joint")]:
        with pytest.raises(InputError) as caught:
            skew.joint_limits(overrides)
        assert caught.value.field == "robot.joint_limits_override"
        assert words in caught.value.reason
