"""The command line's own defects: outputs checked before solving, vectors, flags, Ctrl-C."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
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
    """Return the single stderr line of a bad-input exit."""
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


def interrupt(args, seconds=None, after=None, cwd=ROOT):
    """Run the CLI; SIGINT ``seconds`` after the start or once stderr shows ``after``.

    Returns (exit code, stdout, stderr, seconds from the signal to the exit).
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    # Its own process group, which the signal goes to, as a terminal's Ctrl-C does.
    process = subprocess.Popen([sys.executable, "-m", "grasp_bmi_ros.cli", *args], cwd=cwd,
                               env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                               text=True, start_new_session=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True)
    reader.start()
    started = time.monotonic()
    while not (seconds is not None and time.monotonic() - started > seconds
               or after is not None and any(after in line for line in lines)):
        assert process.poll() is None, "".join(lines)
        assert time.monotonic() - started < 120
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGINT)
    sent = time.monotonic()
    stdout = process.stdout.read()
    process.wait(timeout=30)
    reader.join(timeout=5)
    return process.returncode, stdout, "".join(lines), time.monotonic() - sent


def test_ctrl_c_while_a_big_mesh_loads_is_one_line_and_exit_1(tmp_path):
    import trimesh

    trimesh.creation.icosphere(subdivisions=6, radius=0.05).export(tmp_path / "big.stl")
    (tmp_path / "p.yaml").write_text("object: {type: mesh, mesh_file: big.stl}\n")
    code, stdout, stderr, seconds = interrupt(["plan", "--problem", "p.yaml"], seconds=1.5,
                                              cwd=tmp_path)
    assert code == 1 and "Traceback" not in stderr and seconds < 1.5, stderr
    assert "synthesis" not in stderr  # it was still loading
    assert stderr.strip().splitlines() == ["grasp-bmi: plan: cancelled (Ctrl-C)"]


def test_ctrl_c_during_a_solve_reports_cancelled(tmp_path):
    out = tmp_path / "r.json"
    code, _, stderr, seconds = interrupt(
        ["optimize", "--problem", DIAMOND, "--iterations", "50", "--out", str(out)],
        after="optimization: iteration")
    assert code == 1 and "Traceback" not in stderr and seconds < 2, stderr
    result = json.loads(out.read_text())
    assert result["status"] == "cancelled" and "cancelled" in result["message"]


def test_ctrl_c_stops_the_reachability_workers(tmp_path):
    code, _, stderr, seconds = interrupt(
        ["reachability", "--samples", "4000", "--box-center", "0.9,0,0.35", "--workers",
         "2", "--out", str(tmp_path)], after="reachability [")
    assert code == 1 and seconds < 3, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == "grasp-bmi: reachability: cancelled (Ctrl-C)"


def slow_plan(polls):
    """Return a plan() whose verification ignores should_stop for a minute, then converges."""
    def plan(problem, progress=None, should_stop=None):
        from grasp_bmi_ros.planner.synthesis import new_result

        for _ in range(polls):
            time.sleep(0.1)
        result = new_result(problem)
        result.status, result.message = "converged", "verified"
        return result
    return plan


@pytest.mark.parametrize("polls, cancelled_message", [
    (600, "before a verified result"),  # interrupted where it was after the grace
    (3, "after: verified"),  # returned converged within the grace: cancelled all the same
])
def test_ctrl_c_in_a_phase_that_does_not_poll(monkeypatch, tmp_path, capsys, polls,
                                              cancelled_message):
    from grasp_bmi_ros import cli
    from grasp_bmi_ros.planner import synthesis

    monkeypatch.setattr(synthesis, "plan", slow_plan(polls))
    out = tmp_path / "r.json"
    timer = threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT))
    # What main() found is what it leaves (a background job starts with SIGINT ignored).
    before = signal.getsignal(signal.SIGINT)
    started = time.monotonic()
    timer.start()
    code = cli.main(["plan", "--problem", SPHERE, "--out", str(out)])
    assert code == 1 and time.monotonic() - started < 2.5
    result = json.loads(out.read_text())
    assert result["status"] == "cancelled" and cancelled_message in result["message"]
    assert signal.getsignal(signal.SIGINT) is before


