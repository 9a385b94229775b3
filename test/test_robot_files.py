"""Robot descriptions as users have them: package:// meshes, capsules, mesh links, pictures.

Every grasp here is planned, then checked independently of the planner's FCL check: the
links' collision geometry, rebuilt with trimesh at yourdfpy's forward-kinematics poses,
sampled and measured against the object.
"""

import shutil

import numpy as np
import pytest
import yaml
from test_finger_contacts import TIP_RADIUS, four_finger_hand

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.collision import CollisionCheck, CollisionModel, collision_elements
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.robot_model import load_robot
from grasp_bmi_ros.planner import GraspPlanner, load_problem, problem_from_dict

BALL = {"type": "sphere", "radius": 0.03, "position": [0.0, 0.0, 0.075]}
MESH_URI = "package://tiny_hand/meshes/segment.obj"
# f0's first finger segment: a 15 x 15 x 50 mm box, as a mesh file instead of a <box>.
SEGMENT_BOX = '<box size="0.015 0.015 0.05"/>'
TIPS = [{"link": f"f{k}_tip"} for k in range(4)]


@pytest.fixture(autouse=True)
def no_ros_environment(monkeypatch):
    """Find packages only where a test puts them, not in the machine's ROS install."""
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)


def mesh_hand(mesh_file=MESH_URI):
    """Return the four-finger hand with f0_link_1's box a mesh (origin: the box centre)."""
    urdf = four_finger_hand()
    first = urdf.index('<link name="f0_link_1">')
    before, after = urdf[:first], urdf[first:]
    mesh = f'<mesh filename="{mesh_file}" scale="1 1 1"/>'
    return before + after.replace(SEGMENT_BOX, mesh, 1)


def capsule_hand():
    """Return the four-finger hand with 10 mm capsules, 3 cm between the caps, as tips."""
    return four_finger_hand().replace(f'<sphere radius="{TIP_RADIUS}"/>',
                                      '<capsule radius="0.01" length="0.03"/>')


def make_package(root, name="tiny_hand", urdf=None):
    """Check a ROS package out under ``root``: package.xml, meshes/, urdf/hand.urdf."""
    import trimesh
    package = root / name
    (package / "meshes").mkdir(parents=True)
    (package / "urdf").mkdir()
    (package / "package.xml").write_text(f"<package><name>{name}</name></package>")
    trimesh.creation.box(extents=(0.015, 0.015, 0.05)).export(package / "meshes" /
                                                              "segment.obj")
    (package / "urdf" / "hand.urdf").write_text(urdf or mesh_hand())
    return package


def segment(robot):
    (element,) = robot.collision_elements("f0_link_1")
    assert element.type == "mesh" and element.mesh_file == MESH_URI
    return element


def reason(error_info):
    return f"{error_info.value.field}: {error_info.value.reason}"


def test_package_uris_are_found_in_package_paths_the_environment_and_the_checkout(
        tmp_path, monkeypatch):
    package = make_package(tmp_path / "ws" / "src")
    mesh = package / "meshes" / "segment.obj"
    # A source checkout: the folder tiny_hand above the URDF holds a package.xml.
    robot = load_robot(package / "urdf" / "hand.urdf")
    assert robot.mesh_path(segment(robot)) == mesh.resolve()
    # As text (the node's robot_description) nothing is above it: only the paths and the
    # environment apply, and the error names the link, the URI and why.
    text = mesh_hand()
    robot = load_robot(text)
    with pytest.raises(InputError) as caught:
        robot.mesh_path(segment(robot))
    assert caught.value.field == "robot.package_paths"
    for words in ("f0_link_1", MESH_URI, "'tiny_hand'", "AMENT_PREFIX_PATH", "text"):
        assert words in caught.value.reason
    assert load_robot(text, package_paths={"tiny_hand": package}).mesh_path(
        segment(robot)) == mesh
    # An installed package: <prefix>/share/tiny_hand.
    shutil.copytree(package, tmp_path / "install" / "share" / "tiny_hand")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"/nonexistent:{tmp_path / 'install'}")
    installed = tmp_path / "install" / "share" / "tiny_hand" / "meshes" / "segment.obj"
    assert load_robot(text).mesh_path(segment(robot)) == installed
    # robot.package_paths comes first.
    assert load_robot(text, package_paths={"tiny_hand": package}).mesh_path(
        segment(robot)) == mesh
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))  # one folder down: src/
    assert load_robot(text).mesh_path(segment(robot)) == mesh
    # A package found but without the file says where it looked.
    missing = load_robot(text.replace("segment.obj", "other.obj"))
    with pytest.raises(InputError) as caught:
        missing.mesh_path(missing.collision_elements("f0_link_1")[0])
    assert f"no file {package / 'meshes' / 'other.obj'}" in caught.value.reason


