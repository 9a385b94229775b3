"""The planner API: plain dataclasses in (``Problem``), plain dataclasses out (``GraspResult``)."""

from collections.abc import Callable

from .files import load_problem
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


def __getattr__(name: str) -> Callable[..., GraspResult]:
    # optimize() needs scipy.optimize (0.1-0.2 s to import): loaded when first asked for.
    if name == "optimize":
        from .optimization import optimize
        return optimize
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
