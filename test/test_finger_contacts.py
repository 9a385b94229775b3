"""Real hands: contacts on any collision element, pads, margins and mimic joints.

Every posture is solved by sequential SDP and checked by yourdfpy's forward kinematics.
"""

import numpy as np
import pytest
from conftest import box_distances, SKEW_URDF

from grasp_bmi_ros.bmi import BilinearProgram, SequentialSdpOptions, solve_bmi
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.finger_contacts import (ContactSpec, CylinderGeometry, FaceGeometry,
                                                 SphereGeometry, contact_spec, finger_geometry)
from grasp_bmi_ros.grasp.kinematics import PostureCheck, add_robot_kinematics, joint_positions
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict
from grasp_bmi_ros.planner.ik import IkSolver

FINGERS = 4
TIP_RADIUS = 0.012


def four_finger_hand():
    """Return a palm with four two-joint fingers at 90 degrees, each ending in a sphere."""
    links, joints = ['<link name="palm"><collision><origin xyz="0 0 -0.01"/><geometry>'
                     '<box size="0.12 0.12 0.02"/></geometry></collision></link>'], []
    for k in range(FINGERS):
        angle = k * np.pi / 2
        f = f"f{k}"
        for name, length in ((f"{f}_link_0", 0.0), (f"{f}_link_1", 0.05),
                             (f"{f}_link_2", 0.04)):
            collision = "" if not length else (
                f'<collision><origin xyz="0 0 {length / 2}"/><geometry><box size="0.015 '
                f'0.015 {length}"/></geometry></collision>')
            links.append(f'<link name="{name}">{collision}</link>')
        links.append(f'<link name="{f}_tip"><collision><geometry><sphere radius='
                     f'"{TIP_RADIUS}"/></geometry></collision></link>')
        joints.append(f'<joint name="{f}_mount" type="fixed"><parent link="palm"/>'
                      f'<child link="{f}_link_0"/><origin xyz="{0.05 * np.cos(angle):.6f} '
                      f'{0.05 * np.sin(angle):.6f} 0" rpy="0 0 {angle:.6f}"/></joint>')
        # Positive angles about -y curl the finger towards the palm's z axis.
        for j, (parent, child, z) in enumerate(((f"{f}_link_0", f"{f}_link_1", 0.0),
                                                (f"{f}_link_1", f"{f}_link_2", 0.05))):
            joints.append(f'<joint name="{f}_joint_{j}" type="revolute"><parent link='
                          f'"{parent}"/><child link="{child}"/><origin xyz="0 0 {z}"/>'
                          '<axis xyz="0 -1 0"/><limit lower="-0.5" upper="1.6" effort="1" '
                          'velocity="1"/></joint>')
        joints.append(f'<joint name="{f}_tip_joint" type="fixed"><parent link="{f}_link_2"/>'
                      f'<child link="{f}_tip"/><origin xyz="0 0 0.04"/></joint>')
    return f'<robot name="hand4">{"".join(links)}{"".join(joints)}</robot>'


def finger_on_mesh(mesh_file):
    """Two revolute joints and a distal link whose only collision is a mesh."""
    return f"""<robot name="mesh_finger">
  <link name="base"/><link name="proximal"/>
  <link name="distal"><collision><origin xyz="0 0 0.02"/>
    <geometry><mesh filename="{mesh_file}" scale="1 1 1"/></geometry></collision></link>
  <joint name="j0" type="revolute"><parent link="base"/><child link="proximal"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j1" type="revolute"><parent link="proximal"/><child link="distal"/>
    <origin xyz="0 0 0.05"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


# A wrist, then two jaws turning about z: the right one mimics the left, mirrored and
# offset; its finger is a cylinder, then a capsule.
PINCH_URDF = """<robot name="pinch">
  <link name="base"/><link name="wrist"/>
  <link name="jaw_left"><collision><origin xyz="0.03 0 0"/>
    <geometry><box size="0.06 0.01 0.02"/></geometry></collision></link>
  <link name="jaw_right">
    <collision><origin xyz="0.05 0 0"/>
      <geometry><cylinder radius="0.008" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5707963 0"/>
      <geometry><capsule radius="0.006" length="0.03"/></geometry></collision>
  </link>
  <joint name="wrist_joint" type="revolute"><parent link="base"/><child link="wrist"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="jaw_left_joint" type="revolute"><parent link="wrist"/><child link="jaw_left"/>
    <origin xyz="0 0.02 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.9" effort="1" velocity="1"/></joint>
  <joint name="jaw_right_joint" type="revolute"><parent link="wrist"/>
    <child link="jaw_right"/><origin xyz="0 -0.02 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="0.5" effort="1" velocity="1"/>
    <mimic joint="jaw_left_joint" multiplier="-1" offset="0.25"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def arm7():
    return load_robot("arm7_parallel_gripper")


