"""Shared by the test modules: robots (URDF texts, models, postures) and the objects' path."""

from pathlib import Path
import sys

import numpy as np
import pytest

from grasp_bmi_ros.bmi.relaxation import svec_indices

# The procedural objects (procedural_objects.py) live beside the meshes, for the benches too.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "config" / "meshes"))

# The last joint of SKEW_URDF, a branch off link a.
_BRANCH = """  <joint name="branch" type="revolute">
    <parent link="a"/><child link="e"/>
    <origin xyz="-0.1 0 0.2" rpy="3.0 -0.1 0.2"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>"""

# Skewed and non-unit axes, rpy origins on every joint type, a branch, and a mesh that does
# not exist (meshes must never be loaded).
SKEW_URDF = """<?xml version="1.0" encoding="utf-8"?>
<robot name="skew">
  <link name="root">
    <visual><geometry><mesh filename="package://nowhere/meshes/root.stl"/></geometry></visual>
  </link>
  <link name="a"/>
  <link name="b">
    <collision>
      <origin xyz="0.01 0.02 0.03" rpy="0.1 -0.2 0.3"/>
      <geometry><box size="0.1 0.2 0.3"/></geometry>
    </collision>
  </link>
  <link name="c"/>
  <link name="d">
    <collision><geometry><cylinder radius="0.1" length="0.2"/></geometry></collision>
  </link>
  <link name="e"/>
  <joint name="skew_revolute" type="revolute">
    <parent link="root"/><child link="a"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.4 -0.7 1.1"/>
    <axis xyz="0.3 -0.5 0.81"/>
    <limit lower="-1.2" upper="2.0" effort="1" velocity="1"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="a"/><child link="b"/>
    <origin xyz="0 0.25 -0.05" rpy="-2.0 0.3 0.9"/>
    <axis xyz="-0.6 0.0 0.8"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="b"/><child link="c"/>
    <origin xyz="0.05 0 0.1" rpy="1.3 0.2 -0.4"/>
    <axis xyz="0 0.6 -0.8"/>
    <limit lower="-0.1" upper="0.3" effort="1" velocity="1"/>
  </joint>
  <joint name="weld" type="fixed">
    <parent link="c"/><child link="d"/>
    <origin xyz="0.2 0.1 0" rpy="0.5 1.0 -1.5"/>
    <axis xyz="0 0 0"/>
  </joint>
""" + _BRANCH + """
</robot>
"""

# The kinematics variant: the last joint hangs below the fixed joint (a chain of every
# joint type, skewed axes) and its range is wider than 2 pi.
_WIDE = _BRANCH.replace('name="branch"', 'name="wide"').replace(
    '<parent link="a"/>', '<parent link="d"/>').replace(
    'lower="-0.5" upper="0.5"', 'lower="-7.0" upper="5.0"')
SKEW_CHAIN_URDF = SKEW_URDF.replace(_BRANCH, _WIDE)


@pytest.fixture(scope="module")
def shipped():
    """Return the shipped IRB140 + Robotiq model."""
    from grasp_bmi_ros.grasp.robot_model import load_robot
    return load_robot("irb140_robotiq")


@pytest.fixture(scope="module")
def skew():
    """Return SKEW_URDF's model (a branch)."""
    from grasp_bmi_ros.grasp.robot_model import load_robot
    return load_robot(SKEW_URDF)


@pytest.fixture(scope="module")
def skew_chain():
    """Return SKEW_CHAIN_URDF's model (one chain of every joint type)."""
    from grasp_bmi_ros.grasp.robot_model import load_robot
    return load_robot(SKEW_CHAIN_URDF)


def box_distances(robot, joint_positions, target):
    """{link: signed distance of its first collision box to ``target``} (an FCL object).

    FCL objects of the tests' own, at yourdfpy's poses of ``joint_positions``: an
    independent measure of what the planner's collision check reports.
    """
    import fcl
    poses = robot.forward_kinematics_yourdfpy(joint_positions)
    request = fcl.DistanceRequest(enable_signed_distance=True)
    distances = {}
    for link, (size, origin) in robot.collision_boxes.items():
        transform = poses[link] @ origin
        box = fcl.CollisionObject(fcl.Box(*size), fcl.Transform(transform[:3, :3],
                                                                transform[:3, 3]))
        distances[link] = fcl.distance(box, target, request, fcl.DistanceResult())
    return distances


def random_postures(model, count, seed):
    """Yield ``count`` postures drawn uniformly within the joint limits (+-pi without)."""
    rng = np.random.default_rng(seed)
    limits = model.joint_limits()
    for _ in range(count):
        yield {name: rng.uniform(-np.pi, np.pi) if lower is None else rng.uniform(lower, upper)
               for name, (lower, upper) in limits.items()}


def worst_violation(program, x):
    """Return the largest violation of any row of ``program`` at x, row by row here."""
    worst = 0.0
    for constraint in program.constraints:
        values = np.array([row.evaluate(x) for row in constraint.rows])
        if constraint.kind == "zero":
            worst = max(worst, np.max(np.abs(values)))
        elif constraint.kind == "nonnegative":
            worst = max(worst, -np.min(values))
        elif constraint.kind == "lorentz":
            worst = max(worst, np.linalg.norm(values[1:]) - values[0])
        else:
            rows, cols, _ = svec_indices(constraint.size)
            matrix = np.zeros((constraint.size, constraint.size))
            matrix[rows, cols] = matrix[cols, rows] = values
            worst = max(worst, -np.linalg.eigvalsh(matrix)[0])
    return worst


@pytest.fixture
def short_facet_search(monkeypatch):
    """Shorten the facet search to seconds: fewer assignments, one grasp, fewer steps."""
    import grasp_bmi_ros.planner.facet_search as facet_search
    import grasp_bmi_ros.planner.search as search

    monkeypatch.setattr(search, "CLIMB_STEPS", 2)
    monkeypatch.setattr(facet_search, "MAX_ASSIGNMENTS", 40)
    monkeypatch.setattr(facet_search, "LONG_CANDIDATES", 2)
    monkeypatch.setattr(facet_search, "KEEP", 1)