def test_relative_and_file_uris_resolve_against_the_urdf_file(tmp_path):
    import trimesh
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "segment.stl"
    trimesh.creation.box(extents=(0.015, 0.015, 0.05)).export(mesh)
    for uri in ("meshes/segment.stl", f"file://{mesh}", "file://meshes/segment.stl", str(mesh)):
        urdf = tmp_path / "hand.urdf"
        urdf.write_text(mesh_hand(uri))
        robot = load_robot(urdf)
        (element,) = robot.collision_elements("f0_link_1")
        assert robot.mesh_path(element) == mesh
        # yourdfpy's filename_handler hook gets the same file.
        assert robot.meshes(fname=uri) == str(mesh)
    text = load_robot(mesh_hand("meshes/segment.stl"))
    with pytest.raises(InputError) as caught:
        text.mesh_path(text.collision_elements("f0_link_1")[0])
    assert reason(caught).startswith("robot.urdf: link 'f0_link_1' collision 0: mesh "
                                     "'meshes/segment.stl' not found")
    assert "the URDF is text" in caught.value.reason
    gazebo = load_robot(mesh_hand("model://hand/segment.stl"))
    with pytest.raises(InputError) as caught:
        gazebo.mesh_path(gazebo.collision_elements("f0_link_1")[0])
    assert "model:// is not read (package:// and file:// are)" in caught.value.reason


