"""Bilinear programs, their rank relaxation, and sequential SDP (Section 2).

Knows nothing of grasps: it solves any problem whose constraints are at most bilinear.
"""

from .polish import Polisher, polisher_for
from .polynomial import DegreeError, Quadratic, cross, dot, evaluate
from .program import BilinearProgram
from .relaxation import SemidefiniteRelaxation
from .sequential import BmiResult, IterationReport, SequentialSdpOptions, solve_bmi

__all__ = [
    "BilinearProgram",
    "BmiResult",
    "DegreeError",
    "IterationReport",
    "Polisher",
    "Quadratic",
    "SemidefiniteRelaxation",
    "SequentialSdpOptions",
    "cross",
    "dot",
    "evaluate",
    "polisher_for",
    "solve_bmi",
]
