"""Inverse kinematics as a BMI (Section 3.2, 4.2): a point of a link reaches a target.

``IkSolver`` builds the SDP relaxation once per robot, link and link point; each target
only replaces the constants of the tagged target rows. Statuses: ``converged`` (a
posture that yourdfpy's forward kinematics confirms), ``infeasible`` (proved
unreachable) and ``not_converged`` (nothing can be said).

Clarabel's infeasibility detection on the feasibility SDP sometimes ends in a numerical
error just outside the workspace. Then a second relaxation, built once too, settles the
case: it minimises |reach - target| over the same constraints, a strictly feasible SDP,
and a positive minimum is a lower bound on the target's distance from every posture.

Trailing joints whose axes pass through the point (a wrist roll and the palm centre)
cannot move it: they stay at their rest value and out of the SDP, which then solves for
the point as a point of the last link that moves it.

Fast paths come first; each answer is still a yourdfpy-confirmed posture or a proof.
A target beyond the chain's reach (``ReachBound``: the sum of link lengths from the
circle the first joint sweeps) is proved unreachable without an SDP. Otherwise the
target rows are polished in joint space (``PointChain.polish``: on that chart every
kinematic row of eq. 18-19 holds by construction) from the rest posture
(``IkOptions.local_first``), then, when that fails, from the point of the first
relaxation solved to a loose tolerance (its infeasibility tolerances and the
certificate check are unchanged: infeasible there is proof as before) and from points
drawn about it. Only then does Algorithm 1 run, from the first relaxation solved tightly.
``IkResult.method`` names the step that decided (``IkMethod``).
"""

import enum
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..bmi import BilinearProgram, SemidefiniteRelaxation, SequentialSdpOptions, solve_bmi
from ..bmi.polish import draw_program_points
from ..errors import InputError
from ..grasp.geometry import vector
from ..grasp.kinematics import PostureCheck, add_robot_kinematics, joint_positions, rest_value
from ..grasp.point_chain import PointChain, ReachBound
from ..grasp.robot_model import RobotModel, load_robot
from ..robots import DEFAULT_ROBOT
from ..status import Status

DEFAULT_LINK = "palm"
_TARGET_TAG = "ik.target"
# Clarabel's reduced_tol_gap_abs and _rel (an AlmostSolved SDP's duality gap).
_REDUCED_GAP = 5e-5
# Relaxed distances above this prove a target unreachable (Clarabel solves to ~1e-8).
PROOF_DISTANCE = 1e-6
# A joint whose axis passes this close to the point moves it by at most twice as much.
AXIS_TOLERANCE = 1e-6
# Clarabel's gap and feasibility tolerances on the first relaxation of the fast path: its
# point only seeds the joint-space polish (measured on the IRB140: 1.7 ms and 6 interior-
# point iterations tight, 0.8 ms and 3 at 1e-2; read as joint values the point is 0.5-1 m
# from the target either way, no closer than the rest posture).
FIRST_TOLERANCE = 1e-2
# The polish aims this far inside the FK check's tolerance (one more step at most).
POLISH_FRACTION = 1e-2
# Polishes from points drawn about the relaxation's when its own fails. Measured on 300
# targets of random IRB140 postures: 37 polishes from the mean failed, 4 draws saved 36.
POLISH_DRAWS = 4


class IkMethod(enum.StrEnum):
    """The step of ``IkSolver.solve`` that decided a result (None while undecided)."""

    # Proofs of unreachability: the chain's reach bound (no SDP), the relaxation's
    # re-checked Farkas certificate, the distance relaxation's positive minimum.
    REACH_BOUND = "reach_bound"
    RELAXATION_CERTIFICATE = "relaxation_certificate"
    DISTANCE_RELAXATION = "distance_relaxation"
    # Confirmed postures: the joint-space polish from the rest posture (no SDP), from the
    # loose first relaxation's point or a draw about it, and Algorithm 1.
    REST_POLISH = "rest_polish"
    RELAXATION_POLISH = "relaxation_polish"
    SEQUENTIAL_SDP = "sequential_sdp"


