"""Certificates true to the object: thin and off-centre objects, theory's proofs, messages."""

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from grasp_bmi_ros.grasp.force_closure import proved_infeasible, wrench_scale
from grasp_bmi_ros.grasp.geometry import Cylinder, Ellipsoid, Polyhedron, Pose, Sphere
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.unit_frame import Contacts, UnitFrame
from grasp_bmi_ros.planner import GraspPlanner, load_problem, problem_from_dict
from grasp_bmi_ros.grasp.mesh_surface import mesh_surface
from grasp_bmi_ros.grasp.point_cloud import point_cloud_surface
from grasp_bmi_ros.planner.synthesis import _report_infeasible, new_result, proof_for_object
from grasp_bmi_ros.plotting import _title

CONFIG = Path(__file__).resolve().parents[1] / "config"
CUBE = [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
TILTED = {"position": [0.3, -0.2, 0.5], "orientation": [0.0911, 0.1822, 0.2733, 0.9397]}
PLANNER = GraspPlanner()


def verified(problem, result):
    """Check that the result converged and that its JSON alone passes the checks."""
    assert result.status == "converged", result.message
    data = result.to_dict()
    points, normals, forces = (np.array([c[key] for c in data["contacts"]])
                               for key in ("position", "normal", "force"))
    edges = ([np.array(c["cone_edges"]) for c in data["contacts"]]
             if problem.cone == "linearized" else None)
    pose = problem.object.pose
    check = verify_force_closure(points, normals, forces, problem.friction_coefficient,
                                 pose.position, edges=edges, tol=1e-5,
                                 frame_rotation=pose.rotation)
    assert check.ok, check.reasons
    assert np.all(problem.object.shape.region_distance(pose.to_local(points)) < 1e-6)
    # What convergence was judged on, under its own name, is what converged means: the
    # rank gap, or for a polished SDP point the BMI's own residual there.
    if data["polished"]:
        assert data["bmi_residual"] <= 1e-7
    else:
        assert data["rank_gap"] <= 1e-6
    return check


@pytest.mark.parametrize("obj, contacts", [
    ({"type": "cylinder", "radius": 0.0035, "height": 0.175}, 4),  # a pencil
    ({"type": "cylinder", "radius": 0.0035, "height": 0.175}, 6),
    ({"type": "ellipsoid", "semi_axes": [0.002, 0.002, 0.05]}, 4),  # a needle
    ({"type": "ellipsoid", "semi_axes": [0.001, 0.05, 0.002]}, 4),  # 1:50
    ({"type": "cylinder", "radius": 0.001, "height": 0.1}, 4),  # 1:50
], ids=["pencil", "pencil-6", "needle", "ellipsoid-1:50", "cylinder-1:50"])
def test_thin_objects_get_verified_grasps(obj, contacts):
    # Eq. 8a as G G' >= eps I "proved" every one of these ungraspable.
    problem = problem_from_dict({"object": {**obj, **TILTED}, "contacts": contacts})
    check = verified(problem, PLANNER.plan(problem))
    assert check.q1 > 0


def test_wrench_scale_is_one_contacts_most_along_each_principal_axis():
    pencil = Cylinder(0.04, 2.0)
    scale = wrench_scale(pencil)
    # About the axis: r^2; about a diameter: the rim, r^2 + (h/2)^2.
    assert np.allclose(np.abs(scale.axes[:, np.argmin(scale.reach)]), [0, 0, 1])
    assert sorted(scale.reach) == pytest.approx([0.04**2, 1.0016, 1.0016], rel=1e-3)
    assert np.allclose(scale.matrix[:3, :3], np.eye(3))
    assert np.allclose(wrench_scale(Sphere(1.0)).matrix, np.eye(6), atol=1e-3)
    # Sampled, the reach may fall short of the true one (above), never beyond it.
    assert max(scale.reach) <= 0.04**2 + 1.0 + 1e-12


def test_an_off_centre_tetrahedron_plans_as_the_centred_one():
    centred = np.array([[0.0, 0.0, 0.06], [0.05, 0.0, -0.02], [-0.025, 0.045, -0.02],
                        [-0.025, -0.045, -0.02]])
    offset = np.array([0.6, -0.6, 0.55])  # every vertex about 1 m from the local origin
    results = []
    for vertices in (centred, centred + offset):
        problem = problem_from_dict({"object": {"type": "polyhedron",
                                                "vertices": vertices.tolist()}})
        result = PLANNER.plan(problem)
        verified(problem, result)
        results.append(result)
    # Both are posed about the object's own centre: the same BMI and the same grasp.
    assert results[1].sdp_calls == results[0].sdp_calls <= 10
    assert np.allclose([c.position for c in results[1].contacts],
                       np.array([c.position for c in results[0].contacts]) + offset,
                       atol=1e-9)


def test_the_wedge_mesh_moved_off_its_origin_converges(tmp_path):
    wedge = trimesh.load(CONFIG / "meshes" / "wedge.stl")
    wedge.apply_translation([0.5, 0.0, 0.0])
    wedge.export(tmp_path / "far_wedge.stl")
    for cone in ("nonlinear", "linearized"):
        problem = problem_from_dict({"object": {"type": "mesh", "mesh_file": "far_wedge.stl",
                                                **TILTED}, "cone": cone},
                                    base_dir=tmp_path)
        assert np.linalg.norm(problem.object.shape.center) > 0.5
        verified(problem, PLANNER.plan(problem))


@pytest.mark.parametrize("contacts, mu, shape, model, words", [
    (2, 1.0, Sphere(1.0), "point", "two point contacts"),
    (2, 0.5, Polyhedron(CUBE), "point", "two point contacts"),
    (4, 0.0, Sphere(1.0), "point", "centre"),
    (12, 0.0, Cylinder(1.0, 2.0), "point", "along the axis"),
    (12, 0.0, Ellipsoid([1.0, 2.0, 1.0]), "point", "axis of symmetry"),
    (6, 0.0, Polyhedron(CUBE), "point", "at least 7"),
])
def test_theory_proves_these_have_no_force_closure_grasp(contacts, mu, shape, model, words):
    assert words in proved_infeasible(contacts, mu, shape, model)


@pytest.mark.parametrize("contacts, mu, shape, model", [
    (3, 0.5, Sphere(1.0), "point"),
    (7, 0.0, Polyhedron(CUBE), "point"),
    (7, 0.0, Ellipsoid([1.0, 2.0, 3.0]), "point"),
    (2, 0.5, Sphere(1.0), "soft"),  # a soft contact resists torque about its normal
    (4, 0.0, Sphere(1.0), "soft"),
])
def test_theory_claims_nothing_it_cannot_prove(contacts, mu, shape, model):
    assert proved_infeasible(contacts, mu, shape, model) is None


@pytest.mark.parametrize("name, words", [("two_contacts.yaml", "two point contacts"),
                                         ("frictionless_sphere.yaml", "without friction")])
def test_shipped_problems_without_a_grasp_are_proved_infeasible(name, words):
    problem = load_problem(CONFIG / name)
    result = PLANNER.plan(problem)
    assert result.status == "infeasible" and words in result.message
    # Nothing that looks like a grasp, and no SDP was needed.
    assert result.sdp_calls == 0 and result.contacts == [] and result.q1 is None
    assert result.verification is None
    title = _title(problem, result)
    assert "no grasp" in title and f"{problem.contacts} contacts" in title


def test_soft_contacts_are_not_refused_by_the_point_contact_rule():
    soft = problem_from_dict({"object": {"type": "sphere", "radius": 0.05}, "contacts": 2,
                              "contact_model": "soft", "torsional_friction": 0.005,
                              "max_iterations": 2, "attempts": 1})
    result = PLANNER.plan(soft)
    assert "two point contacts" not in result.message and result.sdp_calls > 0


def test_a_farkas_certificate_claims_only_eq_8a():
    problem = problem_from_dict({"object": {"type": "cylinder", "radius": 0.0035,
                                            "height": 0.175}, "epsilon": 0.5})
    structure = PLANNER._structure(problem)
    result = new_result(problem)
    _report_infeasible(result, SimpleNamespace(infeasibility_certified=True), problem,
                       structure)
    assert result.status == "infeasible"
    message = result.message
    assert "no force-closure grasp exists" not in message
    assert "G G' >= eps D" in message and "eps = 0.5" in message and "4 contacts" in message
    # J's principal values in m^2: r^2 about the axis, up to r^2 + (h/2)^2 about a diameter.
    values = sorted(float(v) for v in re.findall(r"([0-9.e-]+) m\^2 about local axis", message))
    assert values[0] == pytest.approx(0.0035**2, rel=5e-3)
    assert 0.0875**2 * 0.995 <= values[1] <= values[2] <= (0.0035**2 + 0.0875**2) * 1.005
    assert "about local axis [0.0, 0.0, 1.0]" in message
    assert "not ruled out" in message


def _certified(shape):
    result = SimpleNamespace(status="infeasible", message="the rank relaxation is infeasible")
    proof_for_object(result, shape)
    return result


def test_a_certificate_on_part_of_a_surface_is_no_proof_for_the_object():
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    ring = trimesh.creation.annulus(0.018, 0.03, 0.02, sections=32)
    # A convex mesh's regions are its facets shrunk, as a polyhedron's: the proof stands.
    for shape in (mesh_surface(box.vertices, box.faces), Polyhedron(CUBE)):
        assert getattr(shape, "incomplete", "") == ""
        assert _certified(shape).status == "infeasible"
    # The ring's hole leaves its top and bottom facets only in part, its inner wall none;
    # a tessellated sphere keeps 64 of its 320 facets; a cloud's regions stop a cell
    # short of every edge.
    sphere = trimesh.creation.icosphere(2, 0.05)
    cloud = point_cloud_surface(box.sample(20000, seed=1), noise=1e-4)
    for shape, words in ((mesh_surface(ring.vertices, ring.faces), "32 of the surface's 34 "
                          "hull facets whole and 2 in part"),
                         (mesh_surface(sphere.vertices, sphere.faces), "64 of the surface's "
                          "320 hull facets whole"),
                         (cloud, "whole and 6 in part")):
        result = _certified(shape)
        assert result.status == "not_converged"
        assert result.message.startswith("the rank relaxation is infeasible; that is no "
                                         "proof for the object itself: ")
        assert words in result.message, result.message
    assert "are 0 of the surface's" in _certified(cloud).message
    # Moved and scaled, the surface says the same.
    assert mesh_surface(ring.vertices, ring.faces).scaled(2).translated([1, 0, 0]).incomplete


def test_a_circumscribing_cone_certificate_says_it_covers_the_pyramids():
    problem = problem_from_dict({"object": {"type": "sphere", "radius": 0.05},
                                 "cone": "linearized", "friction_coefficient": 0.4})
    result = new_result(problem)
    _report_infeasible(result, SimpleNamespace(infeasibility_certified=True), problem,
                       PLANNER._structure(problem), circumscribing=True)
    assert result.status == "infeasible"
    assert "with circular friction cones of mu = 0.4, which contain every pyramid" \
        in result.message and "G G' >= eps D" in result.message


def test_the_circumscribing_cones_claim_nothing_where_a_grasp_exists():
    # A real solve of the circular cones of mu itself: feasible, so no certificate.
    problem = problem_from_dict({"object": {"type": "sphere", "radius": 0.05},
                                 "cone": "linearized"})
    result = new_result(problem)
    proof = PLANNER._circumscribing_proof(problem, None, result)
    assert not proof.infeasibility_certified and proof.status != "infeasible"
    assert result.sdp_calls == 1


@pytest.mark.parametrize("shape", [Sphere(0.05), Ellipsoid([0.06, 0.04, 0.03]),
                                   Cylinder(0.03, 0.2),
                                   Polyhedron((0.04 * np.array(CUBE) + [0.9, 0, 0.3]).tolist())])
def test_every_shape_has_a_centre_and_moves_with_translated(shape):
    offset = np.array([0.3, -1.2, 0.7])
    moved = shape.translated(offset)
    assert np.allclose(moved.center, np.asarray(shape.center) + offset)
    assert moved.size == pytest.approx(shape.size)
    points = np.random.default_rng(2).normal(size=(20, 3)) * shape.size + shape.center
    projected, normals = shape.project(points)
    moved_projected, moved_normals = moved.project(points + offset)
    assert np.allclose(moved_projected, projected + offset)
    assert np.allclose(moved_normals, normals)
    # The bounding sphere about the centre holds the region.
    assert np.all(np.linalg.norm(projected - shape.center, axis=1) <= shape.size + 1e-12)
    frame = UnitFrame(moved, Pose(*TILTED.values()))
    assert np.allclose(frame.unit.center, 0, atol=1e-12) and frame.unit.size == pytest.approx(1)
    assert np.allclose(frame.from_world(frame.to_world(points)), points)


def test_a_polyhedrons_centre_is_its_hull_centroid_not_its_vertex_mean():
    # A cube with extra vertices crowded on one facet: the vertex mean moves, the
    # centroid does not.
    crowded = np.vstack([CUBE, [[1.0, y, z] for y in (-0.5, 0.5) for z in (-0.5, 0.5)]])
    assert np.allclose(Polyhedron(crowded).center, 0, atol=1e-12)
    assert np.allclose(Polyhedron(np.array(CUBE) + 5).center, 5)


def test_the_unit_frames_contact_map_inverts_and_agrees_with_its_wrench_map():
    shape = Polyhedron(np.random.default_rng(0).normal(size=(12, 3)) * 0.05 + [0.3, -0.2, 0.1])
    frame = UnitFrame(shape, Pose([0.5, 0.1, -0.2], [0.2, -0.3, 0.4, 0.843]))
    rng = np.random.default_rng(1)
    unit = Contacts(rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=(3, 3)),
                    [rng.normal(size=(4, 3)) for _ in range(3)], rng.normal(size=3))
    world = frame.contacts_to_world(unit)
    back = frame.contacts_to_unit(world)
    for name in ("points", "normals", "forces", "torsions"):
        assert np.allclose(getattr(back, name), getattr(unit, name)), name
    assert all(np.allclose(a, b) for a, b in zip(back.edges, unit.edges))
    # The world wrench (f, (p - position) x f) is wrench_map times the unit wrench.
    for u, f_unit, p, f in zip(unit.points, unit.forces, world.points, world.forces):
        wrench = np.concatenate([f, np.cross(p - frame.pose.position, f)])
        assert np.allclose(wrench, frame.wrench_map() @ np.concatenate(
            [f_unit, np.cross(u, f_unit)]))
    assert world.torsions == pytest.approx(unit.torsions * frame.size)
