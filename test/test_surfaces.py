"""Meshes on their real surface and point clouds: every contact checked against the object.

The objects are non-convex (their hulls span holes and concavities), so a grasp on the hull
would put contacts in the air; the checks here use trimesh's proximity query on the true
mesh, independently of the planner's own check.
"""

import time

import numpy as np
from procedural_objects import bowl, l_bracket, mug, torus
import pytest
import trimesh

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.grasp import mesh_surface as mesh_module
from grasp_bmi_ros.grasp import point_cloud as cloud_module
from grasp_bmi_ros.grasp.contact_regions import _hull_rows
from grasp_bmi_ros.grasp.geometry import Polyhedron
from grasp_bmi_ros.grasp.mesh_surface import MeshSurface, mesh_surface
from grasp_bmi_ros.grasp.point_cloud import point_cloud_surface
from grasp_bmi_ros.grasp.point_files import read_points
from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict

PLANNER = GraspPlanner()


OBJECTS = {"torus": torus, "mug": mug, "l_bracket": l_bracket, "bowl": bowl}


def on_mesh(mesh, points, normals, size):
    """Distances (fraction of size) and normal angles (rad) of points to the true mesh."""
    _, distance, triangle = trimesh.proximity.closest_point(mesh, points)
    cosine = np.abs(np.sum(mesh.face_normals[triangle] * normals, axis=1))
    return distance / size, np.arccos(np.clip(cosine, 0, 1))


def region_samples(shape, per_facet=30, seed=0):
    """Random points of every admissible (shrunk) polygon, with their facet normals."""
    rng = np.random.default_rng(seed)
    points, normals = [], []
    for facet in shape.facets:
        corners = facet.shrunk_polygon
        weights = rng.dirichlet(np.ones(len(corners)), per_facet)
        points.append(weights @ corners)
        normals.append(np.repeat([facet.normal], per_facet, axis=0))
    return np.concatenate(points), np.concatenate(normals)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_non_convex_meshes_are_grasped_on_their_real_surface(name):
    mesh = OBJECTS[name]()
    problem = problem_from_dict({"object": {"type": "mesh", "vertices": mesh.vertices,
                                            "faces": mesh.faces,
                                            "position": [0.3, -0.2, 0.1],
                                            "orientation": [0.0911, 0.1822, 0.2733, 0.9397]}})
    shape = problem.object.shape
    assert isinstance(shape, MeshSurface)
    # Every point of every contact region is on the mesh, not only the planned contacts.
    points, normals = region_samples(shape)
    distance, angle = on_mesh(mesh, points, normals, shape.size)
    assert distance.max() < 1e-3 and angle.max() < 1e-2
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    pose = problem.object.pose
    contacts = pose.to_local(np.array([c.position for c in result.contacts]))
    contact_normals = pose.vector_to_local(np.array([c.normal for c in result.contacts]))
    distance, angle = on_mesh(mesh, contacts, contact_normals, shape.size)
    assert distance.max() < 1e-3 and angle.max() < 1e-2
    assert result.verification["max_surface_distance"] <= 1e-3 * shape.size


def test_the_hull_of_a_torus_spans_air_and_none_of_it_is_a_contact_region():
    mesh = torus()
    shape = mesh_surface(mesh.vertices, mesh.faces)
    hull = Polyhedron(mesh.vertices)
    top = next(f for f in hull.facets if f.normal[2] > 1 - 1e-9)
    # The hull's top facet is a disc over the hole, ~15 mm from the tube at its centre.
    assert on_mesh(mesh, top.centroid[None], top.normal[None], 1.0)[0][0] > 0.01
    # No admissible facet lies on that plane, and the shrunk polytope P_s (eq. 17) stays
    # strictly below it: eq. 16-17 cannot put a contact there.
    assert not any(f.normal[2] > 1 - 1e-6 for f in shape.facets)
    shrunk = np.concatenate([f.shrunk_polygon for f in shape.facets])
    assert shrunk[:, 2].max() < top.offset - 1e-4


def test_shrunk_polygons_touch_no_other_facet_plane():
    # The soundness argument of surface_facets: P_s meets a facet plane of Q only in that
    # facet's own shrunk polygon.
    shape = mesh_surface(*(lambda m: (m.vertices, m.faces))(l_bracket()))
    normals, offsets = shape.halfspaces
    for facet in shape.facets:
        heights = facet.shrunk_polygon @ normals.T - offsets
        own = np.argmin(np.linalg.norm(normals - facet.normal, axis=1))
        assert np.all(np.abs(heights[:, own]) < 1e-12)
        assert np.all(np.delete(heights, own, axis=1) < -1e-6)


