"""A link point as a plain function of the joints that move it: IK's polish and reach bound.

The SDP relaxation of IK (Section 3.2) lives in maximal coordinates; its point, once read
as joint values (``joint_positions``), is a posture close to the target when the
relaxation is close to rank one. On the chart of joint values every kinematic row of eq.
18-19 (unit quaternions, chain closure, half-angles on their circle) holds by
construction, so only the three target rows are left to polish: a bounded
Levenberg-Marquardt iteration on 3 equations in a handful of angles, microseconds per
step where a Gauss-Newton QP over the maximal coordinates (``bmi.polish``) takes a
millisecond. Whatever it returns is still judged by yourdfpy (``PostureCheck``).

``ReachBound`` is the cheap proof of unreachability: by the triangle inequality, no
posture puts the point farther than the sum of the chain's link lengths from the circle
that the first moving joint sweeps the next joint frame along.
"""

import math
from dataclasses import dataclass

import numpy as np

from .quaternion import rotation_matrix

# Levenberg-Marquardt damping of |d|^2 (rad^2) against |error|^2 (m^2): start, floor, and
# where a step that still does not lower the error means a local minimum (or a limit).
_INITIAL_DAMPING = 1e-4
_MIN_DAMPING = 1e-12
_MAX_DAMPING = 1e2
# A step that lowers the error by less than this fraction makes no headway.
_STALL = 0.01
_IDENTITY = np.eye(3)


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _chain(robot, link):
    parent = {joint.child: joint for joint in robot.joints}
    joints = []
    while link != robot.base_link:
        joints.append(parent[link])
        link = parent[link].parent
    return joints[::-1]


class PointChain:
    """Base-frame position of ``point`` (in ``link``'s frame) and its joint Jacobian.

    ``names`` are the independent joints that move the point, in chain order (a mimic
    joint contributes through its leader); ``lower``/``upper`` their limits (+-inf for a
    continuous joint) from ``limits``, as ``robot.joint_limits`` returns them.
    """

    def __init__(self, robot, link, point, limits):
        self.names = []
        # Fixed joints fold into the next moving joint's origin (or into the point).
        origin = np.eye(4)
        self._steps = []  # (origin xyz, origin rotation R_o, R_o axis, R_o K, R_o K^2, kind)
        variables, multipliers, offsets = [], [], []
        for joint in _chain(robot, link):
            local = np.eye(4)
            local[:3, :3] = rotation_matrix(joint.origin_quat).astype(float)
            local[:3, 3] = joint.origin_xyz
            origin = origin @ local
            if joint.type == "fixed":
                continue
            leader = joint.mimic or joint.name
            if leader not in self.names:
                self.names.append(leader)
            variables.append(self.names.index(leader))
            multipliers.append(joint.multiplier)
            offsets.append(joint.offset)
            rotation, skew = origin[:3, :3].copy(), _skew(joint.axis)
            self._steps.append((origin[:3, 3].copy(), rotation, rotation @ joint.axis,
                                rotation @ skew, rotation @ skew @ skew,
                                joint.type == "prismatic"))
            origin = np.eye(4)
        self._slides = np.array([step[5] for step in self._steps], dtype=bool)
        self._point = origin[:3, :3] @ np.asarray(point, dtype=float) + origin[:3, 3]
        self._variables = np.array(variables, dtype=int)
        self._multipliers, self._offsets = np.array(multipliers), np.array(offsets)
        # Jacobian columns of the joints -> of the independent variables (mimics add in).
        self._gather = np.zeros((len(variables), len(self.names)))
        self._gather[np.arange(len(variables)), self._variables] = self._multipliers
        bounds = [limits[name] for name in self.names]
        self.lower = np.array([-np.inf if lo is None else lo for lo, _ in bounds])
        self.upper = np.array([np.inf if hi is None else hi for _, hi in bounds])

    def __call__(self, values):
        """Return (point in the base frame, 3 x len(names) Jacobian) at ``values``."""
        joint_values = self._multipliers * np.asarray(values)[self._variables] + self._offsets
        rotation, position = _IDENTITY, np.zeros(3)
        axes, pivots = [], []
        for (xyz, origin, axis, skew, skew2, prismatic), value in zip(self._steps,
                                                                      joint_values):
            position = position + rotation @ xyz
            axes.append(rotation @ axis)
            pivots.append(position)
            if prismatic:
                position = position + value * axes[-1]
                rotation = rotation @ origin
            else:  # Rodrigues: the origin's rotation, then ``value`` about the axis
                rotation = rotation @ (origin + math.sin(value) * skew
                                       + (1.0 - math.cos(value)) * skew2)
        point = position + rotation @ self._point
        axes, arms = np.array(axes), point - np.array(pivots)
        # a x (point - pivot) for turning joints (np.cross costs 30 us a call), a for slides.
        columns = axes[:, [1, 2, 0]] * arms[:, [2, 0, 1]] - axes[:, [2, 0, 1]] * arms[:, [1, 2, 0]]
        columns[self._slides] = axes[self._slides]
        return point, columns.T @ self._gather

    def polish(self, target, start, tolerance, max_steps=30):
        """Return joint values (over ``names``) within ``tolerance`` of ``target``, or None.

        Bounded Levenberg-Marquardt from ``start`` (values over ``names``, clipped into
        the limits): a joint at a limit that the gradient pushes outwards is held there
        for the step. A step that lowers the error is taken and the damping drops tenfold;
        one that does not is retried with ten times the damping, up to _MAX_DAMPING. Two
        steps in a row that gain less than _STALL of the error end it (a local minimum).
        """
        target = np.asarray(target, dtype=float)
        x = np.clip(np.asarray(start, dtype=float), self.lower, self.upper)
        point, jacobian = self(x)
        error = point - target
        norm = np.linalg.norm(error)
        damping, stalls = _INITIAL_DAMPING, 0
        for _ in range(max_steps):
            if norm <= tolerance:
                return x
            gradient = jacobian.T @ error
            free = ~(((x <= self.lower) & (gradient > 0)) | ((x >= self.upper) & (gradient < 0)))
            J = jacobian[:, free]
            step = np.zeros_like(x)
            step[free] = -J.T @ np.linalg.solve(J @ J.T + damping * _IDENTITY, error)
            trial = np.clip(x + step, self.lower, self.upper)
            trial_point, trial_jacobian = self(trial)
            trial_error = trial_point - target
            trial_norm = np.linalg.norm(trial_error)
            if trial_norm < norm:
                # Two steps in a row that gain less than _STALL: a local minimum (or a
                # limit) away from the target, where more steps would only crawl.
                stalls = stalls + 1 if trial_norm > (1.0 - _STALL) * norm else 0
                x, jacobian, error, norm = trial, trial_jacobian, trial_error, trial_norm
                damping = max(damping / 10.0, _MIN_DAMPING)
                if stalls == 2:
                    break
            elif damping < _MAX_DAMPING:
                damping *= 10.0
            else:
                break
        return x if norm <= tolerance else None


