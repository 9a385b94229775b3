"""The two-finger scenario end to end, through the node (issue 10).

arm7_parallel_gripper pinches a T-piece standing on the table that the node sees only as
the noisy points of two cameras (config/meshes/make_t_piece.py), published on
~/object_cloud. Every claim of the result is checked here against the true T-piece
(config/meshes/t_piece.stl), not against the planner's reconstruction of it: force
closure of soft fingers by the independent graspcheck.py (LP and qhull), the contacts on
the true surface, the pads' poses by yourdfpy, and no link in the table or the object by
the independent collisioncheck.py.
"""

import dataclasses
import json
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_node import _cloud, context, Harness, TIMEOUT  # noqa: F401 (context: a fixture)

from grasp_bmi_ros.grasp.point_files import read_points
from grasp_bmi_ros.planner import problem_from_dict
from grasp_bmi_ros.robots import shipped_robot_path

MESHES = Path(__file__).resolve().parents[1] / "config" / "meshes"
PROBLEM = MESHES.parent / "scenario_pinch.yaml"
# The independent checkers of ../shared/tools (beside the checkout here and in CI).
TOOLS = Path(__file__).resolve().parents[2] / "shared" / "tools"
ROBOT = "arm7_parallel_gripper"
GAMMA = 0.008
CLEARANCE = 0.002
# The pad: collision 3 of each finger, a box whose -y face touches the object.
PAD_CENTRE, PAD_SIZE = np.array([0.0, 0.002, 0.05]), np.array([0.018, 0.004, 0.018])
# Reconstructed from points with 0.5 mm noise: a contact within 2 mm of the true surface.
SURFACE_TOLERANCE = 0.002
# Contacts are certified on the reconstruction, which lies up to a band (1.5 mm: 3 noise)
# inside the true surface: the pads may press into the true T-piece by that much.
PENETRATION_TOLERANCE = 0.0015
PARAMETERS = {
    "contacts": 2, "contact_model": "soft", "torsional_friction": GAMMA,
    "object.noise": 0.0005,  # the cameras' (a PointCloud2 does not say)
    "robot_description": shipped_robot_path(ROBOT).read_text(),
    "robot.contact_links": ["left_finger", "right_finger"],
    "robot.contact_faces": ["-y", "-y"], "robot.contact_collisions": [3, 3],
    # The table: the plane z = 0 of the base frame, on which the T-piece stands.
    "obstacles.planes": [0.0, 0.0, 0.0, 0.0, 0.0, 1.0], "clearance": CLEARANCE,
}
needs_tools = pytest.mark.skipif(not TOOLS.is_dir(), reason="the independent checkers")


@pytest.fixture(scope="module")
def scenario(context):  # noqa: F811 (the fixture imported above)
    """Plan the scenario twice through one node; return (cold, warm) (seconds, result)."""
    from rclpy.parameter import Parameter

    harness = Harness(context, [Parameter(k, value=v) for k, v in PARAMETERS.items()])
    try:
        points = read_points(MESHES / "t_piece_cloud.pcd")
        harness.publish("/grasp_planner/object_cloud", _cloud(points, frame_id="base_link"),
                        lambda: harness.node.object_source == "topic ~/object_cloud")
        runs = []
        for _ in range(2):
            start = time.perf_counter()
            result = harness.result(harness.start("plan"))
            runs.append((time.perf_counter() - start, result))
        yield runs
    finally:
        harness.close()


@pytest.fixture(scope="module")
def true_mesh():
    import trimesh

    return trimesh.load(MESHES / "t_piece.stl", force="mesh")


def test_the_node_pinches_the_t_piece_cold_and_warm(scenario):
    for seconds, result in scenario:
        assert result["status"] == "converged", result["message"]
        assert [c["link"] for c in result["contacts"]] == ["left_finger", "right_finger"]
    print(f"~/plan to ~/result: cold {scenario[0][0]:.2f} s, warm {scenario[1][0]:.2f} s")
    # Generous for a loaded 2-core machine; bench/bench_scenario.py measures it quietly.
    assert scenario[1][0] < 5.0