def test_surface_hull_keeps_the_convex_hull():
    mesh = torus()
    problem = problem_from_dict({"object": {"type": "mesh", "vertices": mesh.vertices,
                                            "faces": mesh.faces, "surface": "hull"}})
    assert isinstance(problem.object.shape, Polyhedron)
    assert problem.object.to_dict()["surface"] == "hull"


def test_noisy_cloud_of_a_non_convex_object_gives_contacts_on_the_true_surface():
    mesh = l_bracket()
    rng = np.random.default_rng(3)
    points = trimesh.sample.sample_surface(mesh, 20000, seed=3)[0]
    noisy = points + rng.normal(0.0, 0.0005, points.shape)
    problem = problem_from_dict({"object": {"type": "point_cloud", "points": noisy,
                                            "noise": 0.0005}})
    shape = problem.object.shape
    region, _ = region_samples(shape)
    assert trimesh.proximity.closest_point(mesh, region)[1].max() < 0.002
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    contacts = np.array([c.position for c in result.contacts])
    assert trimesh.proximity.closest_point(mesh, contacts)[1].max() < 0.002
    assert result.verification["max_surface_distance"] <= shape.surface_tolerances()[0]


def test_a_large_mesh_plans_fast():
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.05)  # 10242 vertices
    start = time.perf_counter()
    problem = problem_from_dict({"object": {"type": "mesh", "vertices": mesh.vertices,
                                            "faces": mesh.faces}})
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    assert time.perf_counter() - start < 20.0  # about 2 s unloaded: see BENCHMARKS.md


def test_mesh_file_and_inline_mesh_give_the_same_surface(tmp_path):
    mesh = l_bracket()
    mesh.export(tmp_path / "l.ply")
    from_file = problem_from_dict({"object": {"type": "mesh", "mesh_file": "l.ply"}},
                                  base_dir=tmp_path).object.shape
    inline = problem_from_dict({"object": {"type": "mesh", "vertices": mesh.vertices.tolist(),
                                           "faces": mesh.faces.tolist()}}).object.shape
    assert len(from_file.facets) == len(inline.facets) == 6
    np.testing.assert_allclose(from_file.vertices, inline.vertices, atol=1e-12)


def test_surfaces_scale_and_translate_with_their_mesh():
    mesh = l_bracket()
    shape = mesh_surface(mesh.vertices, mesh.faces)
    moved = shape.translated([1.0, 2.0, 3.0]).scaled(2.0)
    assert moved.size == pytest.approx(2 * shape.size)
    np.testing.assert_allclose(moved.center, 2 * (shape.center + [1, 2, 3]))
    points = np.random.default_rng(0).normal(shape.center, 0.05, (20, 3))
    near, normals = shape.project(points)
    moved_near, moved_normals = moved.project(2 * (points + [1, 2, 3]))
    np.testing.assert_allclose(moved_near, 2 * (near + [1, 2, 3]), atol=1e-12)
    np.testing.assert_allclose(moved_normals, normals)
    assert np.all(moved.surface_deviation(moved_near, moved_normals)[0] < 1e-12)


@pytest.mark.parametrize("count", [1, 2, 3])
def test_hull_rows_describe_fewer_than_four_normals_exactly(count):
    normals = np.eye(3)[:count]
    equalities, inequalities = _hull_rows(normals)
    rng = np.random.default_rng(count)
    inside = rng.dirichlet(np.ones(count), 20) @ normals
    for a, b in equalities:
        assert np.allclose(inside @ a, b)
    for a, b in inequalities:
        assert np.all(inside @ a <= b + 1e-12)
    outside = np.array([1.2, -0.1, 0.0]) if count > 1 else np.array([0.9, 0.1, 0.0])
    assert not (all(abs(outside @ a - b) < 1e-9 for a, b in equalities)
                and all(outside @ a <= b + 1e-9 for a, b in inequalities))


def write_pcd(path, points, binary):
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              f"WIDTH {len(points)}\nHEIGHT 1\nPOINTS {len(points)}\n"
              f"DATA {'binary' if binary else 'ascii'}\n")
    body = (points.astype("<f4").tobytes() if binary
            else "".join(f"{x} {y} {z}\n" for x, y, z in points).encode())
    path.write_bytes(header.encode() + body)


@pytest.mark.parametrize("name", ["c.ply", "c.pcd", "b.pcd", "c.xyz", "c.csv", "c.npy"])
def test_point_files_of_every_format_read_the_same_points(tmp_path, name):
    points = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32).astype(float)
    path = tmp_path / name
    if name.endswith(".ply"):
        trimesh.PointCloud(points).export(path)
    elif name.endswith(".pcd"):
        write_pcd(path, points, binary=name.startswith("b"))
    elif name.endswith(".xyz"):
        np.savetxt(path, points)
    elif name.endswith(".csv"):
        np.savetxt(path, points, delimiter=",")
    else:
        np.save(path, points)
    np.testing.assert_allclose(read_points(path), points, atol=1e-6)


