"""The command line's own defects: outputs checked before solving, vectors, flags, Ctrl-C."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPHERE = str(ROOT / "config" / "sphere.yaml")
DIAMOND = str(ROOT / "config" / "diamond.yaml")


def run_cli(*args, timeout=120):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this tree, not an installed copy
    return subprocess.run([sys.executable, "-m", "grasp_bmi_ros.cli", *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


def one_line(done):
    """The single stderr line of a bad-input exit."""
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    return lines[0]


@pytest.mark.parametrize("bad", ["{tmp}/missing/r.json", "/proc/x.json"])
@pytest.mark.parametrize("command, flag", [
    (["plan", "--problem", SPHERE], "--out"),
    (["plan", "--problem", SPHERE], "--plot"),
    (["optimize", "--problem", DIAMOND], "--out"),
    (["optimize", "--problem", DIAMOND], "--plot"),
    (["optimize", "--problem", DIAMOND], "--progress-plot"),
    (["ik", "--target", "0.3,0.2,0.3"], "--out"),
])
def test_an_unwritable_output_is_refused_before_solving(tmp_path, command, flag, bad):
    path = bad.format(tmp=tmp_path)
    line = one_line(run_cli(*command, flag, path))
    # Before solving: a solve would print its progress and result line first.
    assert flag in line and path in line


def test_reachability_checks_its_directory_before_solving(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for out in (str(blocker / "maps"), "/proc/maps"):
        line = one_line(run_cli("reachability", "--samples", "400", "--box-center",
                                "0.5,0,0.4", "--out", out))
        assert "--out" in line and out in line


def test_a_probe_leaves_nothing_behind(tmp_path):
    from grasp_bmi_ros.commands.common import check_writable, check_writable_dir

    existing = tmp_path / "kept.json"
    existing.write_text("old")
    check_writable(str(existing), "--out")
    check_writable(str(tmp_path / "new.json"), "--out")
    check_writable_dir(str(tmp_path / "a" / "b"), ("x.csv", "y.png"), "--out")
    assert existing.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.json"]


@pytest.mark.parametrize("argv, glued", [
    (["ik", "--target", "-0.3,0.2,0.3"], ["ik", "--target=-0.3,0.2,0.3"]),
    (["ik", "--point", "-.1,0,0", "--target", "1,2,3"], ["ik", "--point=-.1,0,0",
                                                         "--target", "1,2,3"]),
    (["reachability", "--box-center", "-0.5,0,0.4", "--box-size", "0.2"],
     ["reachability", "--box-center=-0.5,0,0.4", "--box-size", "0.2"]),
    (["ik", "--target=-1,0,0", "-2"], ["ik", "--target=-1,0,0", "-2"]),
])
def test_a_vector_may_start_with_a_minus_sign(argv, glued):
    from grasp_bmi_ros.cli import build_parser, glue_negative_values

    assert glue_negative_values(argv) == glued
    if argv[1] == "--target":
        assert build_parser().parse_args(glued).target == "-0.3,0.2,0.3"


def test_ik_takes_a_target_with_a_negative_first_coordinate(tmp_path):
    out = tmp_path / "ik.json"
    done = run_cli("ik", "--target", "-0.3,0.2,0.3", "--point", "-0.0,0,0", "--out", str(out))
    assert "expected one argument" not in done.stderr
    assert done.returncode in (0, 1) and '"target": [\n    -0.3' in out.read_text()


@pytest.mark.parametrize("args, flag", [
    (["--samples", "0"], "--samples: must be a positive integer"),
    (["--samples", "5", "--box-size", "-1"], "--box-size: must be a positive number"),
    (["--samples", "5", "--box-size", "nan"], "--box-size: must be a positive number"),
    (["--samples", "5", "--workers", "0"], "--workers: must be a positive integer"),
])
def test_reachability_errors_name_the_flags(tmp_path, args, flag):
    done = run_cli("reachability", *args, "--box-center", "0.9,0,0.35", "--out",
                   str(tmp_path))
    assert flag in one_line(done)


ONE_JOINT = """<robot name="r"><link name="a"/>
<link name="b"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
<joint name="j" type="revolute"><parent link="a"/><child link="b"/>
<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


@pytest.mark.parametrize("xyz, rpy", [("0 nan 0", "0 0 0"), ("0 0 0", "0 0 1e400"),
                                      ("inf 0 0", "0 0 0")])
def test_a_non_finite_joint_origin_is_bad_input(tmp_path, xyz, rpy):
    urdf = tmp_path / "r.urdf"
    urdf.write_text(ONE_JOINT.format(xyz=xyz, rpy=rpy))
    line = one_line(run_cli("ik", "--robot", str(urdf), "--link", "b", "--target", "0,0,0"))
    assert "robot.urdf" in line and "joint 'j'" in line and "finite" in line