def test_optimize_progress_and_history_agree_and_end_with_the_result(tmp_path):
    import re

    out = tmp_path / "r.json"
    done = run_cli("optimize", "--problem", DIAMOND, "--iterations", "4", "--out", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    history = result["history"]
    lines = re.findall(r"optimization: iteration (\d+), SDP calls (\d+), Q1 >= ([\d.e+-]+)",
                       done.stderr)
    assert lines
    for iteration, calls, bound in lines:
        # Line k: the k iterations done (history[k]) and the SDPs of the next one.
        entry = history[int(iteration)]
        assert int(calls) >= entry["sdp_calls"]
        assert float(bound) == pytest.approx(max(e["lower_bound"] for e in
                                                 history[:int(iteration) + 1]), rel=1e-3)
    assert history[-1]["lower_bound"] == pytest.approx(result["q1_lower_bound"], rel=1e-9)
    assert history[-1]["q1"] == pytest.approx(result["q1"], rel=1e-9)
    assert result["message"].startswith(f"{len(history) - 1} iterations")


def test_optimize_with_a_robot_names_the_posture_checks(tmp_path):
    # The start: `grasp-bmi plan` on this problem (26 s), verified again by optimize.
    out, start = tmp_path / "r.json", Path(__file__).parent / "data" / \
        "robot_cylinder_linearized_grasp.json"
    done = run_cli("optimize", "--problem",
                   str(ROOT / "config" / "robot_cylinder_linearized.yaml"), "--start",
                   str(start), "--iterations", "1", "--out", str(out))
    result = json.loads(out.read_text())
    assert result["status"] == "converged", done.stderr
    assert "posture by forward kinematics (yourdfpy)" in result["message"]
    assert "exact distances (FCL)" in result["message"]


def test_the_shipped_fig15_sphere_is_the_benchs():
    import yaml

    source = (ROOT / "bench" / "bench_optimization.py").read_text()
    assert "MU, EDGES = 0.5, 4\n" in source
    assert 'SPHERE = {"object": {"type": "sphere", "radius": 1.0}, "contacts": 3,\n' \
           '          "friction_coefficient": MU, "cone": "linearized", "cone_edges": EDGES}' \
        in source
    shipped = yaml.safe_load((ROOT / "config" / "sphere_fig15.yaml").read_text())
    assert shipped == {"object": {"type": "sphere", "radius": 1.0}, "contacts": 3,
                       "friction_coefficient": 0.5, "cone": "linearized", "cone_edges": 4}


def test_ray_without_the_extra_is_one_line_naming_it(tmp_path, monkeypatch, capsys):
    from grasp_bmi_ros import cli

    # As if the install had no [ray] extra: importlib finds no module "ray".
    monkeypatch.setitem(sys.modules, "ray", None)
    code = cli.main(["reachability", "--samples", "2", "--box-center", "0.9,0,0.35",
                     "--ray", "auto", "--out", str(tmp_path / "map")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1
    assert "--ray" in err and "pip install 'grasp_bmi_ros[ray]'" in err
    assert not (tmp_path / "map").exists()


def test_solver_flag_plans_through_cvxpy_and_refuses_what_is_not_installed(tmp_path):
    out = tmp_path / "plan.json"
    done = run_cli("plan", "--problem", SPHERE, "--solver", "SCS", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["status"] == "converged"
    done = run_cli("plan", "--problem", SPHERE, "--solver", "NO_SUCH_SOLVER")
    assert done.returncode == 2 and len(done.stderr.splitlines()) == 1
    assert done.stderr.startswith("grasp-bmi: --solver: ") and "SCS" in done.stderr


def test_a_ctrl_c_swallowed_by_except_baseexception_is_raised_again():
    # trimesh's imports catch BaseException: the Ctrl-C of a mesh load must not vanish.
    from grasp_bmi_ros.commands.common import StickyInterrupt

    before, seen = signal.getsignal(signal.SIGINT), []
    with StickyInterrupt() as interrupt:
        try:
            try:
                signal.raise_signal(signal.SIGINT)
            except BaseException:
                seen.append("swallowed")
            deadline = time.monotonic() + 2
            while time.monotonic() < deadline:
                time.sleep(0.01)
        except KeyboardInterrupt:
            interrupt.caught()
            seen.append(("raised again", time.monotonic() < deadline - 1.5))
    assert seen == ["swallowed", ("raised again", True)]
    assert signal.getsignal(signal.SIGINT) is before
