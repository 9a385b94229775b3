"""Robot descriptions shipped inside the package, found next to this module."""

import importlib.resources
import pathlib

from grasp_bmi_ros.errors import InputError

# The paper's ABB IRB140 with a Robotiq 3-finger hand: what every robot setting defaults to.
DEFAULT_ROBOT = "irb140_robotiq"
SHIPPED_ROBOTS = (DEFAULT_ROBOT, "arm7_parallel_gripper")


def shipped_robot_path(name=DEFAULT_ROBOT):
    """Return the path of the shipped URDF called ``name``.

    Located through importlib.resources so that it works from a source tree and from an
    installed package alike (the URDF must be installed as package data).
    """
    if name not in SHIPPED_ROBOTS:
        raise InputError("robot.urdf", f"no shipped robot {name!r}; shipped: {SHIPPED_ROBOTS}")
    resource = importlib.resources.files(__name__) / f"{name}.urdf"
    return pathlib.Path(str(resource))