def test_an_unresolvable_mesh_is_an_error_only_where_it_is_needed(tmp_path):
    # Kinematics never needs a mesh: loading, FK by both computations, IK-style use.
    robot = load_robot(mesh_hand())
    poses = robot.forward_kinematics({"f0_joint_0": 0.3})
    other = robot.forward_kinematics_yourdfpy({"f0_joint_0": 0.3})
    np.testing.assert_allclose(poses["f0_tip"], other["f0_tip"], atol=1e-12)
    # A grasp posture is collision-checked: the problem is refused when it is read.
    data = {"object": BALL, "contacts": 4, "robot": {
        "urdf": mesh_hand(), "contact_faces": TIPS}}
    with pytest.raises(InputError) as caught:
        problem_from_dict(data)
    assert caught.value.field == "robot.package_paths"
    assert "link 'f0_link_1' collision 0: mesh 'package://tiny_hand/meshes/segment.obj'" \
        in caught.value.reason
    package = make_package(tmp_path)
    data["robot"]["package_paths"] = {"tiny_hand": str(package)}
    assert problem_from_dict(data).robot.package_paths == (("tiny_hand", str(package)),)
    # A file that is no mesh is refused when the problem is read too.
    (package / "meshes" / "segment.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(InputError) as caught:
        problem_from_dict(data)
    assert reason(caught).startswith("robot.urdf: link 'f0_link_1' collision 0: collision "
                                     "mesh")
    # A malformed OBJ and an unknown format: trimesh's own errors, reported the same way.
    (package / "meshes" / "segment.obj").write_text("v 1 2\nf 1 2 3\n")
    (package / "meshes" / "segment.unknownext").write_text("solid\n")
    for uri in (MESH_URI, "package://tiny_hand/meshes/segment.unknownext"):
        data["robot"]["urdf"] = mesh_hand(uri)
        with pytest.raises(InputError) as caught:
            problem_from_dict(data)
        assert reason(caught).startswith("robot.urdf: link 'f0_link_1' collision 0: "
                                         "collision mesh")


def test_package_paths_in_a_problem_file_are_relative_to_it(tmp_path):
    make_package(tmp_path / "src")
    problem = {"object": BALL, "contacts": 4, "robot": {
        "urdf": mesh_hand(), "package_paths": {"tiny_hand": "src/tiny_hand"},
        "contact_faces": TIPS}}
    path = tmp_path / "problem.yaml"
    path.write_text(yaml.safe_dump(problem))
    robot = load_problem(path).robot
    assert robot.model.mesh_path(segment(robot.model)) == \
        (tmp_path / "src" / "tiny_hand" / "meshes" / "segment.obj").resolve()
    for value, field, words in (
            ({"tiny_hand": "nowhere"}, "robot.package_paths.tiny_hand", "not an existing"),
            (["tiny_hand"], "robot.package_paths", "NAME=DIR"),
            ("src", "robot.package_paths", "must map"),
            ({"a/b": "src"}, "robot.package_paths", "not a package name")):
        problem["robot"]["package_paths"] = value
        path.write_text(yaml.safe_dump(problem))
        with pytest.raises(InputError) as caught:
            load_problem(path)
        assert caught.value.field == field and words in caught.value.reason
    problem["robot"]["package_paths"] = [f"tiny_hand={tmp_path / 'src' / 'tiny_hand'}"]
    path.write_text(yaml.safe_dump(problem))
    assert load_problem(path).robot.package_paths[0][0] == "tiny_hand"


def test_the_node_passes_package_paths_to_the_problem():
    node = pytest.importorskip("grasp_bmi_ros.node")
    values = {name: default for name, (default, _) in node.PARAMETERS.items()}
    values.update({"contacts": 2, "robot.contact_links": ["a", "b"],
                   "robot.contact_faces": ["", ""],
                   "robot.package_paths": ["tiny_hand=/opt/tiny_hand"]})
    data, _ = node.robot_data(values, "shipped.urdf")
    assert data["package_paths"] == ["tiny_hand=/opt/tiny_hand"]
    assert node.CHECKS["robot.package_paths"](["tiny_hand"])
    assert node.CHECKS["robot.package_paths"](["=/opt"])
    assert node.CHECKS["robot.package_paths"](["a=/x", "b=y"]) is None


def link_surface_points(robot, poses, link, count=300):
    """Return surface samples of every collision element of ``link`` at ``poses`` (base)."""
    import trimesh
    points = []
    for element in robot.collision_elements(link):
        if element.type == "box":
            mesh = trimesh.creation.box(extents=element.size)
        elif element.type == "sphere":
            mesh = trimesh.creation.icosphere(subdivisions=3, radius=element.radius)
        elif element.type == "capsule":
            mesh = trimesh.creation.capsule(height=element.length, radius=element.radius,
                                            count=[32, 32])
        else:
            mesh = trimesh.load(robot.mesh_path(element), force="mesh")
        local, _ = trimesh.sample.sample_surface(mesh, count, seed=1)
        placed = poses[link] @ element.origin
        points.append(local @ placed[:3, :3].T + placed[:3, 3])
    return np.vstack(points) if points else np.zeros((0, 3))


def ball_depths(robot, joints, links):
    """Return the deepest sampled point of each link inside the ball (m; < 0: outside)."""
    poses = robot.forward_kinematics_yourdfpy(joints)
    centre = np.array(BALL["position"])
    return {link: float(np.max(BALL["radius"] - np.linalg.norm(
        link_surface_points(robot, poses, link) - centre, axis=1))) for link in links
        if robot.collision_elements(link)}


def planned(data):
    problem = problem_from_dict(data)
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    out = result.to_dict()
    contacts = out["contacts"]
    check = verify_force_closure([c["position"] for c in contacts],
                                 [c["normal"] for c in contacts],
                                 [c["force"] for c in contacts], data["friction_coefficient"],
                                 np.array(BALL["position"]), tol=1e-5)
    assert check.ok, check.reasons
    return problem, result, out


def test_capsule_fingertips_are_capsules_in_the_bmi_and_the_exact_check():
    robot = load_robot(capsule_hand())
    (tip,) = [e for e in collision_elements(robot) if e.link == "f0_tip"]
    assert tip.kind == "capsule"
    # The BMI's support points: the two cap centres, with the radius: exactly the capsule.
    points, radius = tip.support()
    np.testing.assert_allclose(points, [[0, 0, -0.015], [0, 0, 0.015]])
    assert radius == 0.01
    import fcl
    assert isinstance(tip.fcl_geometry(), fcl.Capsule)
    # End-on above a ball, the cap is what comes closest: d - R - L/2 - r. A cylinder of
    # the same length and radius would be 10 mm further away.
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 0.2]
    model = CollisionModel((tip,), {"object": _ball_body(0.03)}, 0.0, frozenset(),
                           frozenset())
    report = CollisionCheck(model).check({"f0_tip": pose})
    assert report.min_clearance == pytest.approx(0.2 - 0.03 - 0.015 - 0.01, abs=1e-6)
    # Against a plane, tilted 30 degrees: the lower cap's centre, less the radius.
    tilt = np.eye(4)
    tilt[:3, :3] = [[1, 0, 0], [0, np.cos(0.5236), -np.sin(0.5236)],
                    [0, np.sin(0.5236), np.cos(0.5236)]]
    tilt[:3, 3] = [0, 0, 0.1]
    assert tip.plane_distance(tilt, np.array([0, 0, 1.0]), 0.0) == pytest.approx(
        0.1 - 0.015 * np.cos(0.5236) - 0.01, abs=1e-9)