@pytest.mark.parametrize("name, header, delimiter, order", [
    ("h.csv", "x,y,z", ",", [0, 1, 2]),
    ("cc.txt", "//X,Y,Z,R,G,B", ",", [0, 1, 2]),
    ("i.csv", "intensity;z;x;y", ";", [2, 3, 1]),
    ("s.xyz", "# x y z", " ", [0, 1, 2]),
    ("n.csv", "", ";", [0, 1, 2]),
])
def test_text_clouds_with_headers_and_delimiters(tmp_path, name, header, delimiter, order):
    # Exported clouds (pandas, CloudCompare, European CSV) were refused: "could not
    # convert string 'x' to float64".
    table = np.random.default_rng(1).normal(size=(40, 6 if "R" in header else 4))
    path = tmp_path / name
    np.savetxt(path, table, delimiter=delimiter, header=header, comments="")
    np.testing.assert_allclose(read_points(path), table[:, order], atol=1e-12)


@pytest.mark.parametrize("text", [
    "# exported by foo, v1.2\n1 2 3\n4 5 6\n",  # a comment's comma is no delimiter
    "x,y,z,\n1,2,3,\n4,5,6,\n",  # trailing delimiters end the rows
    "# scan 7; units m\nx y z\n1 2 3\n4 5 6\n",  # the header is just above the rows
    "\n\n1;2;3\n# a comment between rows\n4;5;6\n",
    "i,z,x,y\n# units: m\n0,3,1,2\n0,6,4,5\n",  # a comment between header and rows
])
def test_text_clouds_as_exporters_write_them(tmp_path, text):
    # Were refused: the first line's "," or ";" was taken for the delimiter, and a
    # trailing delimiter for an empty column.
    path = tmp_path / "cloud.txt"
    path.write_text(text)
    np.testing.assert_array_equal(read_points(path), [[1, 2, 3], [4, 5, 6]])


def test_a_header_naming_more_columns_than_the_rows_have_is_refused(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("i,x,y,z\n1,2,3\n4,5,6\n")
    with pytest.raises(InputError, match=r"object.points_file: .*header puts x, y, z in "
                       r"columns \[2, 3, 4\] but its rows have 3"):
        read_points(path)


def test_cloud_file_is_grasped(tmp_path):
    points = trimesh.sample.sample_surface(trimesh.creation.box(extents=[0.06, 0.04, 0.03]),
                                           5000, seed=0)[0]
    np.save(tmp_path / "box.npy", points)
    problem = problem_from_dict({"object": {"type": "point_cloud", "points_file": "box.npy"}},
                                base_dir=tmp_path)
    assert len(problem.object.shape.facets) == 6
    assert problem.object.to_dict()["facet_shrink"] == 0.8
    assert PLANNER.plan(problem).status == "converged"


FLAT = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 3, 0]]


@pytest.mark.parametrize("obj, field, words", [
    ({"type": "point_cloud", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}, "object.points",
     "at least 4"),
    ({"type": "point_cloud", "points": FLAT}, "object.points", "coplanar"),
    ({"type": "point_cloud", "points": [[k, 2 * k, 3 * k] for k in range(6)]}, "object.points",
     "colinear"),
    ({"type": "point_cloud", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan]]},
     "object.points", "finite"),
    ({"type": "point_cloud", "points": FLAT, "noise": -1.0}, "object.noise", ">= 0"),
    ({"type": "point_cloud"}, "object.points_file", "exactly one"),
    ({"type": "point_cloud", "points": FLAT, "points_file": "x.npy"}, "object.points_file",
     "exactly one"),
    ({"type": "mesh", "vertices": np.eye(3).tolist() + [[0, 0, 0]], "faces": []},
     "object.faces", "no faces"),
    ({"type": "mesh", "vertices": np.eye(3).tolist() + [[0, 0, 0]]}, "object.faces",
     "required"),
    ({"type": "mesh", "vertices": np.eye(3).tolist() + [[0, 0, 0]], "faces": [[0, 1, 9]]},
     "object.faces", "indices"),
    ({"type": "mesh", "mesh_file": "x.stl", "surface": "inside"}, "object.surface", "real"),
    ({"type": "mesh", "vertices": np.eye(3).tolist() + [[0, 0, 0]], "faces": [[0, 1, 2]],
      "facet_shrink": 1.0}, "object.facet_shrink", "(0, 1)"),
])
def test_bad_clouds_and_meshes_name_the_field(obj, field, words):
    with pytest.raises(InputError) as error:
        problem_from_dict({"object": obj})
    assert error.value.field == field and words in error.value.reason, error.value


