"""Marker geometry of the node's ~/contact_markers, checked without ROS."""

import numpy as np
import pytest

from grasp_bmi_ros.markers import CONE_HEIGHT, grasp_markers, LONGEST_FORCE, NAMESPACES
from grasp_bmi_ros.planner import problem_from_dict

MU = 0.5


def problem(**obj):
    return problem_from_dict({"object": obj, "friction_coefficient": MU})


def contact(position, normal, force, **extra):
    return {"position": position, "normal": normal, "force": force, **extra}


def by_key(markers):
    return {(m.namespace, m.id): m for m in markers}


def test_a_sphere_is_drawn_at_its_pose_with_its_diameter():
    obj = problem(type="sphere", radius=0.05, position=[1.0, 2.0, 3.0],
                  orientation=[0.0, 0.0, 0.6, 0.8]).object
    (marker,) = grasp_markers(obj, [], MU)
    assert (marker.namespace, marker.kind) == ("object", "sphere")
    assert marker.scale == pytest.approx((0.1, 0.1, 0.1))
    assert marker.position == pytest.approx((1.0, 2.0, 3.0))
    assert marker.orientation == pytest.approx((0.0, 0.0, 0.6, 0.8))


def test_ellipsoid_and_cylinder_scales():
    (ellipsoid,) = grasp_markers(problem(type="ellipsoid", semi_axes=[0.3, 0.2, 0.1]).object,
                                 [], MU)
    assert ellipsoid.scale == pytest.approx((0.6, 0.4, 0.2))
    (cylinder,) = grasp_markers(problem(type="cylinder", radius=0.1, height=0.5).object,
                                [], MU)
    assert (cylinder.kind, cylinder.scale) == ("cylinder", pytest.approx((0.2, 0.2, 0.5)))


def test_a_polyhedron_is_drawn_as_outward_facing_triangles():
    cube = [[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)]
    (marker,) = grasp_markers(problem(type="polyhedron", vertices=cube).object, [], MU)
    triangles = marker.points.reshape(-1, 3, 3)
    assert len(triangles) == 12  # six square facets, two triangles each
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    outward = np.einsum("ij,ij->i", np.cross(b - a, c - a), (a + b + c) / 3)
    assert np.all(outward > 0)


def test_every_contact_gets_a_point_normal_cone_and_force():
    obj = problem(type="sphere", radius=1.0).object
    contacts = [contact([1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]),
                contact([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.1, 0.0])]
    markers = by_key(grasp_markers(obj, contacts, MU))
    assert set(markers) == {("object", 0)} | {(ns, i) for ns in NAMESPACES[1:]
                                              for i in range(2)}
    assert markers["contacts", 1].position == pytest.approx((-1.0, 0.0, 0.0))
    start, end = markers["forces", 0].points
    # The longest force sets the arrows' scale.
    assert np.linalg.norm(end - start) == pytest.approx(LONGEST_FORCE)
    assert np.linalg.norm(np.subtract(*markers["forces", 1].points[::-1])) < LONGEST_FORCE


def test_a_nonlinear_cone_opens_at_atan_mu_about_the_normal():
    apex, normal = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.6, 0.8])
    obj = problem(type="sphere", radius=1.0).object
    cone = by_key(grasp_markers(obj, [contact(apex, normal, normal)], MU))["cones", 0]
    sides = cone.points.reshape(-1, 3, 3)
    assert np.allclose(sides[:, 0], apex)
    rays = sides[:, 1] - apex
    cosines = rays @ normal / np.linalg.norm(rays, axis=1)
    np.testing.assert_allclose(cosines, 1 / np.sqrt(1 + MU**2))
    np.testing.assert_allclose(rays @ normal, CONE_HEIGHT)


def test_a_linearized_cone_is_the_pyramid_of_its_edges():
    normal = np.array([0.0, 0.0, 1.0])
    edges = np.array([[MU, 0, 1], [0, MU, 1], [-MU, 0, 1], [0, -MU, 1]]) / np.sqrt(1 + MU**2)
    obj = problem(type="sphere", radius=1.0).object
    cone = by_key(grasp_markers(obj, [contact([0.0, 0.0, 1.0], normal, normal,
                                              cone_edges=edges.tolist())], MU))["cones", 0]
    rims = cone.points.reshape(-1, 3, 3)[:, 1] - [0.0, 0.0, 1.0]
    np.testing.assert_allclose(rims / np.linalg.norm(rims, axis=1, keepdims=True), edges)


def test_a_frictionless_contact_has_no_cone():
    obj = problem(type="sphere", radius=1.0).object
    markers = grasp_markers(obj, [contact([0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])],
                            0.0)
    assert "cones" not in {m.namespace for m in markers}
