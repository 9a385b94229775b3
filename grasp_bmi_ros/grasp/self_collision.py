"""Self-collision: which pairs of the robot's own links are checked, and how they are kept apart.

Checked: every pair of collision elements of two links that are neither adjacent (one
the other's parent by a joint, of any type, or through links without collision
elements), nor allowed by the problem
(``robot.allowed_collisions``), nor overlapping in the robot's zero posture (every joint
0, yourdfpy's default). The last rule is MoveIt setup assistant's "default in
collision": such links touch by design (a finger's base inside the palm), so no posture
could keep them apart and checking them would reject every grasp. These pairs are
reported (``disabled``) with their reason. A checked pair passes when its exact (FCL)
distance is at least 0, less the posture check's tolerance; ``clearance`` applies to the
object and the obstacles only.

In the BMI a checked pair that overlapped is kept apart by a separating plane fixed in
the base frame, a . y = h, chosen at the posture that overlapped (``SelfSeparation``):
the support points of one element keep a . v >= h + r, the other's a . v <= h - r. Both
are rows quadratic in the maximal coordinates, like the obstacles' half-spaces, and
sufficient for the elements' separation. A side welded to the base is constant and gets
no rows; the plane then touches it.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

# A pair this close at the zero posture counts as in collision there (metres; the same
# tolerance as the distance check's).
DEFAULT_CONTACT_TOLERANCE = 1e-4


def placed(element, pose):
    """Return the collision ``Element`` as an FCL object at the 4x4 link ``pose``."""
    import fcl
    transform = pose @ element.origin
    return fcl.CollisionObject(element.fcl_geometry(),
                               fcl.Transform(transform[:3, :3], transform[:3, 3]))


def signed_distance(first, second):
    """Return the signed distance of two FCL objects (negative: penetration depth)."""
    import fcl
    request = fcl.DistanceRequest(enable_nearest_points=False, enable_signed_distance=True)
    return float(fcl.distance(first, second, request, fcl.DistanceResult()))


def allowed_pairs(value, links, field="robot.allowed_collisions"):
    """Validate ``[[link_a, link_b], ...]``: return a frozenset of sorted link-name pairs."""
    if not isinstance(value, (list, tuple)):
        raise InputError(field, f"must be a list of [link_a, link_b] pairs, got {value!r}")
    pairs = set()
    for k, pair in enumerate(value):
        where = f"{field}[{k}]"
        if not isinstance(pair, (list, tuple)) or len(pair) != 2 \
                or not all(isinstance(name, str) for name in pair):
            raise InputError(where, f"must be [link_a, link_b], got {pair!r}")
        for name in pair:
            if name not in links:
                raise InputError(where, f"unknown link {name!r}; links: {list(links)}")
        if pair[0] == pair[1]:
            raise InputError(where, f"names one link twice ({pair[0]!r})")
        pairs.add(tuple(sorted(pair)))
    return frozenset(pairs)


def _adjacent_links(robot):
    """Sorted parent-child link pairs, a link without collision elements passed over.

    Like MoveIt's setup assistant, a flange or tool frame between two links makes them
    no less neighbours; unlike it, only a link's ancestors are walked up, so two siblings
    under such a frame stay checked (stricter, never less sound).
    """
    parent = {joint.child: joint.parent for joint in robot.joints}
    pairs = set()
    for child, link in parent.items():
        pairs.add(tuple(sorted((child, link))))
        while link in parent and not robot.collisions.get(link):
            link = parent[link]
            pairs.add(tuple(sorted((child, link))))
    return pairs


def self_collision_pairs(robot, elements, allowed=frozenset()):
    """Return (checked element pairs (i, j), disabled link pairs [(a, b, reason)]).

    ``elements`` are the robot's collision ``Element``s; ``allowed`` holds sorted link
    pairs (``allowed_pairs``). Reasons: "adjacent", "allowed", "default in collision".
    """
    adjacent = _adjacent_links(robot)
    poses = robot.forward_kinematics()
    objects = [placed(element, poses[element.link]) for element in elements]
    candidates, disabled = {}, {}
    for i, first in enumerate(elements):
        for j in range(i + 1, len(elements)):
            link_pair = tuple(sorted((first.link, elements[j].link)))
            if first.link == elements[j].link or link_pair in disabled:
                continue
            if link_pair in adjacent:
                disabled[link_pair] = "adjacent"
            elif link_pair in allowed:
                disabled[link_pair] = "allowed"
            elif signed_distance(objects[i], objects[j]) < DEFAULT_CONTACT_TOLERANCE:
                disabled[link_pair] = "default in collision"
            else:
                candidates.setdefault(link_pair, []).append((i, j))
    checked = [pair for link_pair, pairs in candidates.items() if link_pair not in disabled
               for pair in pairs]
    return sorted(checked), sorted((a, b, reason) for (a, b), reason in disabled.items())


def _sphere_directions(count):
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    k = np.arange(count) + 0.5
    polar, azimuth = np.arccos(1.0 - 2.0 * k / count), np.pi * (1.0 + 5.0**0.5) * k
    return np.column_stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar),
                            np.cos(polar)])


# Spread directions tried for a separating plane (here and for the obstacles).
SPREAD_DIRECTIONS = _sphere_directions(500)


def _world_support(element, pose):
    points, radius = element.support()
    return points @ pose[:3, :3].T + pose[:3, 3], radius


@dataclass(frozen=True, eq=False)
class SelfSeparation:
    """The plane a . y = h (base frame) between element ``first`` (a side) and ``second``.

    ``moving`` says which of the two have rows (an element welded to the base has none).
    """

    first: int
    second: int
    normal: np.ndarray
    offset: float
    moving: tuple  # (bool, bool)

    @classmethod
    def at(cls, elements, i, j, poses, static_links):
        """Choose the plane at the link ``poses`` where the pair overlapped.

        The direction, among the elements' frame axes, the cross products of those axes,
        the line between their centres and 500 spread ones, along which their support
        sets (conv(points) + r ball) overlap least: the least move that separates them.
        The plane lies midway between them along it, or touches a static one.
        """
        first, second = elements[i], elements[j]
        (p, r), (s, t) = _world_support(first, poses[first.link]), \
            _world_support(second, poses[second.link])
        axes = [(poses[e.link] @ e.origin)[:3, :3].T for e in (first, second)]
        crosses = np.cross(axes[0][:, None, :], axes[1][None, :, :]).reshape(-1, 3)
        centres = np.mean(p, axis=0) - np.mean(s, axis=0)
        candidates = np.vstack([axes[0], axes[1], crosses, centres[None], SPREAD_DIRECTIONS])
        norms = np.linalg.norm(candidates, axis=1)
        candidates = candidates[norms > 1e-9] / norms[norms > 1e-9, None]
        candidates = np.vstack([candidates, -candidates])
        low = np.min(p @ candidates.T, axis=0) - r  # first's least along a
        high = np.max(s @ candidates.T, axis=0) + t  # second's most along a
        best = int(np.argmax(low - high))
        moving = (first.link not in static_links, second.link not in static_links)
        if not moving[0]:
            offset = low[best]
        elif not moving[1]:
            offset = high[best]
        else:
            offset = (low[best] + high[best]) / 2.0
        return cls(i, j, candidates[best], float(offset), moving)

    def rows(self, elements, robot_vars):
        """Rows >= 0: first's support points on the normal's side, second's on the other."""
        from ..bmi import dot
        rows = []
        for index, sign, moving in ((self.first, 1.0, self.moving[0]),
                                    (self.second, -1.0, self.moving[1])):
            if not moving:
                continue
            element = elements[index]
            points, radius = element.support()
            rows += [sign * (dot(self.normal, robot_vars.point(element.link, v)) - self.offset)
                     - radius for v in points]
        return rows