@dataclass(frozen=True)
class ReachBound:
    """Every posture puts the point within ``length`` of one circle (or one point).

    The first moving joint J of the chain turns the next frame's origin (or the point,
    when J moves the link itself) about J's axis: a circle of ``radius`` about
    ``centre`` in the plane normal to ``axis``, whatever J's limits. Every later step of
    the chain is a fixed translation, a turn or a bounded slide, so by the triangle
    inequality the point stays within ``length``, the sum of their lengths, of that
    circle. A prismatic J, or none, leaves a point (``radius`` 0) instead.
    """

    centre: np.ndarray
    axis: np.ndarray
    radius: float
    length: float

    @classmethod
    def of(cls, robot, link, point, limits):
        rotation, position = np.eye(3), np.zeros(3)
        steps = list(_chain(robot, link))
        while steps and steps[0].type == "fixed":
            joint = steps.pop(0)
            position = position + rotation @ joint.origin_xyz
            rotation = rotation @ rotation_matrix(joint.origin_quat).astype(float)
        lengths = [np.linalg.norm(j.origin_xyz) for j in steps[1:]]
        lengths.append(np.linalg.norm(point))
        lengths += [max(abs(limits[j.mimic or j.name][0] * j.multiplier + j.offset),
                        abs(limits[j.mimic or j.name][1] * j.multiplier + j.offset))
                    for j in steps if j.type == "prismatic"]
        axis = np.array([0.0, 0.0, 1.0])
        if steps:
            first = steps[0]
            position = position + rotation @ first.origin_xyz
            rotation = rotation @ rotation_matrix(first.origin_quat).astype(float)
            if first.type != "prismatic":
                # The circle's start: the next origin (or the point) at J's value 0.
                swept = steps[1].origin_xyz if len(steps) > 1 else np.asarray(point)
                lengths.pop(0)
                axis = rotation @ first.axis
                arm = rotation @ np.asarray(swept, dtype=float)
                along = arm @ axis
                return cls(position + along * axis, axis,
                           float(np.linalg.norm(arm - along * axis)), float(sum(lengths)))
        return cls(position, axis, 0.0, float(sum(lengths)))

    def distance(self, target):
        """Return a lower bound on |point - target| over every posture (<= 0: none)."""
        offset = np.asarray(target, dtype=float) - self.centre
        along = offset @ self.axis
        across = np.linalg.norm(offset - along * self.axis)
        return float(np.hypot(along, across - self.radius) - self.length)