def random_posture(robot, rng):
    return {name: rng.uniform(lower, upper)
            for name, (lower, upper) in robot.joint_limits().items()}


def solve_contacts(robot, contacts, seed=0):
    """Sequential SDP for the links' geometry touching given (x, c); FK-checked values."""
    program = BilinearProgram()
    rv = add_robot_kinematics(program, robot, links=[link for link, _, _, _ in contacts])
    for i, (link, geometry, x, c) in enumerate(contacts):
        geometry.add(program, rv, link, x, c, name=f"contact{i}")
    result = solve_bmi(program, SequentialSdpOptions(seed=seed))
    assert result.status == "converged"
    values = joint_positions(result.x, rv)
    assert PostureCheck(robot).failures(values, contacts=contacts) == []
    return values


def world_face(pose, face):
    return face.vertices @ pose[:3, :3].T + pose[:3, 3], pose[:3, :3] @ face.normal


def test_collision_index_picks_the_pad_box_and_both_pads_close_on_an_object(arm7):
    first = finger_geometry(arm7, "left_finger", "-y")
    pad = finger_geometry(arm7, "left_finger",
                          contact_spec({"link": "left_finger", "face": "-y", "collision": 3}))
    # The pad is the fourth box: its -y face is the finger's inner surface, at y = 0.
    np.testing.assert_allclose(pad.face.vertices[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(pad.face.vertices.mean(axis=0), [0, 0, 0.05], atol=1e-12)
    assert not np.allclose(first.face.vertices, pad.face.vertices)
    right = finger_geometry(arm7, "right_finger", ContactSpec("right_finger", "-y", 3))
    rng = np.random.default_rng(3)
    for _ in range(2):
        posture = random_posture(arm7, rng)
        poses = arm7.forward_kinematics(posture)
        contacts = []
        for link, geometry in (("left_finger", pad), ("right_finger", right)):
            vertices, normal = world_face(poses[link], geometry.face)
            contacts.append((link, geometry, vertices.mean(axis=0), -normal))
        values = solve_contacts(arm7, contacts)
        # Both pads touch: the opening is the posture's, found through the mimic joint.
        assert values["left_finger_joint"] == pytest.approx(posture["left_finger_joint"],
                                                            abs=1e-3)


def test_ik_through_the_prismatic_mimic_joint(arm7):
    point = np.array([0.0, 0.0, 0.05])
    solver = IkSolver(arm7, "right_finger", point)
    assert "left_finger_joint" in solver.robot_vars.displacements
    rng = np.random.default_rng(11)
    for _ in range(3):
        pose = arm7.forward_kinematics(random_posture(arm7, rng))["right_finger"]
        target = pose[:3, :3] @ point + pose[:3, 3]
        result = solver.solve(target)
        assert result.status == "converged", result.message
        pose = arm7.forward_kinematics_yourdfpy(result.joint_positions)["right_finger"]
        np.testing.assert_allclose(pose[:3, :3] @ point + pose[:3, 3], target, atol=1e-3)


def test_revolute_mimic_with_multiplier_minus_one_and_an_offset():
    pinch = load_robot(PINCH_URDF)
    assert pinch.movable_joints == ["wrist_joint", "jaw_left_joint"]
    # jaw_right = 0.25 - jaw_left within [-1.2, 0.5]: jaw_left in [-0.25, 1.45] meets [0, 0.9].
    assert pinch.joint_limits()["jaw_left_joint"] == (0.0, 0.9)
    point = np.array([0.06, 0.0, 0.0])
    solver = IkSolver(pinch, "jaw_right", point)
    rng = np.random.default_rng(2)
    for _ in range(4):
        posture = random_posture(pinch, rng)
        pose = pinch.forward_kinematics(posture)["jaw_right"]
        result = solver.solve(pose[:3, :3] @ point + pose[:3, 3])
        assert result.status == "converged", result.message
        assert result.joint_positions["jaw_left_joint"] == pytest.approx(
            posture["jaw_left_joint"], abs=1e-3)
        pose_yourdfpy = pinch.forward_kinematics_yourdfpy(result.joint_positions)
        np.testing.assert_allclose(pose_yourdfpy["jaw_right"][:3, 3], pose[:3, 3], atol=1e-3)


def test_cylinder_and_capsule_sides_touch_a_contact_by_sequential_sdp():
    pinch = load_robot(PINCH_URDF)
    for index, radius, axis in ((0, 0.008, [0, 0, 1]), (1, 0.006, [1, 0, 0])):
        geometry = finger_geometry(pinch, "jaw_right", ContactSpec("jaw_right", collision=index))
        assert isinstance(geometry, CylinderGeometry) and geometry.radius == radius
        np.testing.assert_allclose(geometry.axis, axis, atol=1e-6)
        posture = {"wrist_joint": 0.4, "jaw_left_joint": 0.3}
        pose = pinch.forward_kinematics(posture)["jaw_right"]
        rotation = pose[:3, :3]
        side = np.cross(geometry.axis, [0, 1.0, 0]) if index else np.array([0, 1.0, 0])
        side /= np.linalg.norm(side)
        local = geometry.center + 0.5 * geometry.half_span * geometry.axis + radius * side
        x, c = rotation @ local + pose[:3, 3], -(rotation @ side)
        values = solve_contacts(pinch, [("jaw_right", geometry, x, c)])
        assert values["jaw_left_joint"] == pytest.approx(0.3, abs=1e-3)
        # Past the margin along the axis, or off the surface, the check fails.
        check = PostureCheck(pinch)
        beyond = x + rotation @ geometry.axis * 1.2 * geometry.half_span
        assert check.failures(posture, contacts=[("jaw_right", geometry, beyond, c)])
        assert check.failures(posture, contacts=[("jaw_right", geometry, x - 1e-3 * c, c)])


@pytest.mark.parametrize("tip", ["sphere", "capsule"])
def test_fingertips_grasp_a_ball_in_force_closure(tip):
    ball = {"type": "sphere", "radius": 0.03, "position": [0.0, 0.0, 0.075]}
    urdf = four_finger_hand()
    if tip == "capsule":
        # Capsules along each tip frame's z axis: 10 mm radius, 3 cm between the caps.
        urdf = urdf.replace(f'<sphere radius="{TIP_RADIUS}"/>',
                            '<capsule radius="0.01" length="0.03"/>')
    problem = problem_from_dict({
        "object": ball, "contacts": FINGERS, "friction_coefficient": 0.6,
        "robot": {"urdf": urdf,
                  "contact_faces": [{"link": f"f{k}_tip"} for k in range(FINGERS)]}})
    geometry = finger_geometry(problem.robot.model, "f0_tip", problem.robot.contact_faces[0][1])
    kind, radius = {"sphere": (SphereGeometry, TIP_RADIUS),
                    "capsule": (CylinderGeometry, 0.01)}[tip]
    assert isinstance(geometry, kind) and geometry.radius == radius
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    data = result.to_dict()
    poses = problem.robot.model.forward_kinematics_yourdfpy(data["joint_positions"])
    centre = np.array(ball["position"])
    for k, contact in enumerate(data["contacts"]):
        pose = poses[f"f{k}_tip"]
        x, c = np.array(contact["position"]), np.array(contact["normal"])
        # On the ball; one tip radius along the ball's normal is the tip's centre (sphere)
        # or a point of its axis within the margin (capsule, axis along the tip's z).
        assert np.linalg.norm(x - centre) == pytest.approx(0.03, abs=1e-4)
        axis_point = pose[:3, :3].T @ (x + radius * c - pose[:3, 3])
        limit = 0.0 if tip == "sphere" else 0.015 * 0.8
        np.testing.assert_allclose(axis_point[:2], 0.0, atol=1e-4)
        assert abs(axis_point[2]) <= limit + 1e-4
    check = verify_force_closure([c["position"] for c in data["contacts"]],
                                 [c["normal"] for c in data["contacts"]],
                                 [c["force"] for c in data["contacts"]], 0.6, centre, tol=1e-5)
    assert check.ok, check.reasons


def test_a_pad_on_a_mesh_only_finger(tmp_path):
    import trimesh
    mesh = trimesh.creation.box(extents=(0.016, 0.01, 0.04))
    mesh.export(tmp_path / "distal.stl")
    finger = load_robot(finger_on_mesh(tmp_path / "distal.stl"))
    (element,) = finger.collision_elements("distal")
    assert element.type == "mesh" and element.mesh_file.endswith("distal.stl")
    with pytest.raises(InputError) as caught:
        finger_geometry(finger, "distal", ContactSpec("distal"))
    assert "declare a pad" in caught.value.reason
    with pytest.raises(InputError) as caught:
        finger_geometry(finger, "distal", "+y")
    assert "no box" in caught.value.reason and "0 mesh" in caught.value.reason
    spec = contact_spec({"link": "distal", "margin": 0.2, "pad": {
        "center": [0, 0.005, 0.02], "normal": [0, 2, 0], "size": [0.016, 0.04]}})
    geometry = finger_geometry(finger, "distal", spec)
    assert isinstance(geometry, FaceGeometry)
    # The declared pad is the mesh's +y side: its corners lie on the mesh surface.
    corners = geometry.face.vertices - element.origin[:3, 3]
    assert np.max(np.abs(trimesh.proximity.signed_distance(mesh, corners))) < 1e-9
    np.testing.assert_allclose(geometry.face.normal, [0, 1, 0])
    # The w side of the pad runs along x, the link axis least aligned with the normal.
    np.testing.assert_allclose(np.ptp(geometry.face.vertices, axis=0), [0.016, 0, 0.04])
    pose = finger.forward_kinematics({"j0": 0.3, "j1": -0.4})["distal"]
    vertices, normal = world_face(pose, geometry.admissible)
    x = vertices[0] * 0.9 + vertices[2] * 0.1
    values = solve_contacts(finger, [("distal", geometry, x, -normal)])
    assert values == pytest.approx({"j0": 0.3, "j1": -0.4}, abs=1e-3)


def test_the_margin_keeps_contacts_off_edges(arm7):
    pad = finger_geometry(arm7, "left_finger", ContactSpec("left_finger", "-y", 3, margin=0.25))
    posture = {**dict.fromkeys(arm7.movable_joints, 0.0), "left_finger_joint": 0.01}
    pose = arm7.forward_kinematics(posture)["left_finger"]
    vertices, normal = world_face(pose, pad.face)
    check = PostureCheck(arm7)
    # Along the face diagonal: the corner, 20% in (inside the 25% margin) and 30% in.
    for weight, passes in ((0.0, False), (0.2, False), (0.3, True)):
        x = (1 - weight) * vertices[0] + weight * vertices[2]
        failures = check.failures(posture, contacts=[("left_finger", pad, x, -normal)])
        assert (failures == []) == passes, (weight, failures)
    assert contact_spec({"link": "left_finger", "face": "-y"}).margin == 0.1


def test_a_mimic_with_multiplier_two_is_refused_where_it_is_used():
    mimic = load_robot(SKEW_URDF.replace(
        '<axis xyz="0 0 -1"/>', '<axis xyz="0 0 -1"/><mimic joint="skew_revolute" '
        'multiplier="2"/>'))
    # Off the modelled chain it is no concern of the program.
    add_robot_kinematics(BilinearProgram(), mimic, links=["c"])
    with pytest.raises(InputError) as caught:
        add_robot_kinematics(BilinearProgram(), mimic, links=["e"])
    assert caught.value.field == "robot.urdf"
    assert "joint 'branch'" in caught.value.reason and "multiplier 2" in caught.value.reason
    with pytest.raises(InputError) as caught:
        IkSolver(mimic, "e", (0.0, 0.0, 0.1))
    assert "joint 'branch'" in caught.value.reason
    pad = {"center": [0, 0, 0], "normal": [0, 0, 1], "size": [0.01, 0.01]}
    for link, refused in (("e", True), ("c", False)):
        data = {"object": {"type": "sphere", "radius": 0.05}, "contacts": 2,
                "robot": {"urdf": mimic.urdf_xml.decode(),
                          "contact_faces": [{"link": link, "pad": pad}] * 2}}
        if refused:
            with pytest.raises(InputError) as caught:
                problem_from_dict(data)
            assert "joint 'branch'" in caught.value.reason
        else:
            assert problem_from_dict(data).robot.contact_faces[0][0] == "c"


@pytest.mark.parametrize("pad, field, words", [
    ({"center": [0, 0, 0], "normal": [0, 0, 1], "size": [1]}, "robot.contact_faces.pad.size",
     "2 numbers"),
    ({"center": "here", "normal": [0, 0, 1], "size": [1, 1]},
     "robot.contact_faces.pad.center", "3 numbers"),
    ({"center": [0, 0, 0], "normal": [0, 0, 1], "size": [1, 1], "axis": [1, float("inf"), 0]},
     "robot.contact_faces.pad.axis", "finite"),
])
def test_bad_pad_vectors_say_why(pad, field, words):
    with pytest.raises(InputError) as caught:
        contact_spec({"link": "left_finger", "pad": pad})
    assert caught.value.field == field and words in caught.value.reason


@pytest.mark.parametrize("entry, field, words", [
    ({"link": "left_finger", "face": "-y", "collision": 9}, "robot.contact_faces",
     "no index 9"),
    ({"link": "left_finger", "collision": 3}, "robot.contact_faces", "name its face"),
    ({"link": "link3", "face": "+x"}, "robot.contact_faces", "0 cylinder"),
    ({"link": "link3", "collision": 0, "face": "+x"}, "robot.contact_faces", "no face"),
    ({"link": "left_finger", "pad": {"center": [0, 0, 0], "normal": [0, 0, 0],
                                     "size": [1, 1]}}, "robot.contact_faces.pad.normal",
     "zero"),
    ({"link": "left_finger", "face": "-y", "collision": True}, "robot.contact_faces.collision",
     "index"),
])
def test_bad_contact_geometry_names_its_field(arm7, entry, field, words):
    with pytest.raises(InputError) as caught:
        finger_geometry(arm7, entry["link"], contact_spec(entry))
    assert caught.value.field == field and words in caught.value.reason


def overhanging_hand():
    """``four_finger_hand`` with distal boxes wider than the tips, as Allegro's are.

    Each 27.5 mm box reaches its 12 mm tip sphere's centre: wherever the tip touches the
    ball off the finger's axis, the box's end sinks into the ball too.
    """
    return four_finger_hand().replace('<box size="0.015 0.015 0.04"/>',
                                      '<box size="0.0275 0.0275 0.04"/>')


def tip_grasp(scene=None, **robot):
    """Return the ball in the overhanging hand; ``scene``: more problem keys (obstacles)."""
    return problem_from_dict({
        "object": {"type": "sphere", "radius": 0.03, "position": [0.0, 0.0, 0.075]},
        "contacts": FINGERS, "friction_coefficient": 0.6, **(scene or {}),
        "robot": {"urdf": overhanging_hand(),
                  "contact_faces": [{"link": f"f{k}_tip"} for k in range(FINGERS)], **robot}})


def test_touch_links_let_a_distal_box_over_the_tip_reach_into_the_object():
    import fcl
    # Unlisted, the boxes are held to the clearance: no posture found, the link named and
    # the allowance with it.
    result = GraspPlanner().plan(tip_grasp())
    assert result.status == "not_converged" and "_link_2 is -0.00" in result.message
    assert "a link at a fingertip: robot.touch_links lets it touch" in result.message
    touch = [f"f{k}_link_2" for k in range(FINGERS)]
    problem = tip_grasp(touch_links=touch, touch_depth=0.003)
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    assert "touch_links f0_link_2, f1_link_2, f2_link_2, f3_link_2: at most touch_depth " \
        "0.003 m into it" in result.message
    data = result.to_dict()
    assert data["touch_links"] == touch and data["touch_depth"] == 0.003
    # Re-measured with FCL objects of our own at yourdfpy's poses: the boxes reach into
    # the ball (the allowance is used), never deeper than touch_depth; the rest is clear.
    ball = fcl.CollisionObject(fcl.Sphere(0.03), fcl.Transform(np.array([0.0, 0.0, 0.075])))
    distances = box_distances(problem.robot.model, data["joint_positions"], ball)
    deepest = min(touch, key=distances.get)
    assert -0.003 - 1e-4 <= distances[deepest] < -5e-4, distances
    assert data["min_touch_link"] == deepest
    assert data["min_touch_distance"] == pytest.approx(distances[deepest], abs=1e-6)
    others = {link: d for link, d in distances.items() if link not in touch}
    assert min(others.values()) >= -1e-4, others
    assert data["min_clearance"] == pytest.approx(min(others.values()), abs=1e-6)
    # The picture draws the touch links' boxes in their own colour and says why.
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure

    from grasp_bmi_ros.plotting import _legend, draw_robot, TOUCH_COLOUR
    assert "touch links: up to 3 mm into the object" in [
        handle.get_label() for handle in _legend(problem, result)]
    axes = Figure().add_subplot(projection="3d")
    draw_robot(axes, problem.robot.model, result.link_poses, touch_links=problem.robot.touch_links)
    colours = [tuple(collection.get_facecolor()[0][:3]) for collection in axes.collections]
    assert colours.count(to_rgb(TOUCH_COLOUR)) == FINGERS  # one box per touch link
    # The allowance is the problem's, the distances the grasp's.
    result.forget_grasp()
    assert result.min_touch_distance is None and result.min_touch_link is None
    assert result.touch_links == touch and result.touch_depth == 0.003


def test_touch_links_are_held_to_the_clearance_against_obstacles():
    from grasp_bmi_ros.grasp.collision import CollisionCheck, CollisionModel
    # A plane 4 cm above the palm, the free side below: at the zero posture the straight
    # fingers cross it (link_2, from 5 to 9 cm, is wholly beyond), 6 mm from the ball.
    problem = tip_grasp({"obstacles": [{"type": "plane", "point": [0, 0, 0.04],
                                        "normal": [0, 0, -1]}], "clearance": 0.001},
                        touch_links=["f0_link_2"], touch_depth=0.003)
    robot = problem.robot.model
    report = CollisionCheck(CollisionModel.of_problem(problem)).check(
        robot.forward_kinematics_yourdfpy(dict.fromkeys(robot.movable_joints, 0.0)))
    assert any(failure.startswith("f0_link_2 is -0.0") and "from obstacles[0] (clearance "
               "0.001)" in failure for failure in report.failures), report.failures
    assert not any("into the object" in failure for failure in report.failures)
    assert report.min_touch_link == "f0_link_2" and report.min_touch_distance > 0.003


@pytest.mark.parametrize("robot, field, words", [
    ({"touch_links": "f0_link_2"}, "robot.touch_links", "list of link names"),
    ({"touch_links": ["f0_link_9"]}, "robot.touch_links[0]", "unknown link"),
    ({"touch_links": ["f0_link_2", "f0_link_0"]}, "robot.touch_links[1]", "no collision"),
    ({"touch_links": ["f0_link_2", "f0_link_2"]}, "robot.touch_links[1]", "twice"),
    ({"touch_links": ["f0_tip"]}, "robot.touch_links[0]", "contact's element already"),
    ({"touch_depth": 0.002}, "robot.touch_depth", "touch_links, which is empty"),
    ({"touch_links": ["f0_link_2"], "touch_depth": -0.001}, "robot.touch_depth", "[0, 0.05]"),
    ({"touch_links": ["f0_link_2"], "touch_depth": 0.5}, "robot.touch_depth", "[0, 0.05]"),
    ({"touch_links": ["f0_link_2"], "touch_depth": "2mm"}, "robot.touch_depth", "a number"),
])
def test_bad_touch_links_name_their_field(robot, field, words):
    with pytest.raises(InputError) as caught:
        tip_grasp(**robot)
    assert caught.value.field == field and words in caught.value.reason