@dataclass(frozen=True)
class IkOptions:
    """Sequential SDP knobs and the tolerance of the forward-kinematics check.

    An attempt that ends undecided is followed by another with the next seed, up to
    ``attempts`` in all: targets at joint-limit corners sometimes need the third (on the
    IRB140, 1 of 20 FK targets at limit corners of joints 1-6).
    """

    max_iterations: int = 60
    rank_tolerance: float = 1e-6
    stall_iterations: int = 6
    seed: int = 0
    attempts: int = 4
    position_tolerance: float = 1e-4
    # Polish from the rest posture before any SDP (measured on 300 targets of random
    # IRB140 postures: 282 reached, 0.6 ms each; the first relaxation's point, read as
    # joint values, is no closer to the target than the rest posture, and costs 1-2 ms).
    local_first: bool = True
    # False: no joint-space polish at all, Algorithm 1 alone after the reach bound (the
    # paper's method, whose SDP calls its Fig. 14 counts); local_first is then moot.
    polish: bool = True

    def sequential(self, attempt: int = 0) -> SequentialSdpOptions:
        return SequentialSdpOptions(max_iterations=self.max_iterations,
                                    rank_tolerance=self.rank_tolerance,
                                    stall_iterations=self.stall_iterations,
                                    seed=self.seed + attempt,
                                    # Tight: the first relaxation decides a target in
                                    # _sequential (the fast path already solved it loosely).
                                    loose_first_relaxation=False)


@dataclass(frozen=True)
class RobotPoint:
    """Which point of which link of which robot, its joint limits and IK options.

    ``robot`` is a URDF path, URDF text or shipped robot name; ``link`` defaults to
    ``palm`` and ``point`` (link frame) to the centre of the link's first collision box,
    or to the link frame's origin when it has no box (the result's message says which).
    ``build`` loads the robot and builds its ``IkSolver`` (the spec is picklable, so a
    worker process or Ray actor builds its own).
    """

    robot: str = DEFAULT_ROBOT
    base_link: str | None = None
    link: str | None = None
    point: tuple[float, float, float] | None = None
    joint_limits_override: dict[str, Sequence[float]] | None = None
    options: IkOptions = field(default_factory=IkOptions)

    def build(self) -> "IkSolver":
        robot = load_robot(self.robot, self.base_link)
        limits = robot.joint_limits(self.joint_limits_override)
        return IkSolver(robot, self.link, self.point, limits, self.options)


@dataclass(frozen=True, kw_only=True)
class IkProblem(RobotPoint):
    """A ``RobotPoint`` that must reach ``target`` (robot base frame, metres)."""

    target: tuple[float, float, float]


@dataclass
class IkResult:
    """Outcome of one IK query; ``converged`` only after the yourdfpy check.

    An ``infeasible`` result proved by the distance relaxation carries
    ``distance_bound``: no posture comes closer to the target than that (metres).
    ``method`` is the ``IkMethod`` that decided, None if nothing did.
    """

    status: Status
    link: str
    link_point: list[float]
    target: list[float]
    joint_positions: dict[str, float] | None = None
    reached_point: list[float] | None = None
    position_error: float | None = None
    distance_bound: float | None = None
    method: IkMethod | None = None
    sdp_calls: int = 0
    seconds: float = 0.0
    solver_seconds: float = 0.0
    message: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def resolve_link(robot: RobotModel, link: str | None,
                 point: ArrayLike | None) -> tuple[str, np.ndarray, str]:
    """Return (link, point in the link frame, what the point is), as ``IkProblem`` says."""
    if link is None:
        if DEFAULT_LINK not in robot.link_names:
            raise InputError("ik.link", f"the robot has no link {DEFAULT_LINK!r}; name one "
                                        f"of {robot.link_names}")
        link = DEFAULT_LINK
    elif link not in robot.link_names:
        raise InputError("ik.link", f"unknown link {link!r}; links: {robot.link_names}")
    if point is None:
        point, what = robot.link_point_default(link, field="ik.link")
        return link, np.array(point), what
    return link, vector(point, 3, "ik.point"), "given point"