def test_the_contacts_lie_on_the_true_surface(scenario, true_mesh):
    import trimesh

    result = scenario[1][1]
    points = np.array([c["position"] for c in result["contacts"]])
    normals = np.array([c["normal"] for c in result["contacts"]])
    closest, distance, faces = trimesh.proximity.closest_point(true_mesh, points)
    assert distance.max() <= SURFACE_TOLERANCE, distance
    # On the stem's two broad sides, the normals those of the true faces.
    assert np.degrees(np.arccos(np.einsum("ij,ij->i", normals,
                                          true_mesh.face_normals[faces]))).max() < 3.0
    assert np.linalg.norm(points[0] - points[1]) == pytest.approx(0.03, abs=2e-3)


@needs_tools
def test_soft_finger_force_closure_by_the_independent_checker(scenario, tmp_path):
    # The true T-piece as the object: the checker knows no point clouds.
    result = {**scenario[1][1], "object": {"type": "mesh",
                                           "mesh_file": str(MESHES / "t_piece.stl")}}
    path = tmp_path / "result.json"
    path.write_text(json.dumps(result))
    checked = subprocess.run([sys.executable, TOOLS / "graspcheck.py", path, "--real-surface"],
                             capture_output=True, text=True, timeout=TIMEOUT)
    # Its surface tolerance (1e-3 of the size) is for exact shapes: only its force closure
    # verdict counts here; the surface is checked to 2 mm above.
    assert "force_closure=True rank=6" in checked.stdout, checked.stdout + checked.stderr


def assert_pads_on_contacts(result):
    """By yourdfpy's FK, independently of the planner: each pad's face on its contact."""
    import yourdfpy

    robot = yourdfpy.URDF.load(str(shipped_robot_path(ROBOT)), load_meshes=False,
                               build_collision_scene_graph=False)
    robot.update_cfg({k: v for k, v in result["joint_positions"].items()
                      if k in robot.actuated_joint_names})
    for contact in result["contacts"]:
        pose = robot.get_transform(contact["link"], robot.base_link)
        local = np.linalg.inv(pose) @ np.append(contact["position"], 1.0)
        # On the pad's -y face (y = centre - half thickness), within its square.
        assert local[1] == pytest.approx(PAD_CENTRE[1] - PAD_SIZE[1] / 2, abs=1e-4)
        assert np.all(np.abs(local[[0, 2]] - PAD_CENTRE[[0, 2]]) <= PAD_SIZE[[0, 2]] / 2)
        # The face's outward normal (-y) against the object's outward normal.
        face_normal = Rotation.from_matrix(pose[:3, :3]).apply([0.0, -1.0, 0.0])
        assert face_normal @ contact["normal"] == pytest.approx(-1.0, abs=1e-4)


def test_the_pads_are_posed_on_the_contacts(scenario):
    assert_pads_on_contacts(scenario[1][1])


@needs_tools
def test_no_link_is_in_the_table_or_the_true_object(scenario, tmp_path):
    result = scenario[1][1]
    path = tmp_path / "result.json"
    path.write_text(json.dumps(result))
    checked = subprocess.run(
        [sys.executable, TOOLS / "collisioncheck.py", path,
         "--urdf", str(shipped_robot_path(ROBOT)), "--table-z", "0.0",
         "--object-mesh", str(MESHES / "t_piece.stl"), "--tol", str(PENETRATION_TOLERANCE)],
        capture_output=True, text=True, timeout=TIMEOUT)
    assert checked.returncode == 0, checked.stdout + checked.stderr


def test_fitted_sides_off_parallel_leave_the_pads_no_pinch_as_certified(monkeypatch):
    from grasp_bmi_ros.grasp import point_cloud
    from grasp_bmi_ros.planner import load_problem, plan

    fitted = load_problem(PROBLEM).object.shape
    # The stem's sides, fitted to the points, are exactly opposed once aligned.
    normals = np.array([facet.normal for facet in fitted.facets])
    assert (normals @ normals.T).min() == pytest.approx(-1.0, abs=1e-12)
    # As fitted, they are not: the relaxation, the pads' constraints with it, is
    # infeasible, and the message says that it is about these fingers and the cloud's
    # contact regions, which leave part of its surface out: no proof for the object.
    monkeypatch.setattr(point_cloud, "_aligned", lambda planes, band, size, center: planes)
    result = plan(load_problem(PROBLEM))
    assert result.status == "not_converged"
    assert "each on its robot.contact_faces entry" in result.message
    assert "that is no proof for the object itself" in result.message


