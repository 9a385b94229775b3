"""The one result schema, shared by JSON output, the ROS result topic and the API."""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import TYPE_CHECKING

from ..status import Status

if TYPE_CHECKING:  # names used in annotations only
    from .verification import GraspVerdict, PostureVerdict


@dataclass
class Contact:
    """One contact in the world (or robot base) frame."""

    position: list[float]
    normal: list[float]
    force: list[float]
    cone_edges: list[list[float]] | None = None
    link: str | None = None
    torsion: float | None = None  # soft fingers: the torque about the normal [N m]


@dataclass
class Progress:
    """What a progress callback sees after every SDP call."""

    phase: str
    iteration: int
    sdp_calls: int
    rank_residual: float | None = None
    lower_bound: float | None = None
    q1: float | None = None
    elapsed_seconds: float = 0.0


@dataclass
class GraspResult:
    """Outcome of plan() or optimize(); ``converged`` only after independent verification."""

    status: Status
    message: str = ""
    object: dict | None = None
    friction_coefficient: float | None = None
    cone: str | None = None
    num_cone_edges: int | None = None
    contacts: list[Contact] = field(default_factory=list)
    q1: float | None = None
    q1_upper: float | None = None
    q1_bound: str | None = None
    q1_lower_bound: float | None = None
    initial_q1: float | None = None
    sdp_calls: int = 0
    rank_gap: float | None = None
    rank_gaps: list[float] = field(default_factory=list)
    # Converged by polishing an SDP point (bmi.polish) rather than on the rank gap: then
    # what convergence was judged on is bmi_residual, the BMI's largest violation there.
    polished: bool = False
    bmi_residual: float | None = None
    rank_residuals: list[float] = field(default_factory=list)
    solve_seconds: float = 0.0
    build_seconds: float = 0.0
    total_seconds: float = 0.0
    attempts: int = 0
    verification: dict | None = None
    joint_positions: dict[str, float] | None = None
    link_poses: dict | None = None
    history: list[dict] | None = None
    contact_model: str | None = None
    torsional_friction: float | None = None
    clearance: float | None = None
    obstacles: list[dict] | None = None
    min_clearance: float | None = None  # with a robot: the least link distance (exact)
    min_clearance_link: str | None = None
    # Self-collision (grasp.self_collision): the least distance between two checked links
    # and their names, and the link pairs not checked, each [a, b, reason].
    min_self_clearance: float | None = None
    min_self_clearance_pair: list[str] | None = None
    self_collision_disabled: list[list[str]] | None = None
    # robot.touch_links and touch_depth as solved, and the least distance of a touch
    # link to the object (negative: how deep it reaches in) and that link.
    touch_links: list[str] | None = None
    touch_depth: float | None = None
    min_touch_distance: float | None = None
    min_touch_link: str | None = None
    # A robot on a faceted object (planner.robot_facets): the facet index of each
    # contact, and each planned facet assignment's status and message.
    contact_facets: list[int] | None = None
    facet_assignments: list[dict] | None = None

    def record(self, grasp: GraspVerdict, posture: PostureVerdict | None = None) -> None:
        """Set what ``verify_grasp`` (and with a robot ``verify_posture``) computed."""
        self.verification = dict(grasp.verification, reasons=list(grasp.verification["reasons"]))
        self.q1 = grasp.q1
        if not grasp.exact:
            self.q1_upper = grasp.q1_upper
        self.q1_bound = grasp.q1_bound
        self.contacts = list(grasp.contacts)
        if posture is None:
            return
        for name, value in posture.clearances.items():
            setattr(self, name, value)
        self.joint_positions = posture.joint_positions
        self.link_poses = posture.link_poses
        self.verification["posture"] = not posture.failures
        self.verification["reasons"].extend(posture.failures)

    def forget_grasp(self) -> None:
        """Drop a checked candidate's grasp: for results that end without one.

        An infeasible or cancelled result must not carry the last candidate a run
        rejected (a circular-cone run's, before the pyramids' run ended otherwise).
        Every field but the run's own (RUN_FIELDS) is the grasp's, and is reset.
        """
        for spec in fields(self):
            if spec.name not in RUN_FIELDS:
                setattr(self, spec.name, spec.default if spec.default_factory is MISSING
                        else spec.default_factory())

    def to_dict(self) -> dict:
        """JSON-able dict; keys that do not apply to this result are left out."""
        data = asdict(self)
        data["contacts"] = [{k: v for k, v in c.items() if v is not None}
                            for c in data["contacts"]]
        optional = ("q1_upper", "q1_bound", "q1_lower_bound", "initial_q1", "joint_positions",
                    "link_poses", "history", "torsional_friction", "clearance", "obstacles",
                    "min_clearance", "min_clearance_link", "min_self_clearance",
                    "min_self_clearance_pair", "self_collision_disabled", "touch_links",
                    "touch_depth", "min_touch_distance", "min_touch_link",
                    "contact_facets", "facet_assignments")
        return _json_safe({k: v for k, v in data.items() if not (k in optional and v is None)})


# What a run says of itself, the problem and the start, which a result without a grasp
# keeps; every other GraspResult field describes the grasp (forget_grasp).
RUN_FIELDS = frozenset({
    "status", "message", "object", "friction_coefficient", "cone", "num_cone_edges",
    "initial_q1", "sdp_calls", "rank_gap", "rank_gaps", "polished", "bmi_residual",
    "rank_residuals", "solve_seconds", "build_seconds", "total_seconds", "attempts",
    "history", "contact_model", "torsional_friction", "clearance", "obstacles",
    "self_collision_disabled", "touch_links", "touch_depth", "facet_assignments"})


def _json_safe(value):
    """Replace inf and nan (which JSON cannot carry) by None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value
