"""Bad problem input gets one clear error naming the field; good files load."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from grasp_bmi_ros.commands.common import read_json
from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.planner import load_problem, problem_from_dict

CONFIG = Path(__file__).resolve().parents[1] / "config"
SPHERE = {"type": "sphere", "radius": 0.05}


@pytest.mark.parametrize("data, field", [
    ({"object": {"type": "torus", "radius": 1}}, "object.type"),
    ({"object": {"type": "sphere", "radius": -1}}, "object.radius"),
    ({"object": {"type": "sphere", "radius": math.nan}}, "object.radius"),
    ({"object": {"type": "sphere"}}, "object.radius"),
    ({"object": {"type": "cylinder", "radius": 0.1, "height": 0}}, "object.height"),
    ({"object": {"type": "ellipsoid", "semi_axes": [1, 2]}}, "object.semi_axes"),
    ({"object": {"type": "sphere", "radius": 1, "height": 2}}, "object.height"),
    ({"object": {"type": "sphere", "radius": 1, "colour": "red"}}, "object.colour"),
    ({"object": {"type": "polyhedron", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0],
                                                    [1, 1, 0]]}}, "object.vertices"),
    ({"object": {"type": "mesh", "mesh_file": "does-not-exist.stl"}}, "object.mesh_file"),
    ({"object": SPHERE, "friction_coefficient": -0.1}, "friction_coefficient"),
    ({"object": SPHERE, "contacts": 1}, "contacts"),
    ({"object": SPHERE, "contacts": 2.5}, "contacts"),
    # Ranges as the node's: beyond them, BMIs of gigabytes or an eps no grasp can meet.
    ({"object": SPHERE, "contacts": 21}, "contacts"),
    ({"object": SPHERE, "contacts": 10**20}, "contacts"),
    ({"object": SPHERE, "cone": "linearized", "cone_edges": 33}, "cone_edges"),
    ({"object": SPHERE, "epsilon": 1e6}, "epsilon"),
    ({"object": SPHERE, "epsilon": 1e-7}, "epsilon"),
    ({"object": SPHERE, "max_iterations": 0}, "max_iterations"),
    ({"object": SPHERE, "max_iterations": 10**6}, "max_iterations"),
    ({"object": SPHERE, "attempts": 101}, "attempts"),
    ({"object": SPHERE, "seed": 2**31}, "seed"),
    # With nonlinear cones: the edges of optimize's inscribed pyramids, in the same range.
    ({"object": SPHERE, "cone_edges": 2}, "cone_edges"),
    ({"object": SPHERE, "cone": "nonlinear", "cone_edges": 33}, "cone_edges"),
    ({"object": SPHERE, "cone": "nonlinear", "cone_edges": 4.5}, "cone_edges"),
    ({"object": SPHERE, "cone": "nonlinear", "cone_edges": True}, "cone_edges"),
    # Passes the rank test, then the shrunk facets' hull is flat to qhull.
    ({"object": {"type": "polyhedron", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0],
                                                    [1, 1, 0], [0.5, 0.5, 1e-8]]}},
     "object.vertices"),
    ({"object": SPHERE, "cone": "pyramid"}, "cone"),
    ({"object": SPHERE, "cone": "linearized", "cone_edges": 2}, "cone_edges"),
    ({"object": SPHERE, "epsilon": 0}, "epsilon"),
    ({"object": SPHERE, "speed": 3}, "speed"),
    ({"object": {**SPHERE, "orientation": [0, 0, 0, 0]}}, "object.orientation"),
    ({"contacts": 4}, "object"),
])
def test_bad_input_names_its_field(data, field):
    with pytest.raises(InputError) as error:
        problem_from_dict(data)
    assert error.value.field == field
    assert error.value.reason


def test_unreadable_mesh_file_is_an_input_error(tmp_path):
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01 not a mesh")
    with pytest.raises(InputError) as error:
        problem_from_dict({"object": {"type": "mesh", "mesh_file": "junk.stl"}},
                          base_dir=tmp_path)
    assert error.value.field == "object.mesh_file"


@pytest.mark.parametrize("path", sorted(CONFIG.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_problem_files_load(path):
    data = yaml.safe_load(path.read_text())
    if "object" in data:
        assert load_problem(path).object.type == data["object"]["type"]


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "grasp_bmi_ros.cli", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_plans_writes_json_and_picture(tmp_path):
    out, picture = tmp_path / "r.json", tmp_path / "g.png"
    done = run_cli("plan", "--problem", str(CONFIG / "sphere.yaml"), "--out", str(out),
                   "--plot", str(picture), "--seed", "2")
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["status"] == "converged" and result["verification"]["force_closure"]
    assert picture.stat().st_size > 10000
    assert "converged" in done.stderr


def test_cli_reports_no_grasp_with_exit_1():
    done = run_cli("plan", "--problem", str(CONFIG / "two_contacts.yaml"))
    assert done.returncode == 1
    assert json.loads(done.stdout)["status"] == "infeasible"


@pytest.mark.parametrize("content, field", [
    ({"object": {"type": "sphere", "radius": -2}}, "object.radius"),
    ({"object": SPHERE, "friction_coefficient": "lots"}, "friction_coefficient"),
])
def test_cli_bad_input_is_exit_2_and_one_line(tmp_path, content, field):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(content))
    done = run_cli("plan", "--problem", str(path))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0]
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("args", [["plan"], ["plan", "--problem", "missing.yaml"],
                                  ["plan", "--problem", "x", "--seed", "z"], ["fly"]])
def test_cli_usage_errors_are_exit_2_and_one_line(args, tmp_path):
    done = run_cli(*args, cwd=tmp_path)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("text, field", [
    ("object:\n  type: sphere\n  radius: 0.1\n  radius: 0.2\n", "object.radius"),
    ("object: {type: sphere, radius: 0.1}\ncontacts: 4\ncontacts: 5\n", "contacts"),
    ("object:\n  type: polyhedron\n  vertices: [{x: 1, x: 2}]\n", "object.vertices[0].x"),
])
def test_a_key_given_twice_is_an_error_naming_it(tmp_path, text, field):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        load_problem(path)
    assert error.value.field == field and "twice" in error.value.reason


def test_exponent_numbers_are_numbers(tmp_path):
    # YAML 1.1 (PyYAML) reads 1e-3 as a string; every problem file reads it as 0.001.
    path = tmp_path / "p.yaml"
    path.write_text("object:\n  type: sphere\n  radius: 1e-3\nepsilon: 5E-3\n"
                    "friction_coefficient: +1e0\nseed: 10\n")
    problem = load_problem(path)
    assert problem.object.shape.radius == 0.001 and problem.epsilon == 0.005
    assert problem.friction_coefficient == 1.0 and problem.seed == 10


def test_a_ros_parameters_file_is_named_as_such():
    with pytest.raises(InputError) as error:
        load_problem(CONFIG / "grasp_planner.yaml")
    assert error.value.field == "problem" and "ROS 2 parameters file" in error.value.reason


def test_a_binary_problem_file_is_an_input_error(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_bytes(bytes(range(256)))
    with pytest.raises(InputError) as error:
        load_problem(path)
    assert error.value.field == "problem" and "not a text file" in error.value.reason


def test_cli_says_a_params_file_is_not_a_problem_file():
    done = run_cli("plan", "--problem", str(CONFIG / "grasp_planner.yaml"))
    assert done.returncode == 2
    assert "ROS 2 parameters file" in done.stderr and "unknown key" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_start_file_with_a_key_given_twice_is_an_input_error(tmp_path):
    path = tmp_path / "start.json"
    path.write_text('{"status": "converged", "status": "infeasible"}')
    with pytest.raises(InputError) as error:
        read_json(path, "--start")
    assert error.value.field == "--start" and "'status'" in error.value.reason


@pytest.mark.parametrize("text, field", [("\x1f", "problem"), ("{'': 1}", "''"),
                                         ("object: {type: sphere, ' ': 1}", "object.' '")])
def test_found_by_fuzzing(tmp_path, text, field):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        load_problem(path)
    assert error.value.field == field


@pytest.mark.parametrize("data, field", [
    ({"0\n0": None}, "'0\\n0'"),
    ({"object": {"type": "sphere", "radius\n": 1.0}}, "object.'radius\\n'")])
def test_an_unprintable_key_is_named_quoted_in_one_line(data, field):
    with pytest.raises(InputError) as error:
        problem_from_dict(data)
    assert error.value.field == field and "\n" not in str(error.value)