def _ball_body(radius):
    from grasp_bmi_ros.grasp.collision import Body
    from grasp_bmi_ros.grasp.geometry import Pose
    return Body("object", "sphere", Pose(np.zeros(3), np.array([0, 0, 0, 1.0])), (radius,))


def test_a_capsule_fingertip_grasp_is_converged_verified_and_collision_free():
    data = {"object": BALL, "contacts": 4, "friction_coefficient": 0.6, "clearance": 0.002,
            "robot": {"urdf": capsule_hand(),
                      "contact_faces": TIPS}}
    problem, result, out = planned(data)
    robot = problem.robot.model
    assert out["min_clearance"] >= 0.002 - 1e-4
    depths = ball_depths(robot, out["joint_positions"], robot.link_names)
    for link, depth in depths.items():
        # The capsule tips touch the ball at their contacts, the rest keep the clearance;
        # samples of a 32-gon capsule are within 0.1 mm of the true surface.
        limit = 2e-4 if link.endswith("_tip") else -0.002 + 1e-4
        assert depth <= limit, (link, depth)
    assert all(depths[f"f{k}_tip"] > -1e-3 for k in range(4))  # each tip does touch


def test_a_mesh_only_link_is_checked_by_its_hull_in_the_bmi_and_exactly(tmp_path):
    package = make_package(tmp_path)
    robot = load_robot(package / "urdf" / "hand.urdf")
    (element,) = [e for e in collision_elements(robot) if e.link == "f0_link_1"]
    # The BMI's support points are the mesh's hull vertices: the box's 8 corners.
    assert element.kind == "mesh"
    corners = {tuple(np.round(v, 6)) for v in element.support()[0] - [0, 0, 0.025]}
    assert corners == {(x, y, z) for x in (-0.0075, 0.0075) for y in (-0.0075, 0.0075)
                       for z in (-0.025, 0.025)}
    # The exact check measures the mesh: a 15 mm ball 12.5 mm beside the segment's side
    # overlaps it by 2.5 mm, and the link is named.
    data = {"object": {"type": "sphere", "radius": 0.015, "position": [0.07, 0.0, 0.025]},
            "contacts": 4, "robot": {"urdf": str(package / "urdf" / "hand.urdf"),
                                     "contact_faces": TIPS}}
    check = CollisionCheck(CollisionModel.of_problem(problem_from_dict(data)))
    report = check.check(robot.forward_kinematics_yourdfpy({}))
    assert report.min_clearance_link == "f0_link_1"
    assert report.min_clearance == pytest.approx(-0.0025, abs=1e-6)
    assert any("f0_link_1 is -0.0025 m from object" in f for f in report.failures)
    # And a grasp of the ball keeps it clear, by trimesh's own samples of the mesh.
    data = {"object": BALL, "contacts": 4, "friction_coefficient": 0.6, "robot": {
        "urdf": str(package / "urdf" / "hand.urdf"),
        "contact_faces": TIPS}}
    problem, _, out = planned(data)
    depth = ball_depths(problem.robot.model, out["joint_positions"], ["f0_link_1"])
    assert depth["f0_link_1"] <= 1e-4


def test_a_detailed_mesh_adds_few_bmi_rows_and_is_measured_whole(tmp_path):
    import trimesh
    from scipy.spatial import Delaunay
    # A 10 mm knob of 2562 vertices where f0_link_1's segment was.
    trimesh.creation.icosphere(subdivisions=4, radius=0.01).export(tmp_path / "knob.stl")
    urdf = mesh_hand(str(tmp_path / "knob.stl"))
    (element,) = [e for e in collision_elements(load_robot(urdf)) if e.link == "f0_link_1"]
    assert len(element.vertices) == 2562 and len(element.outer) <= 48
    # The BMI's support points span a polytope holding the whole hull: its rows are sound.
    assert np.all(Delaunay(element.outer).find_simplex(element.vertices * (1 - 1e-9)) >= 0)
    assert np.all(element.support()[0] == element.outer + [0, 0, 0.025])
    # Loaded once per file version: a second model shares the arrays.
    (again,) = [e for e in collision_elements(load_robot(urdf)) if e.link == "f0_link_1"]
    assert again.vertices is element.vertices
    # The exact check measures the whole hull: a 15 mm ball 30 mm from the knob's centre
    # is 5 mm away (the 26-DOP, up to 13% larger, would say less).
    data = {"object": {"type": "sphere", "radius": 0.015, "position": [0.08, 0.0, 0.025]},
            "contacts": 4, "robot": {"urdf": urdf, "contact_faces": TIPS}}
    problem = problem_from_dict(data)
    report = CollisionCheck(CollisionModel.of_problem(problem)).check(
        problem.robot.model.forward_kinematics_yourdfpy({}))
    assert report.min_clearance_link == "f0_link_1"
    assert report.min_clearance == pytest.approx(0.005, abs=2e-5)


