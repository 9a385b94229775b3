"""Shapes to grasp: validation, projection onto the admissible region, normals, poses, meshes."""

import itertools

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp.mesh_surface import load_mesh_hull
from grasp_bmi_ros.grasp.geometry import (
    Cylinder, Ellipsoid, Polyhedron, Pose, Sphere)

CUBE = np.array(list(itertools.product([-1.0, 1.0], repeat=3)))


def random_polyhedron(seed=3, count=17):
    """Hull of points on a sphere: generic, so 2 * 17 - 4 = 30 triangular facets."""
    points = np.random.default_rng(seed).normal(size=(count, 3))
    return Polyhedron(points / np.linalg.norm(points, axis=1, keepdims=True), 0.7)


def assert_counter_clockwise(facet):
    step = np.roll(facet.polygon, -1, axis=0) - facet.polygon
    turns = np.cross(step, np.roll(step, -1, axis=0)) @ facet.normal
    assert np.all(turns > 0), "polygon must run counter-clockwise about the normal"


def polyhedron_level(shape, points):
    """max_i (a_i . x - b_i): negative inside, zero on the surface, positive outside."""
    normals, offsets = shape.halfspaces
    return np.max(points @ normals.T - offsets, axis=1)


# Implicit functions, negative inside: used to check normals point outward.
LEVELS = {
    Sphere: lambda s, x: np.linalg.norm(x, axis=1) - s.radius,
    Ellipsoid: lambda s, x: np.sum((x / s.semi_axes) ** 2, axis=1) - 1,
    Cylinder: lambda s, x: np.linalg.norm(x[:, :2], axis=1) - s.radius,
    Polyhedron: polyhedron_level,
}

SHAPES = [Sphere(1.5), Ellipsoid([3.0, 2.0, 1.0]), Ellipsoid([1.0, 1.0, 0.5]),
          Cylinder(0.7, 2.0), Polyhedron(CUBE, 0.5), random_polyhedron()]


def query_points(shape, count=40, seed=0):
    """Points inside, outside and on the symmetry planes and axes (the degenerate cases)."""
    rng = np.random.default_rng(seed)
    scattered = rng.normal(size=(count, 3)) * shape.size
    on_planes = scattered[:12] * np.repeat(np.eye(3), 4, axis=0)[:, [1, 2, 0]] * 0.7
    on_axes = np.vstack([np.diag(np.full(3, 0.3 * shape.size)), np.zeros((1, 3))])
    return np.vstack([scattered, 0.3 * scattered[:10], on_planes, on_axes])


