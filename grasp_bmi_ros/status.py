"""The one vocabulary of outcomes, from one SDP call up to a planned grasp.

A ``StrEnum``: every member is its own JSON string, so results, the CLI's JSON and the
node's messages read as before. Each layer uses its own part of it:

- one SDP (``bmi.relaxation``): FEASIBLE, INFEASIBLE, FAILED, CANCELLED;
- Algorithm 1 (``bmi.sequential``): CONVERGED, INFEASIBLE, NOT_CONVERGED, CANCELLED,
  SOLVER_FAILED;
- a grasp, an IK solve, a reachability sample (``planner``): CONVERGED, INFEASIBLE,
  NOT_CONVERGED, CANCELLED; the node adds ERROR for a job that raised.
"""

import enum


class Status(enum.StrEnum):
    """An outcome; compares equal to, and serialises as, its string value."""

    CONVERGED = "converged"
    INFEASIBLE = "infeasible"
    NOT_CONVERGED = "not_converged"
    CANCELLED = "cancelled"
    ERROR = "error"
    # Below the planner: an SDP that solved, one the solver gave up on, and Algorithm 1
    # ended by such an SDP.
    FEASIBLE = "feasible"
    FAILED = "failed"
    SOLVER_FAILED = "solver_failed"
