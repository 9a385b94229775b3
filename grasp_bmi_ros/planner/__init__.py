"""The planner API: plain dataclasses in (``Problem``), plain dataclasses out (``GraspResult``)."""

from .files import load_problem
from .optimization import optimize
from .result import Contact, GraspResult, Progress
from .schema import Problem, problem_from_dict
from .synthesis import GraspPlanner, plan

__all__ = [
    "Contact",
    "GraspPlanner",
    "GraspResult",
    "Problem",
    "Progress",
    "load_problem",
    "optimize",
    "plan",
    "problem_from_dict",
]