@dataclass(frozen=True)
class MovingChain:
    """The IK point on the last link that moves it, the joints dropped on the way there.

    ``offset`` adds up how far the point lies from the dropped joints' axes: with them
    free instead of at rest, the point moves by at most 2 * offset.
    """

    link: str
    point: np.ndarray
    dropped: tuple[str, ...]
    offset: float


def moving_chain(robot: RobotModel, link: str, point: np.ndarray,
                 limits: dict[str, tuple[float, float]]) -> MovingChain:
    """Walk from ``link`` up past fixed joints and joints whose axis holds the point."""
    parent_joint = {joint.child: joint for joint in robot.joints}
    movable_above = {robot.base_link: False}
    for joint in robot.joints:
        movable_above[joint.child] = movable_above[joint.parent] or joint.type != "fixed"
    # A mimic joint or its leader moves other links too: it stays in the program.
    coupled = {j.name for j in robot.mimic_joints} | {j.mimic for j in robot.mimic_joints}
    dropped, offset = [], 0.0
    while movable_above[link]:
        joint = parent_joint[link]
        value = 0.0
        if joint.type != "fixed":
            # The axis is the line through the child frame's origin along joint.axis.
            distance = np.linalg.norm(point - (point @ joint.axis) * joint.axis)
            if joint.type == "prismatic" or distance > AXIS_TOLERANCE \
                    or not movable_above[joint.parent] or joint.name in coupled:
                break
            value = rest_value(*limits[joint.name])
            dropped.append(joint.name)
            offset += distance
        transform = joint.transform(value)
        point = transform[:3, :3] @ point + transform[:3, 3]
        link = joint.parent
    return MovingChain(link, np.asarray(point, dtype=float), tuple(dropped), float(offset))


def _program(robot: RobotModel, link: str, point: np.ndarray,
             limits: dict[str, tuple[float, float]], slack: bool) -> tuple:
    """Build the chain to ``link`` and its point == target (+ slack e, when asked).

    The target rows are tagged with constant 0; ``IkSolver`` writes the target in.
    """
    program = BilinearProgram()
    robot_vars = add_robot_kinematics(program, robot, limits, links=[link])
    reach = robot_vars.point(link, point)
    distance = None
    if slack:
        error = program.new_variables(3, "ik.error")
        (distance,) = program.new_variables(1, "ik.distance")
        program.add_lorentz_cone_constraint([distance, *error])
        reach = reach - error
    program.add_equality_constraint(reach, tag=_TARGET_TAG)
    return program, robot_vars, np.array([e.constant for e in reach]), distance