def sample_region(shape, count=200000, seed=1):
    """Dense samples of the admissible region, for brute-force nearest-point checks."""
    rng = np.random.default_rng(seed)
    if isinstance(shape, (Sphere, Ellipsoid)):
        directions = rng.normal(size=(count, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        axes = shape.semi_axes if isinstance(shape, Ellipsoid) else shape.radius
        return directions * axes
    if isinstance(shape, Cylinder):
        angle = rng.uniform(0, 2 * np.pi, count)
        z = rng.uniform(-shape.height / 2, shape.height / 2, count)
        return np.column_stack([shape.radius * np.cos(angle), shape.radius * np.sin(angle), z])
    samples = []
    for facet in shape.facets:
        corners = facet.shrunk_polygon
        weights = rng.dirichlet(np.ones(len(corners)), count // len(shape.facets))
        samples.append(np.vstack([weights @ corners, corners]))
    return np.vstack(samples)


@pytest.mark.parametrize("make, field", [
    (lambda: Sphere(-1), "object.radius"),
    (lambda: Sphere(float("nan")), "object.radius"),
    (lambda: Sphere("big"), "object.radius"),
    (lambda: Sphere(True), "object.radius"),
    (lambda: Ellipsoid([1.0, 2.0]), "object.semi_axes"),
    (lambda: Ellipsoid([1.0, -2.0, 3.0]), "object.semi_axes"),
    (lambda: Ellipsoid([1.0, float("inf"), 3.0]), "object.semi_axes"),
    (lambda: Cylinder(0.0, 1.0), "object.radius"),
    (lambda: Cylinder(1.0, -2.0), "object.height"),
    (lambda: Polyhedron(CUBE[:3]), "object.vertices"),
    (lambda: Polyhedron(CUBE[CUBE[:, 2] > 0]), "object.vertices"),  # coplanar
    (lambda: Polyhedron(np.outer(np.arange(5.0), [1, 2, 3])), "object.vertices"),  # colinear
    (lambda: Polyhedron([[0, 0], [1, 0], [0, 1], [1, 1]]), "object.vertices"),
    (lambda: Polyhedron(CUBE, 0.0), "object.facet_shrink"),
    (lambda: Polyhedron(CUBE, 1.5), "object.facet_shrink"),
    (lambda: Pose([1.0, 2.0], [0, 0, 0, 1]), "object.position"),
    (lambda: Pose([0, 0, 0], [0, 0, 0, 0]), "object.orientation"),
    (lambda: Pose([0, 0, 0], [0, 0, 0, 1.01]), "object.orientation"),
    (lambda: Pose([0, 0, 0], [0, 0, float("nan"), 1]), "object.orientation"),
    (lambda: Sphere(1.0).scaled(-2.0), "scale factor"),
    (lambda: Sphere(1.0).project(np.zeros((2, 2))), "points"),
    (lambda: Pose().to_world([[1.0, 2.0]]), "points"),
])
def test_bad_input_names_the_field(make, field):
    with pytest.raises(InputError) as error:
        make()
    assert error.value.field == field


def test_pose_normalises_a_nearly_unit_quaternion_and_round_trips():
    pose = Pose([0.5, -1.0, 2.0], [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4) * 1.0005])
    assert np.linalg.norm(pose.orientation) == pytest.approx(1.0, abs=1e-15)
    # 90 degrees about z (x, y, z, w order): local x is world y.
    np.testing.assert_allclose(pose.to_world([1.0, 0.0, 0.0]), [0.5, 0.0, 2.0], atol=1e-3)
    np.testing.assert_allclose(pose.vector_to_world([1.0, 0.0, 0.0]), [0, 1, 0], atol=1e-3)

    quaternion = Rotation.random(random_state=4).as_quat()
    pose = Pose([1.0, 2.0, 3.0], quaternion)
    np.testing.assert_allclose(pose.rotation, Rotation.from_quat(quaternion).as_matrix())
    points = np.random.default_rng(5).normal(size=(6, 3))
    np.testing.assert_allclose(pose.to_local(pose.to_world(points)), points, atol=1e-12)
    np.testing.assert_allclose(pose.vector_to_local(pose.vector_to_world(points)), points,
                               atol=1e-12)
    assert not np.allclose(pose.to_world(points), pose.vector_to_world(points))
    np.testing.assert_allclose(np.linalg.norm(pose.to_world(points) - pose.position, axis=1),
                               np.linalg.norm(points, axis=1))
    np.testing.assert_allclose(Pose().to_world(points), points)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_project_lands_on_the_region_with_unit_outward_normals(shape):
    points = query_points(shape)
    nearest, normals = shape.project(points)
    assert nearest.shape == normals.shape == points.shape
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    np.testing.assert_allclose(shape.region_distance(nearest), 0.0, atol=1e-9 * shape.size)
    np.testing.assert_allclose(shape.region_distance(points),
                               np.linalg.norm(points - nearest, axis=1))
    np.testing.assert_allclose(shape.outward_normal(nearest), normals, atol=1e-9)
    level = LEVELS[type(shape)]
    np.testing.assert_allclose(level(shape, nearest), 0.0, atol=1e-9)
    step = 1e-4 * shape.size
    assert np.all(level(shape, nearest + step * normals) > 0)
    assert np.all(level(shape, nearest - step * normals) < 0)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_project_is_nearest_against_dense_samples(shape):
    points = query_points(shape)
    brute = cKDTree(sample_region(shape)).query(points)[0]
    distance = shape.region_distance(points)
    assert np.all(distance <= brute + 1e-9)
    # 200000 samples are ~0.01 size apart on these surfaces.
    np.testing.assert_allclose(distance, brute, atol=0.03 * shape.size)


def test_facets_of_three_and_four_corners_project_in_chunks_as_one_by_one():
    # Triangles and quadrilaterals (padded to four corners), more points than one chunk.
    shape = Polyhedron(np.vstack([CUBE, [[0.0, 0.0, 1.7], [1.5, 0.0, 0.0]]]), 0.6)
    assert {len(f.shrunk_polygon) for f in shape.facets} == {3, 4}
    points = np.random.default_rng(6).normal(0.0, 1.5, (30000, 3))
    nearest, normals = shape.project(points)
    # One facet at a time, each the nearest point of its polygon (checked above).
    each = np.array([[shape.nearest_on_facet(k, p) for k in range(len(shape.facets))]
                     for p in points[:300]])
    best = np.argmin(np.linalg.norm(each - points[:300, None], axis=2), axis=1)
    np.testing.assert_allclose(nearest[:300], each[np.arange(300), best], atol=1e-12)
    np.testing.assert_allclose(normals[:300], [shape.facets[k].normal for k in best])
    brute = cKDTree(sample_region(shape)).query(points[-300:])[0]
    distance = np.linalg.norm(points[-300:] - nearest[-300:], axis=1)
    assert np.all(distance <= brute + 1e-9) and np.median(brute - distance) < 0.01


@pytest.mark.parametrize("shape", SHAPES[:4], ids=lambda s: type(s).__name__)
def test_normals_are_orthogonal_to_the_surface_by_finite_differences(shape):
    nearest, normals = shape.project(query_points(shape))
    step = 1e-4 * shape.size
    if isinstance(shape, Cylinder):  # the rims bound the region: moves there are clipped
        keep = np.abs(nearest[:, 2]) < shape.height / 2 - 2 * step
        nearest, normals = nearest[keep], normals[keep]
    for tangent in (np.cross(normals, [0.3, 0.5, 0.8]), np.cross(normals, [-0.7, 0.1, 0.2])):
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        moved = shape.project(nearest + step * tangent)[0]
        # A chord of length ~step leaves the tangent plane by O(step^2) only.
        assert np.all(np.abs(np.sum((moved - nearest) * normals, axis=1)) < 10 * step**2)
        assert np.all(np.linalg.norm(moved - nearest, axis=1) > 0.5 * step)


def test_analytic_projections():
    nearest, normal = Sphere(1.5).project(np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(nearest, [[1.5, 0, 0], [0, 0, 1.5]])
    # Inside an ellipsoid on its long axis, the nearest point leaves the axis (Eberly).
    nearest, normal = Ellipsoid([3.0, 2.0, 1.0]).project(np.array([[1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(nearest, [[1.125, 0.0, np.sqrt(1 - 0.375**2)]])
    cylinder = Cylinder(1.0, 2.0)
    nearest, normal = cylinder.project(np.array([[3.0, 0.0, 5.0], [0.0, 0.0, 0.2]]))
    np.testing.assert_allclose(nearest, [[1, 0, 1], [1, 0, 0.2]])
    np.testing.assert_allclose(normal, [[1, 0, 0], [1, 0, 0]])
    assert cylinder.region_distance(np.array([[3.0, 0.0, 5.0]]))[0] == pytest.approx(np.sqrt(20))


def test_size_and_scaling():
    assert Sphere(2.0).size == 2.0
    assert Ellipsoid([1.0, 4.0, 2.0]).size == 4.0
    assert Cylinder(3.0, 8.0).size == pytest.approx(5.0)
    assert Polyhedron(CUBE).size == pytest.approx(np.sqrt(3))
    for shape in SHAPES:
        assert shape.scaled(0.5).size == pytest.approx(shape.size / 2)
        assert type(shape.scaled(2.0)) is type(shape)
    half = Polyhedron(CUBE, 0.5).scaled(0.5)
    assert half.facet_shrink == 0.5
    np.testing.assert_allclose(half.halfspaces[1], 0.5)


def test_cube_merges_coplanar_triangles_and_shrinks_its_facets():
    # Edge midpoints and a face centre are in the hull but are not vertices of it.
    extra = np.array([[1.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.2, 0.1, 0.3]])
    cube = Polyhedron(np.vstack([CUBE, extra]), facet_shrink=0.5)
    assert cube.vertices.shape == (8, 3)
    assert len(cube.facets) == 6
    normals, offsets = cube.halfspaces
    np.testing.assert_allclose(np.abs(normals).sum(axis=1), 1.0)
    np.testing.assert_allclose(offsets, 1.0)
    for facet in cube.facets:
        assert facet.polygon.shape == (4, 3)
        np.testing.assert_allclose(facet.polygon @ facet.normal, facet.offset)
        assert_counter_clockwise(facet)
        np.testing.assert_allclose(facet.centroid, facet.normal)
        np.testing.assert_allclose(facet.shrunk_polygon - facet.centroid,
                                   0.5 * (facet.polygon - facet.centroid))
    # P_s = hull of the 24 points (+-1, +-.5, +-.5) and permutations: 6 squares, 12
    # rectangles (x + y = 1.5) and 8 triangles (x + y + z = 2).
    shrunk_normals, shrunk_offsets = cube.shrunk_halfspaces
    assert len(shrunk_normals) == 26
    np.testing.assert_allclose(np.linalg.norm(shrunk_normals, axis=1), 1.0)
    kinds = np.count_nonzero(np.abs(shrunk_normals) > 1e-9, axis=1)
    assert sorted(np.bincount(kinds)[1:]) == [6, 8, 12]
    np.testing.assert_allclose(shrunk_offsets,
                               np.choose(kinds - 1, [1.0, 1.5 / np.sqrt(2), 2 / np.sqrt(3)]))
    nearest, normal = cube.project(np.array([[3.0, 0.9, 0.1], [1.2, 0.0, 0.0]]))
    np.testing.assert_allclose(nearest, [[1.0, 0.5, 0.1], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(normal, [[1, 0, 0], [1, 0, 0]])
    assert cube.region_distance(np.array([[1.0, 1.0, 0.0]]))[0] == pytest.approx(0.5)


def test_random_polyhedron_with_30_facets():
    shape = random_polyhedron()
    assert len(shape.facets) == 30
    assert len(shape.vertices) == 17
    edges = sum(len(facet.polygon) for facet in shape.facets) // 2
    assert len(shape.vertices) - edges + len(shape.facets) == 2  # Euler
    normals, offsets = shape.halfspaces
    assert np.all(shape.vertices @ normals.T <= offsets + 1e-12)
    shrunk_normals, shrunk_offsets = shape.shrunk_halfspaces
    np.testing.assert_allclose(np.linalg.norm(shrunk_normals, axis=1), 1.0)
    # Merged: no two rows of (A_s, b_s) describe the same plane.
    gaps = np.linalg.norm(shrunk_normals[:, None] - shrunk_normals[None], axis=2)
    assert np.all(gaps[np.triu_indices(len(gaps), 1)] > 1e-6)
    for facet in shape.facets:
        assert_counter_clockwise(facet)
        slack = facet.shrunk_polygon @ shrunk_normals.T - shrunk_offsets
        assert np.all(slack <= 1e-12)
        # Every shrunk polygon is a face of P_s (eq. 17's P_s is the hull of them all).
        assert np.max(np.abs(slack).min(axis=1)) < 1e-12
        assert np.all(facet.shrunk_polygon @ normals.T <= offsets + 1e-12)


def test_meshes_load_as_the_convex_hull_of_their_vertices(tmp_path):
    ico = tmp_path / "ico.stl"
    trimesh.creation.icosphere(subdivisions=0, radius=2.0).export(ico)
    shape = load_mesh_hull(str(ico), 0.6)
    assert (len(shape.vertices), len(shape.facets), shape.facet_shrink) == (12, 20, 0.6)
    assert shape.size == pytest.approx(2.0, rel=1e-6)  # STL stores float32
    box = tmp_path / "box.obj"
    trimesh.creation.box(extents=[1.0, 2.0, 3.0]).export(box)
    assert len(load_mesh_hull(box).facets) == 6


@pytest.mark.parametrize("name, content", [
    ("missing.stl", None),
    ("garbage.stl", b"this is not a mesh\x00\x01"),
    ("garbage.xyzzy", b"0 0 0\n"),
    ("empty.obj", b""),
])
def test_unreadable_mesh_files_raise_input_error(tmp_path, name, content):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(InputError) as error:
        load_mesh_hull(path)
    assert error.value.field == "object.mesh_file"


def test_flat_mesh_is_reported_as_a_mesh_file_error(tmp_path):
    path = tmp_path / "flat.stl"
    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]]).export(
        path)
    with pytest.raises(InputError) as error:
        load_mesh_hull(path)
    assert error.value.field == "object.mesh_file" and "coplanar" in error.value.reason


def test_facets_shrink_about_their_area_centroid():
    # Prism over an irregular quadrilateral: its area centroid is not its vertex mean.
    base = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    prism = Polyhedron(np.vstack([np.column_stack([base, np.full(4, z)]) for z in (-1, 1)]))
    x, y = base.T
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = cross.sum() / 2
    centroid = [np.sum((x + np.roll(x, -1)) * cross), np.sum((y + np.roll(y, -1)) * cross)]
    top = next(facet for facet in prism.facets if facet.normal[2] > 0.5)
    np.testing.assert_allclose(top.centroid, [*(np.array(centroid) / (6 * area)), 1.0])
    assert not np.allclose(top.centroid[:2], base.mean(axis=0))