@pytest.mark.parametrize("kind, key, name, content, words", [
    ("mesh", "mesh_file", "empty.stl", b"", "is empty"),
    ("mesh", "mesh_file", "folder", None, "is a directory"),
    ("point_cloud", "points_file", "empty.npy", b"", "is empty"),
    ("point_cloud", "points_file", "cloud.xyzzy", b"0 0 0\n", "unknown point format"),
    ("point_cloud", "points_file", "junk.pcd", b"VERSION 0.7\nDATA ascii\n1 2 3\n", "cannot read"),
    ("point_cloud", "points_file", "compressed.pcd",
     b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary_compressed\n\x00",
     "not supported"),
    ("point_cloud", "points_file", "missing.npy", None, "no such file"),
])
def test_bad_files_name_the_field(tmp_path, kind, key, name, content, words):
    for surface in ("real", "hull") if kind == "mesh" else (None,):
        check_bad_file(tmp_path, kind, key, name, content, words, surface)


def check_bad_file(tmp_path, kind, key, name, content, words, surface):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    elif name == "folder":
        path.mkdir(exist_ok=True)
    obj = {"type": kind, key: name, **({"surface": surface} if surface else {})}
    with pytest.raises(InputError) as error:
        problem_from_dict({"object": obj}, base_dir=tmp_path)
    assert error.value.field == f"object.{key}" and words in error.value.reason, error.value


def test_huge_inputs_are_refused(tmp_path, monkeypatch):
    np.save(tmp_path / "big.npy", np.random.default_rng(0).normal(size=(100, 3)))
    monkeypatch.setattr(mesh_module, "MAX_FILE_BYTES", 1000)
    with pytest.raises(InputError, match="over the limit") as error:
        problem_from_dict({"object": {"type": "point_cloud", "points_file": "big.npy"}},
                          base_dir=tmp_path)
    assert error.value.field == "object.points_file"
    monkeypatch.setattr(cloud_module, "MAX_POINTS", 50)
    with pytest.raises(InputError, match="over the limit") as error:
        point_cloud_surface(np.random.default_rng(0).normal(size=(100, 3)))
    assert error.value.field == "object.points"


def test_node_parameters_give_a_mesh_or_cloud_from_its_file(tmp_path):
    from grasp_bmi_ros.node import PARAMETERS, object_data

    values = {name: default for name, (default, _) in PARAMETERS.items()}
    np.save(tmp_path / "box.npy", trimesh.sample.sample_surface(
        trimesh.creation.box(extents=[0.06, 0.04, 0.03]), 3000, seed=0)[0])
    values.update({"object.type": "point_cloud", "object.points_file": str(tmp_path / "box.npy"),
                   "object.noise": 0.0})
    data = {"object": object_data(values)}
    assert set(data["object"]) >= {"points_file", "noise"} and "points" not in data["object"]
    assert len(problem_from_dict(data).object.shape.facets) == 6
    values.update({"object.type": "mesh", "object.mesh_file": str(tmp_path / "box.npy")})
    data = {"object": object_data(values)}
    assert "vertices" not in data["object"] and data["object"]["surface"] == "real"


def test_a_large_cloud_is_reconstructed_from_a_sample_and_checked_against_all(monkeypatch):
    points = trimesh.sample.sample_surface(trimesh.creation.box(extents=[0.06, 0.04, 0.03]),
                                           4000, seed=0)[0]
    monkeypatch.setattr(cloud_module, "RECONSTRUCTION_POINTS", 2000)
    shape = point_cloud_surface(points)
    assert len(shape.points) == 4000 and len(shape.facets) == 6


def test_a_finely_tessellated_face_is_as_admissible_as_a_coarse_one():
    def areas(mesh):
        shape = mesh_surface(mesh.vertices, mesh.faces)
        return sorted(0.5 * np.linalg.norm(np.cross(f.polygon[1:-1] - f.polygon[0],
                                                    f.polygon[2:] - f.polygon[0]), axis=1).sum()
                      for f in shape.facets)
    coarse, fine = l_bracket(), l_bracket()
    for _ in range(4):
        fine = fine.subdivide()
    # The L-shaped sides: the greedy convex part covers most of the 10 x 1 cm base arm.
    assert len(fine.faces) > 100 * len(coarse.faces)
    np.testing.assert_allclose(areas(fine), areas(coarse), rtol=1e-9)
    assert sorted(areas(coarse))[2] > 9e-4  # the smaller L side