class IkSolver:
    """The IK relaxations of one robot, link and link point, built once, solved often."""

    def __init__(self, robot: RobotModel, link: str | None = None,
                 point: ArrayLike | None = None,
                 limits: dict[str, tuple[float, float]] | None = None,
                 options: IkOptions | None = None) -> None:
        self.robot = robot
        self.limits = robot.joint_limits() if limits is None else limits
        self.link, self.point, self.point_kind = resolve_link(robot, link, point)
        self.options = options or IkOptions()
        self.chain = moving_chain(robot, self.link, self.point, self.limits)
        program, self.robot_vars, self._reach_constant, _ = _program(
            robot, self.chain.link, self.chain.point, self.limits, slack=False)
        self.relaxation = SemidefiniteRelaxation(program)
        program, _, self._slack_constant, distance = _program(
            robot, self.chain.link, self.chain.point, self.limits, slack=True)
        self.distance_relaxation = SemidefiniteRelaxation(program)
        self._distance_cost, _ = self.distance_relaxation.lift(distance)
        self.check = PostureCheck(robot, self.limits, self.options.position_tolerance)
        self.point_chain = PointChain(robot, self.link, self.point, self.limits)
        self.reach = ReachBound.of(robot, self.link, self.point, self.limits)
        self._trace = self.relaxation.trace_cost()
        self._rest = {name: rest_value(*bounds) for name, bounds in self.limits.items()}

    def solve(self, target: ArrayLike,
              should_stop: Callable[[], bool] | None = None) -> IkResult:
        """Solve IK for one base-frame target; return an ``IkResult``."""
        start = time.perf_counter()
        target = vector(target, 3, "ik.target")
        result = IkResult(Status.NOT_CONVERGED, self.link, self.point.tolist(), target.tolist())
        bound = self.reach.distance(target)
        if bound > PROOF_DISTANCE:
            result.status, result.distance_bound = Status.INFEASIBLE, bound
            result.method = IkMethod.REACH_BOUND
            result.message = (f"every posture is at least {bound:.3g} m from the target "
                              "(beyond the sum of the chain's link lengths)")
        else:
            self.relaxation.update_constants(_TARGET_TAG, self._reach_constant - target)
            polish = self.options.polish
            if not (polish and self.options.local_first
                    and self._polish([self._rest], target, result, IkMethod.REST_POLISH)) \
                    and not (polish and self._fast_path(target, result, should_stop)):
                self._sequential(target, result, should_stop)
        if self.point_kind == "link origin":
            result.message += (f" ({self.link} has no collision box: its point is the link "
                               "frame's origin)")
        result.seconds = time.perf_counter() - start
        return result

    def _fast_path(self, target: np.ndarray, result: IkResult,
                   should_stop: Callable[[], bool] | None) -> bool:
        """Loose first relaxation, then the joint-space polish; True once decided."""
        if should_stop is not None and should_stop():
            return False  # Algorithm 1 reports the cancel
        solution = self.relaxation.solve(self._trace, FIRST_TOLERANCE, should_stop)
        result.sdp_calls += 1
        result.solver_seconds += solution.solver_seconds
        if solution.status in (Status.INFEASIBLE, Status.FAILED):
            # The first SDP of every attempt: its certificate (re-checked) or the distance
            # relaxation decides, as in ``_sequential``. After a numerical failure an
            # unproved case still gets Algorithm 1 (the tight relaxation may solve).
            # A loose solve's unproved "infeasible" is only a hint: Algorithm 1 decides then.
            self._decide_relaxation(solution.infeasibility_certified, target, result)
            return result.status == Status.INFEASIBLE
        if solution.status != Status.FEASIBLE:
            return False
        rng = np.random.default_rng(self.options.seed)
        points = [self.relaxation.variables(solution.z),
                  *draw_program_points(self.relaxation, solution.z, POLISH_DRAWS, rng)]
        return self._polish((joint_positions(x, self.robot_vars) for x in points), target,
                            result, IkMethod.RELAXATION_POLISH)

    def _polish(self, starts: Iterable[dict[str, float]], target: np.ndarray,
                result: IkResult, method: IkMethod) -> bool:
        """Polish from each posture of ``starts`` in turn; True once yourdfpy confirms one."""
        names = self.point_chain.names
        tolerance = POLISH_FRACTION * self.options.position_tolerance
        for values in starts:
            polished = self.point_chain.polish(target, [values[name] for name in names],
                                               tolerance)
            if polished is not None:
                values = dict(values, **dict(zip(names, polished.tolist())))
                self._verify(values, target, result, method)
                return result.status == Status.CONVERGED
        return False

    def _sequential(self, target: np.ndarray, result: IkResult,
                    should_stop: Callable[[], bool] | None) -> None:
        """Algorithm 1 with restarts (the seed changes per attempt)."""
        for attempt in range(self.options.attempts):
            bmi = solve_bmi(self.relaxation, self.options.sequential(attempt),
                            should_stop=should_stop)
            result.sdp_calls += bmi.sdp_calls
            result.solver_seconds += bmi.solver_seconds
            if bmi.status == Status.CONVERGED:
                self._verify(joint_positions(bmi.x, self.robot_vars), target, result,
                             IkMethod.SEQUENTIAL_SDP)
            elif not bmi.rank_gaps and bmi.status in (Status.INFEASIBLE, Status.SOLVER_FAILED):
                # The first SDP is the same in every attempt: decide here.
                self._decide_relaxation(bmi.infeasibility_certified, target, result)
                break
            else:
                result.message = f"sequential SDP ended {bmi.status}"
            if result.status == Status.CONVERGED or bmi.status == Status.CANCELLED:
                break

    def _decide_relaxation(self, certified: bool, target: np.ndarray,
                           result: IkResult) -> None:
        if certified and self.chain.offset == 0.0:
            result.status, result.message = Status.INFEASIBLE, "the relaxation is infeasible"
            result.method = IkMethod.RELAXATION_CERTIFICATE
        else:
            # Also after a certificate when dropped joints could move the point a little.
            self._bound_distance(target, result)

    def _verify(self, values: dict[str, float], target: np.ndarray, result: IkResult,
                method: IkMethod) -> None:
        pose = self.check.poses(values, [self.link])[self.link]
        reached = pose[:3, :3] @ self.point + pose[:3, 3]
        failures = self.check.failures(values, points=[(self.link, self.point, target)])
        result.joint_positions = values
        result.reached_point = reached.tolist()
        result.position_error = float(np.linalg.norm(reached - target))
        if failures:
            result.message = "forward kinematics check failed: " + "; ".join(failures)
        else:
            result.status, result.method = Status.CONVERGED, method
            result.message = (f"yourdfpy forward kinematics reaches the target to "
                              f"{result.position_error:.1e} m")

    def _bound_distance(self, target: np.ndarray, result: IkResult) -> None:
        self.distance_relaxation.update_constants(_TARGET_TAG, self._slack_constant - target)
        solution = self.distance_relaxation.solve(self._distance_cost)
        result.sdp_calls += 1
        result.solver_seconds += solution.solver_seconds
        if solution.status != Status.FEASIBLE:
            result.message = f"the relaxation failed ({solution.solver_status})"
            return
        # A minimisation's primal value is not a lower bound; the dual one is, to the
        # solver's tolerances (1e-8). AlmostSolved meets only Clarabel's reduced ones: its
        # duality gap may be 5e-5 absolute plus 5e-5 relative, taken off the bound here.
        relaxed = min(float(self._distance_cost @ solution.z), solution.dual_objective)
        if solution.solver_status != "Solved":
            relaxed -= _REDUCED_GAP * (1.0 + abs(relaxed))
        # The dropped joints reach up to 2 * offset beyond the reduced robot.
        bound = relaxed - 2.0 * self.chain.offset
        if bound > PROOF_DISTANCE:
            result.status, result.distance_bound = Status.INFEASIBLE, bound
            result.method = IkMethod.DISTANCE_RELAXATION
            result.message = f"every posture is at least {bound:.3g} m from the target"
        else:
            result.message = f"the relaxation comes within {max(bound, 0.0):.1e} m of the target"


def solve_ik(problem: IkProblem, should_stop: Callable[[], bool] | None = None) -> IkResult:
    """Load the robot of an ``IkProblem``, build its ``IkSolver`` and solve the target.

    ``seconds`` of the result includes loading and building.
    """
    start = time.perf_counter()
    target = vector(problem.target, 3, "ik.target")
    result = problem.build().solve(target, should_stop)
    result.seconds = time.perf_counter() - start
    return result
