"""Fuzzed problems: only InputError escapes the schema, and the CLI says it in one line."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.planner import load_problem, problem_from_dict
from grasp_bmi_ros.planner.schema import (CONE_TYPES, CONTACT_MODELS, OBJECT_FIELDS,
                                          POSE_FIELDS, PROBLEM_FIELDS, ROBOT_FIELDS)

ROOT = Path(__file__).resolve().parents[1]

# What YAML gives: scalars of every kind (non-finite and huge numbers too), lists, maps.
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**25, 10**25),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                    st.sampled_from(CONE_TYPES + CONTACT_MODELS + tuple(OBJECT_FIELDS)))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12)
# Near the schema: its keys, object types and their fields, with any values.
objects = st.builds(lambda kind, fields: {"type": kind, **fields},
                    st.sampled_from(tuple(OBJECT_FIELDS) + ("torus",)),
                    st.dictionaries(st.sampled_from(sum(OBJECT_FIELDS.values(), ())
                                                    + POSE_FIELDS), values, max_size=3))
robots = st.dictionaries(st.sampled_from(ROBOT_FIELDS), values, max_size=3)
problems = st.one_of(
    values,
    st.fixed_dictionaries({"object": objects},
                          optional={key: robots if key == "robot" else values
                                    for key in PROBLEM_FIELDS if key != "object"}))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems)
def test_only_input_errors_escape_the_schema(tmp_path_factory, data):
    base_dir = tmp_path_factory.getbasetemp()  # no mesh or cloud files to find there
    try:
        problem_from_dict(data, base_dir=base_dir)
    except InputError as error:
        assert error.field and error.reason and "\n" not in str(error)


def refused(path):
    try:
        load_problem(path)
    except InputError:
        return True
    return False


@settings(max_examples=4, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
@given(st.one_of(problems.map(lambda data: yaml.safe_dump(data, allow_unicode=True)),
                 st.text(max_size=40)))
def test_the_cli_refuses_a_fuzzed_problem_in_one_line(tmp_path, text):
    path = tmp_path / "p.yaml"
    path.write_text(text, encoding="utf-8")
    assume(refused(path))  # a valid problem would be solved: not what this tests
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "grasp_bmi_ros.cli", "plan", "--problem",
                           str(path)], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasp-bmi: "), done.stderr
    assert done.stdout == ""


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