def test_a_flat_mesh_is_checked_as_the_plate_it_is(tmp_path):
    # A 15 x 50 mm plate in the segment's x-z plane (a pad modelled as one surface).
    (tmp_path / "plate.obj").write_text(
        "v -0.0075 0 -0.025\nv 0.0075 0 -0.025\nv 0.0075 0 0.025\nv -0.0075 0 0.025\n"
        "f 1 2 3\nf 1 3 4\n")
    data = {"object": {"type": "sphere", "radius": 0.01, "position": [0.05, 0.02, 0.025]},
            "contacts": 4, "robot": {"urdf": mesh_hand(str(tmp_path / "plate.obj")),
                                     "contact_faces": TIPS}}
    problem = problem_from_dict(data)
    (element,) = [e for e in collision_elements(problem.robot.model)
                  if e.link == "f0_link_1"]
    assert len(element.vertices) == 4
    report = CollisionCheck(CollisionModel.of_problem(problem)).check(
        problem.robot.model.forward_kinematics_yourdfpy({}))
    # 20 mm from the plate's face to the ball's centre, less its 10 mm radius.
    assert report.min_clearance_link == "f0_link_1"
    assert report.min_clearance == pytest.approx(0.01, abs=1e-5)


def test_pictures_draw_every_collision_element(tmp_path):
    from matplotlib.figure import Figure

    from grasp_bmi_ros.plotting import _element_surface, _legend, draw_robot, plot_grasp
    robot = load_robot(make_package(tmp_path) / "urdf" / "hand.urdf")
    robot_capsules = load_robot(capsule_hand())
    capsule = robot_capsules.collision_elements("f0_tip")[0]
    vertices, _ = _element_surface(robot_capsules, capsule)
    # Hemispherical caps: 3 cm between their centres plus a radius at either end.
    np.testing.assert_allclose(np.ptp(vertices, axis=0), [0.02, 0.02, 0.05], atol=1e-3)
    vertices, faces = _element_surface(robot, robot.collision_elements("f0_link_1")[0])
    np.testing.assert_allclose(np.ptp(vertices, axis=0), [0.015, 0.015, 0.05], atol=1e-9)
    # A detailed mesh is drawn by the hull of a spread of its vertices: its shape, quickly.
    import trimesh
    trimesh.creation.icosphere(subdivisions=4, radius=0.01).export(tmp_path / "knob.stl")
    knob = load_robot(mesh_hand(str(tmp_path / "knob.stl")))
    vertices, faces = _element_surface(knob, knob.collision_elements("f0_link_1")[0])
    assert len(faces) <= 1000
    np.testing.assert_allclose(np.ptp(vertices, axis=0), 0.02, atol=1e-3)
    poses = {link: {"position": pose[:3, 3].tolist(), "orientation": _quat(pose)}
             for link, pose in robot.forward_kinematics({}).items()}
    axes = Figure().add_subplot(projection="3d")
    draw_robot(axes, robot, poses)
    drawn = sum(len(robot.collision_elements(link)) for link in robot.link_names)
    assert len(axes.collections) == drawn == 1 + 4 * 3
    data = {"object": BALL, "contacts": 4, "friction_coefficient": 0.6, "robot": {
        "urdf": capsule_hand(), "contact_faces": TIPS}}
    problem, result, _ = planned(data)
    assert "robot collision geometry" in [h.get_label() for h in _legend(problem, result)]
    plot_grasp(problem, result, tmp_path / "capsules.png")
    assert (tmp_path / "capsules.png").stat().st_size > 10_000


def _quat(pose):
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(pose[:3, :3]).as_quat().tolist()
