"""What ``grasp-bmi`` imports: --help and a sphere's plan must not pay for heavy modules."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# cvxpy (0.7 s) only for a `solver` other than the direct path.
HEAVY = ("trimesh", "matplotlib", "yourdfpy", "ray", "cvxpy", "scipy.optimize", "lxml")
PROBE = """
import json, sys
from grasp_bmi_ros import cli
try:
    code = cli.main(sys.argv[1:])
except SystemExit as done:
    code = done.code
print(json.dumps({"code": code, "heavy": [m for m in %r if m in sys.modules]}),
      file=sys.stderr)
""" % (HEAVY,)


def run_cli(*argv):
    """Run grasp_bmi_ros.cli in a fresh interpreter; (exit code, heavy modules loaded)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this tree, not an installed copy
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    report = json.loads(done.stderr.strip().splitlines()[-1])
    return report["code"], report["heavy"]


@pytest.mark.parametrize("argv", [["--help"], ["plan", "--help"], ["optimize", "--help"],
                                  ["reachability", "--help"]])
def test_help_imports_nothing_heavy(argv):
    code, heavy = run_cli(*argv)
    assert code == 0 and heavy == []


def test_planning_a_sphere_imports_nothing_heavy(tmp_path):
    out = tmp_path / "grasp.json"
    code, heavy = run_cli("plan", "--problem", str(ROOT / "config" / "sphere.yaml"),
                          "--out", str(out))
    assert code == 0 and json.loads(out.read_text())["status"] == "converged"
    assert heavy == []


def test_planning_on_a_mesh_still_loads_it_with_trimesh(tmp_path):
    out = tmp_path / "grasp.json"
    code, heavy = run_cli("plan", "--problem", str(ROOT / "config" / "mesh.yaml"),
                          "--out", str(out))
    assert code == 0 and "trimesh" in heavy