@pytest.mark.parametrize("yaw, seed", [(0.0, 1), (75.0, 3)])
def test_other_placements_and_noise_draws_pinch_too(yaw, seed, monkeypatch):
    import trimesh

    from grasp_bmi_ros.planner import load_problem, plan

    sys.path.insert(0, str(MESHES))
    try:
        import make_t_piece
    finally:
        sys.path.remove(str(MESHES))
    monkeypatch.setattr(make_t_piece, "YAW", np.radians(yaw))
    rng = np.random.default_rng(seed)
    mesh = make_t_piece.t_piece()
    points = make_t_piece.camera_points(mesh, rng)
    points += rng.normal(0.0, make_t_piece.NOISE, points.shape)
    problem = load_problem(PROBLEM)
    problem = dataclasses.replace(problem, object=problem_from_dict(
        {"object": {"type": "point_cloud", "points": points.tolist(),
                    "noise": make_t_piece.NOISE}}).object)
    result = plan(problem)
    assert result.status == "converged", result.message
    positions = np.array([c.position for c in result.contacts])
    assert trimesh.proximity.closest_point(mesh, positions)[1].max() <= SURFACE_TOLERANCE


def test_the_picture_shows_the_points_every_pad_and_the_table(tmp_path):
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Path3DCollection, Poly3DCollection

    from grasp_bmi_ros.planner import load_problem, plan
    from grasp_bmi_ros.plotting import draw_object, draw_planes, draw_robot, plot_grasp

    problem = load_problem(PROBLEM)
    result = plan(problem)
    plot_grasp(problem, result, tmp_path / "scenario.png")
    assert (tmp_path / "scenario.png").stat().st_size > 0
    axes = plt.figure().add_subplot(projection="3d")
    draw_object(axes, problem.object)
    (points,) = [c for c in axes.collections if isinstance(c, Path3DCollection)]
    assert len(points._offsets3d[0]) >= 2000  # of 5857: enough to show the T
    before = len(axes.collections)
    draw_robot(axes, problem.robot.model, result.link_poses)
    # Every collision element: the arm's 8 cylinders, the hand's box and all four boxes
    # of each finger, pads included.
    assert len(axes.collections) - before == 17 == sum(
        len(problem.robot.model.collisions[link]) for link in result.link_poses)
    (table,) = draw_planes(axes, problem.obstacles, np.array([0.45, 0.1, 0.03]), 0.12)
    assert isinstance(axes.collections[-1], Poly3DCollection)
    # At z = 0, 24 cm square about the T-piece.
    assert np.allclose(table[:, 2], 0.0) and np.allclose(table[:, :2].mean(axis=0), [0.45, 0.1])
    assert np.ptp(table[:, :2], axis=0) == pytest.approx([0.24, 0.24])
    plt.close("all")


def test_a_cube_on_the_table_is_pinched_clear_of_cube_and_table(tmp_path):
    # config/arm7_cube_table.yaml: the cube by formula (no cloud), the same arm and table.
    from grasp_bmi_ros.planner import load_problem, plan

    problem = load_problem(MESHES.parent / "arm7_cube_table.yaml")
    result = plan(problem).to_dict()
    assert result["status"] == "converged", result["message"]
    assert result["min_clearance"] >= CLEARANCE - 1e-4
    assert_pads_on_contacts(result)
    if TOOLS.is_dir():
        path = tmp_path / "result.json"
        path.write_text(json.dumps(result))
        problem_file = str(MESHES.parent / "arm7_cube_table.yaml")
        for tool, extra in (("graspcheck.py", ["--problem", problem_file]),
                            ("collisioncheck.py", ["--urdf", str(shipped_robot_path(ROBOT)),
                                                   "--table-z", "0.0"])):
            checked = subprocess.run([sys.executable, TOOLS / tool, path, *extra],
                                     capture_output=True, text=True, timeout=TIMEOUT)
            assert checked.returncode == 0, checked.stdout + checked.stderr
