"""One status vocabulary: no status string is written outside grasp_bmi_ros/status.py."""

import ast
import io
import json
from pathlib import Path
import tokenize

from grasp_bmi_ros.planner import GraspResult
from grasp_bmi_ros.status import Status

PACKAGE = Path(__file__).resolve().parents[1] / "grasp_bmi_ros"


def _status_literals(path):
    """(line, literal) of every string literal in ``path`` that is a status value."""
    values = {status.value for status in Status}
    found = []
    for token in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if token.type != tokenize.STRING:
            continue
        try:
            value = ast.literal_eval(token.string)
        except ValueError:  # f-strings with fields
            continue
        if value in values:
            found.append((token.start[0], token.string))
    return found


def test_no_status_literal_outside_the_vocabulary():
    stray = [f"{path.relative_to(PACKAGE.parent)}:{line}: {literal}"
             for path in sorted(PACKAGE.rglob("*.py")) if path.name != "status.py"
             for line, literal in _status_literals(path)]
    assert not stray, "use grasp_bmi_ros.status.Status instead of:\n" + "\n".join(stray)


def test_the_scan_finds_a_literal(tmp_path):
    # The check above must be able to fail: a bare status string is found.
    module = tmp_path / "module.py"
    module.write_text('"""Doc."""\n\nSTATUS = "not_converged"\nNAME = f"{STATUS} x"\n')
    assert _status_literals(module) == [(3, '"not_converged"')]


def test_statuses_serialise_as_their_strings():
    data = GraspResult(status=Status.NOT_CONVERGED).to_dict()
    assert json.loads(json.dumps(data))["status"] == "not_converged"
    assert f"{Status.CANCELLED}" == "cancelled" and Status("infeasible") is Status.INFEASIBLE
