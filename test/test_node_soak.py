"""The node soak test of test_node.py, in a fresh process: a deployed node's memory."""

import os
from pathlib import Path
import subprocess
import sys

TEST = Path(__file__).with_name("test_node.py")


def test_a_fresh_node_runs_hundreds_of_plans_in_bounded_memory():
    name = f"{TEST}::test_soak_hundreds_of_plans_keep_the_memory_bounded"
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", name],
                         env=dict(os.environ, GRASP_BMI_SOAK="1"), capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "1 passed" in run.stdout, run.stdout[-3000:]
