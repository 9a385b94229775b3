"""The smooth objects' programs: an ellipsoid's and a cylinder's contacts and cones."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation
from test_synthesis import PLANNER, TILTED, independent_check

from grasp_bmi_ros.bmi import BilinearProgram, SemidefiniteRelaxation, evaluate
from grasp_bmi_ros.bmi.linearization import variable_indices
from grasp_bmi_ros.grasp.contact_regions import add_contact_region, contact_point
from grasp_bmi_ros.grasp.force_closure import CIRCUMSCRIBING, force_closure_program
from grasp_bmi_ros.grasp.geometry import Cylinder, Pose
from grasp_bmi_ros.grasp.quality import canonical_cone_edges
from grasp_bmi_ros.grasp.unit_frame import UnitFrame
from grasp_bmi_ros.planner import problem_from_dict


ELONGATED = {"type": "ellipsoid", "semi_axes": [0.1, 0.02, 0.05]}  # 5:1


def test_the_ellipsoids_circular_cones_take_six_variables_per_contact_as_the_spheres():
    # Point and force: the cone is written in the gradient's direction, linear in the
    # point; the normal has no variables of its own.
    unit = UnitFrame(problem_from_dict({"object": ELONGATED}).object.shape, Pose()).unit
    for cone in ("nonlinear", CIRCUMSCRIBING):
        program, grasp = force_closure_program(unit, 4, 0.5, cone, 4, 0.01)
        assert program.num_variables == 24 and not variable_indices(grasp.axes)
        assert [len(c) for c in SemidefiniteRelaxation(program).components] == [6] * 4
    # Pyramids (eq. 12b) and finger faces need unit normals, as variables.
    for cone, unit_normals in (("linearized", False), ("nonlinear", True)):
        _, grasp = force_closure_program(unit, 4, 0.5, cone, 4, 0.01, unit_normals=unit_normals)
        assert len(variable_indices(grasp.axes)) == 12


def _origin_strictly_inside(wrenches):
    """Say whether 0 is strictly inside conv(wrenches), with no tolerance.

    Every qhull facet n.w + d <= 0 of the hull must have d < 0.
    """
    return bool(np.all(ConvexHull(wrenches).equations[:, -1] < 0))


@pytest.mark.parametrize("cone", ["nonlinear", "linearized"])
def test_grasps_on_rotated_5_to_1_ellipsoids_verify_without_tolerances(cone):
    mu = 0.5
    for seed in range(3):
        problem = problem_from_dict({"object": {**ELONGATED, **TILTED}, "cone": cone,
                                     "friction_coefficient": mu, "seed": seed})
        result = PLANNER.plan(problem)
        assert result.status == "converged", result.message
        independent_check(problem, result)
        pose, axes = problem.object.pose, np.array(ELONGATED["semi_axes"])
        points = np.array([c.position for c in result.contacts])
        local = pose.to_local(points)
        # On the surface to round-off; the true normal from the ellipsoid's own gradient.
        assert np.all(np.abs(np.sum((local / axes) ** 2, axis=1) - 1.0) < 1e-9)
        normals = pose.vector_to_world(local / axes**2)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        forces = np.array([c.force for c in result.contacts])
        along = np.sum(forces * normals, axis=1)
        assert np.all(mu * along > np.linalg.norm(forces - along[:, None] * normals, axis=1))
        # Force closure: the origin strictly inside the hull of the wrenches of the
        # reported pyramids, or of 16-edge pyramids inscribed in the true cones.
        if cone == "linearized":
            edges = [np.array(c.cone_edges) for c in result.contacts]
        else:
            base = canonical_cone_edges(mu, 16)
            edges = [base @ Rotation.align_vectors([n], [[0.0, 0.0, 1.0]])[0].as_matrix().T
                     for n in normals]
        arms = (points - pose.position) / problem.object.shape.size
        wrenches = [np.concatenate([e, np.cross(arm, e)])
                    for arm, cone_edges in zip(arms, edges) for e in cone_edges]
        assert _origin_strictly_inside(np.array(wrenches))


def test_the_cylinders_whole_side_stays_reachable_in_its_new_variables():
    # x = (r v_0, r v_1, z): both rims and the middle satisfy the region's rows, with
    # the radial unit normal; just past a rim, or off the circle, they do not.
    cylinder = Cylinder(0.03, 0.2)
    program = BilinearProgram()
    x = contact_point(program, cylinder, "x")
    normal = add_contact_region(program, cylinder, x, "contact")
    angle = 0.7
    for z, inside in ((0.1, True), (-0.1, True), (0.0, True), (0.1 + 1e-6, False)):
        for radius, on_circle in ((1.0, True), (1.0 + 1e-6, False)):
            v = np.array([radius * np.cos(angle), radius * np.sin(angle), z])
            rows = [(c.kind, np.array([r.evaluate(v) for r in c.rows]))
                    for c in program.constraints]
            holds = all(np.all(np.abs(values) < 1e-15) if kind == "zero"
                        else np.all(values >= 0) for kind, values in rows)
            assert holds == (inside and on_circle)
            assert np.allclose(evaluate(x, v), [0.03 * v[0], 0.03 * v[1], z], atol=1e-15)
            assert np.allclose(evaluate(normal, v), [v[0], v[1], 0.0], atol=1e-15)
