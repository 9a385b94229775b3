"""A search over facet assignments for Algorithms 2 and 3 on faceted objects.

The trust-region steps of the alternation keep every contact on its facet: linearised,
|c| = 1 pins the cone axis to the facet's normal. Algorithm 1 on the BMI of Algorithm 3
could move contacts across facets, but above the best grasp of the current facets it
does not converge (rank gaps of 15-18 after 15 SDPs on the diamond of Fig. 18-20). Moving
one contact at a time from the start (greedy moves, our earlier search) ended where the
start led: 67-98% of the diamond's best grasp from four starts. So the facets are chosen
here without the start and without SDPs, over every assignment of the contacts to
facets (multisets: two contacts may share a facet):

1. A bound. A contact anywhere on facet k's admissible polygon P_k, with any spin of its
   pyramid, has its wrenches [e; x x e] in W_k = {[e; x x e] : x in P_k, e on the circle
   of unit edges at atan(mu) from n_k}. Every grasp on the assignment T has its wrench
   hull in conv(U_{k in T} W_k), so for every direction a, Q1 <= max_{k in T} h_k(a) /
   |a|, h_k the support function of W_k (the ball's support is r |a|, |a|^2 = a'Q^-1 a).
   h_k(a) = max over P_k's corners x of cos(t) n.v + sin(t) |v - (n.v) n| with v = a_f +
   a_tau x x (the inner maximum over the circle, convex in x, so a corner attains it).
   The minimum over DIRECTIONS fixed random directions is ``upper_bounds``: sound
   however few directions (and <= 0: no force closure), loose by design (0.29-0.34 for
   the diamond's best assignments, whose best grasp has 0.149).
2. A branch and bound (``ranked``). Enumerating the assignments is impossible on meshes
   (the torus of config/torus.yaml: 64 facets, 4 contacts, 766480 multisets), so the
   facets form a tree of groups (facets facing and lying near each other), and a node -
   a group per contact - is bounded by the supports of its groups, each the largest of
   its facets': the support of the union of their W_k, which holds every wrench of a
   contact anywhere on any of those facets. So a node's bound is at least that of every
   assignment it holds, and nodes are split (best first) only while their bound is above
   what is asked for; the assignments come out in order of their bound, and only the
   bounds of the nodes split are computed (the torus: 7654 for its best 300).
3. A score. Assignments are taken in that order and scored by Nelder-Mead on the exact
   Q1 (qhull, the problem's weight) over the contacts' places on their polygons and the
   pyramids' spins, SHORT_POLISH evaluations from the centroids, until one's bound is not
   above the best score so far. That pruning is sound: the assignments not scored, and
   those in nodes never split, have bounds at most that one's, so no grasp on them has
   an exact Q1 above a grasp already scored. The scores themselves are local (Nelder-Mead
   from one start):
   an assignment scored below its best grasp can be missed, which is why the best
   LONG_CANDIDATES are searched further. On the diamond fewer evaluations (20) ranked
   its best assignments 73rd and lower; 40 ranked one 5th. At most MAX_ASSIGNMENTS are
   scored; the counts then give the highest bound left, above which no unscored grasp is.
4. The best LONG_CANDIDATES are searched further (LONG_POLISH evaluations); the best KEEP
   distinct ones are certified, climbed by the algorithm's trust-region steps and
   searched again from where the climb ended (``best_on_facets``). Nelder-Mead alone
   stops at local optima (0.131 on the diamond's best triple); the climb leaves them
   (0.146) and the second search gains the last 1-2% (0.148 of 0.149).

Nothing here depends on the start grasp: from any start the same assignments are scored
and kept, and the result is theirs whenever it beats the start.
"""

import contextlib
import dataclasses
import heapq
import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from math import comb
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from ..grasp.quality import weight_root

if TYPE_CHECKING:  # names used in annotations only
    from ..grasp.geometry import Polyhedron
    from ..grasp.surface_facets import FacetedSurface
    from .optimization import Evaluation, Grasp, Search

# Random directions of the bound (a seeded draw: the search is deterministic).
DIRECTIONS = 4000
# Nelder-Mead evaluations (one qhull of n n_e wrenches each, ~0.1 ms): the score of every
# assignment the bound leaves, and the polish of the best KEEP.
SHORT_POLISH, LONG_POLISH = 40, 1000
# The best LONG_CANDIDATES by score are polished further, the best KEEP of them climbed.
LONG_CANDIDATES, KEEP = 8, 3
# The diamond and the pebble stop by their bound after 1243-1277; the torus (4 contacts:
# one score ~50 ms) would score ~5500 and reaches its best (0.0223) within the first 300.
MAX_ASSIGNMENTS = 1500
# Polished Q1 values closer than this (relative) count as the same grasp (the mirror
# images of a symmetric object): KEEP distinct ones are handed on.
SAME_Q1 = 1e-3
# A point outside its polygon (radial coordinate > 1) is pulled back onto it, and Nelder-
# Mead pays this per unit beyond, so that it does not wander off.
OUTSIDE_PENALTY = 1.0


@dataclass
class Assignment:
    """Facets of the contacts, the bound on their Q1, and the best grasp found on them."""

    facets: tuple
    bound: float
    q1: float = -np.inf
    parameters: np.ndarray | None = None


class FacetSearch:
    """The search of the module docstring on a faceted shape, in its unit frame."""

    def __init__(self, shape: "Polyhedron | FacetedSurface", contacts: int,
                 base_edges: np.ndarray, weight: np.ndarray, mu: float):
        self.shape = shape
        self.contacts = contacts
        self.base = np.asarray(base_edges)
        self.root = weight_root(weight)
        self.weight_inverse = np.linalg.inv(weight)
        self.cos, self.sin = 1 / np.sqrt(1 + mu**2), mu / np.sqrt(1 + mu**2)
        facets = shape.facets
        # Each facet's frame: R takes +z to its normal; its polygon in the frame's xy.
        self.rotations = [Rotation.align_vectors([f.normal], [[0.0, 0.0, 1.0]])[0].as_matrix()
                          for f in facets]
        rotations = np.array(self.rotations)
        self.tangents = rotations[:, :, :2]
        # R Rz(s) e_0 = cos(s) R (x, y, 0) + sin(s) R (-y, x, 0) + R (0, 0, z) for e_0 = (x, y, z).
        x, y, z = self.base.T
        zero = np.zeros_like(x)
        parts = np.array([np.column_stack(p)
                          for p in ((x, y, zero), (-y, x, zero), (zero, zero, z))])
        self.spun = np.einsum("kij,pej->kpei", rotations, parts)
        self.centroids = np.array([f.centroid for f in facets])
        self.normals = np.array([f.normal for f in facets])
        # Each polygon in its frame's xy as outward . x <= reach (counter-clockwise).
        self.outward, self.reach = [], []
        for f, r in zip(facets, self.rotations):
            polygon = (f.shrunk_polygon - f.centroid) @ r[:, :2]
            sides = np.roll(polygon, -1, axis=0) - polygon
            outward = np.column_stack([sides[:, 1], -sides[:, 0]])
            self.outward.append(outward)
            self.reach.append(np.sum(outward * polygon, axis=1))
        self.supports = self._supports()

    # -- the bound -------------------------------------------------------------------

    def _supports(self) -> np.ndarray:
        """h_k(a) / |a| of every facet k over the DIRECTIONS directions, (facets, D)."""
        directions = np.random.default_rng(0).normal(size=(DIRECTIONS, 6))
        norms = np.sqrt(np.einsum("ij,jk,ik->i", directions, self.weight_inverse, directions))
        directions /= norms[:, None]
        rows = []
        for facet in self.shape.facets:
            support = np.full(DIRECTIONS, -np.inf)
            for corner in facet.shrunk_polygon:
                v = directions[:, :3] + np.cross(directions[:, 3:], corner)
                along = v @ facet.normal
                across = np.linalg.norm(v - np.outer(along, facet.normal), axis=1)
                support = np.maximum(support, self.cos * along + self.sin * across)
            rows.append(support)
        return np.array(rows)

    def upper_bounds(self, assignments: np.ndarray) -> np.ndarray:
        """Bound 1 of the module docstring for each row of facet indices."""
        bounds = np.empty(len(assignments))
        for start in range(0, len(assignments), 256):
            block = assignments[start:start + 256]
            bounds[start:start + 256] = np.max(self.supports[block], axis=1).min(axis=1)
        return bounds

    def _tree(self) -> tuple[list[tuple], np.ndarray, np.ndarray]:
        """(children, supports, sizes) of the groups: facets 0..F-1, then the merged ones.

        A binary tree by Ward linkage of the facets' normals and centroids (the unit frame:
        both of size ~1), so a group is facets facing and lying near each other; its
        support is the largest of its facets' (the support of the union of their W_k).
        """
        from scipy.cluster.hierarchy import linkage

        count = len(self.shape.facets)
        children, supports = [()] * count, list(self.supports)
        sizes = [1] * count
        if count > 1:
            merges = linkage(np.hstack([self.normals, self.centroids]), "ward")
            for first, second in merges[:, :2].astype(int):
                children.append((int(first), int(second)))
                supports.append(np.maximum(supports[first], supports[second]))
                sizes.append(sizes[first] + sizes[second])
        return children, np.array(supports), np.array(sizes)

    def ranked(self, counts: dict | None = None) -> Iterator[Assignment]:
        """Yield the assignments of positive bound, highest bound first (branch and bound).

        A node is a multiset of groups (``_tree``), one per contact; it stands for every
        assignment with each contact's facet in its group, and its bound (that of the
        groups' supports, as ``upper_bounds``) is at least each of theirs: a contact on
        any facet of a group has its wrenches in the union of the group's W_k. A node is
        split at its largest group g (m contacts on it) into the multisets of m of g's
        children: these partition its assignments, each has exactly m contacts under g.
        Nodes come off the heap highest bound first (at equal bound, nodes before
        assignments, assignments in facet order), so an assignment is yielded only when
        no node left holds one of higher bound: the order of ``upper_bounds`` over all
        of them, computing only the bounds of the nodes split. ``counts`` (if given)
        gets "bounds computed" and, when the caller stops, "highest bound left".
        """
        children, supports, sizes = self._tree()
        root = (len(children) - 1,) * self.contacts
        heap = [(-float(supports[root[0]].min()), int(len(children) == 1), root)]
        computed = 1
        try:
            while heap and heap[0][0] < 0:
                negative, leaf, groups = heapq.heappop(heap)
                if leaf:
                    yield Assignment(groups, -negative)
                    continue
                split = max(groups, key=lambda g: (sizes[g], g))
                rest = tuple(g for g in groups if g != split)
                nodes = [tuple(sorted(rest + part)) for part in
                         itertools.combinations_with_replacement(children[split],
                                                                 len(groups) - len(rest))]
                bounds = np.max(supports[np.array(nodes)], axis=1).min(axis=1)
                computed += len(nodes)
                for node, bound in zip(nodes, bounds):
                    if bound > 0:
                        heapq.heappush(heap, (-float(bound), int(max(sizes[list(node)]) == 1),
                                              node))
        finally:
            if counts is not None:
                counts["bounds computed"] = computed
                counts["highest bound left"] = max(0.0, -heap[0][0]) if heap else 0.0

    # -- grasps on an assignment -------------------------------------------------------

    def grasp_parts(self, facets: tuple, parameters: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(points, normals, edges, distance outside) of parameters (u, v, spin) per contact.

        (u, v) is the place in the polygon's plane about its centroid, pulled back radially
        onto the polygon when outside it; the edges are R_k Rz(spin) e_0.
        """
        facets = list(facets)
        parameters = parameters.reshape(-1, 3)
        places = parameters[:, :2].copy()
        for i, k in enumerate(facets):
            ratio = np.max(self.outward[k] @ places[i] / self.reach[k])
            if ratio > 1:
                places[i] /= ratio
        outside = float(np.sum(np.abs(parameters[:, :2])) - np.sum(np.abs(places)))
        points = self.centroids[facets] + np.einsum("nij,nj->ni", self.tangents[facets],
                                                    places)
        cos, sin = np.cos(parameters[:, 2]), np.sin(parameters[:, 2])
        edges = (cos[:, None, None] * self.spun[facets, 0] + sin[:, None, None]
                 * self.spun[facets, 1] + self.spun[facets, 2])
        return points, self.normals[facets], edges, outside

    def q1(self, facets: tuple, parameters: np.ndarray) -> float:
        """Exact Q1 (signed: negative outside) of the grasp, minus the outside penalty."""
        points, _, edges, outside = self.grasp_parts(facets, parameters)
        wrenches = np.concatenate([edges, np.cross(points[:, None, :], edges)], axis=2)
        wrenches = wrenches.reshape(-1, 6) @ self.root
        try:
            # Without qhull's pre-merging (Q0) a hull costs 0.15 ms, not 0.4: over 40000
            # Nelder-Mead points of the diamond the offsets agreed to 1e-15, and where Q0
            # fails (0.2% of them, beyond the 1.8% flat for both) the default decides.
            hull = ConvexHull(wrenches, qhull_options="Q0")
        except QhullError:
            try:
                hull = ConvexHull(wrenches)
            except QhullError:  # flat: no contact torque spans the 6th direction
                return -1.0 - OUTSIDE_PENALTY * outside
        return float(np.min(-hull.equations[:, -1])) - OUTSIDE_PENALTY * outside

    def polish(self, assignment: Assignment, evaluations: int) -> None:
        """Nelder-Mead on the exact Q1 over the assignment's parameters, from its best.

        From the centroids the first time; spins start at a quarter of the pyramid's
        symmetry apart so that the simplex does not start in a symmetric plane.
        """
        start = assignment.parameters
        if start is None:
            spins = np.pi / len(self.base) * np.arange(self.contacts) / self.contacts
            start = np.column_stack([np.zeros((self.contacts, 2)), spins]).ravel()
        scale = np.tile([0.3, 0.3, 0.5], self.contacts)
        simplex = np.vstack([start, start + np.diag(scale)])
        found = minimize(lambda z: -self.q1(assignment.facets, z), start, method="Nelder-Mead",
                         options={"maxfev": evaluations, "initial_simplex": simplex,
                                  "xatol": 1e-6, "fatol": 1e-9})
        if -found.fun > assignment.q1:
            assignment.q1, assignment.parameters = float(-found.fun), found.x

    def best(self, should_stop: Callable[[], bool]) -> tuple[list[Assignment], dict]:
        """Return up to KEEP polished assignments (best first) and the search's counts.

        Assignments come from ``ranked``, highest bound first; the search ends at the first
        whose bound is not above the best score (none left could beat it), after
        MAX_ASSIGNMENTS scored, or on ``should_stop``. "highest bound left" is then a bound
        on the exact Q1 of every grasp on an unscored assignment.
        """
        counts = {"assignments": comb(len(self.shape.facets) + self.contacts - 1,
                                      self.contacts)}
        incumbent, scored, left = 0.0, [], 0.0
        with contextlib.closing(self.ranked(counts)) as ranked:
            for assignment in ranked:
                if should_stop() or assignment.bound <= incumbent \
                        or len(scored) == MAX_ASSIGNMENTS:
                    left = assignment.bound  # taken off the heap, not scored
                    break
                self.polish(assignment, SHORT_POLISH)
                scored.append(assignment)
                incumbent = max(incumbent, assignment.q1)
        scored.sort(key=lambda a: -a.q1)
        for assignment in scored[:LONG_CANDIDATES]:
            if should_stop():
                break
            self.polish(assignment, LONG_POLISH)
        kept = []
        for assignment in sorted(scored[:LONG_CANDIDATES], key=lambda a: -a.q1):
            if len(kept) < KEEP and assignment.q1 > 0 and all(
                    abs(assignment.q1 - other.q1) > SAME_Q1 * other.q1 for other in kept):
                kept.append(assignment)
        counts["scored"] = len(scored)
        counts["highest bound left"] = max(counts["highest bound left"], left)
        return kept, counts

    def grasp(self, assignment: Assignment, like: "Grasp") -> "Grasp":
        """Return the assignment's best grasp, as ``like`` (a faceted object's: no robot)."""
        points, normals, edges, _ = self.grasp_parts(assignment.facets, assignment.parameters)
        points, normals = self.shape.project(points)  # onto the region to the last bit
        return dataclasses.replace(like, points=points, normals=normals, edges=edges)

    def parameters_of(self, facets: tuple, grasp: "Grasp") -> np.ndarray:
        """Return the (u, v, spin) of a grasp on ``facets``: ``grasp_parts``'s parameters."""
        rows = []
        for k, point, edges in zip(facets, grasp.points, grasp.edges):
            u, v = self.tangents[k].T @ (point - self.centroids[k])
            first = self.rotations[k].T @ edges[0]
            rows.append([u, v, np.arctan2(first[1], first[0])])
        return np.array(rows).ravel()


def best_on_facets(search: "Search", climb: Callable[["Evaluation"], "Evaluation"]
                   ) -> "Evaluation | None":
    """Return the best certified grasp (by exact Q1) of the facet search, or None.

    None when none is certified (or cancelled). Each kept
    assignment's grasp is certified (``search.evaluate``), climbed by the algorithm's
    trust-region steps (``climb``: they raise the certified bound and leave the
    Nelder-Mead optimum, 0.131 -> 0.146 on the diamond) and polished again from the
    climb's end (0.146 -> 0.148): the SOS optimum of a facet triple lies ~1-2% below its
    exact optimum, where the certificate is looser. Also records the search's counts
    (``search.facet_counts``).
    """
    problem = search.problem
    finder = FacetSearch(search.shape, problem.contacts, search.base, search.weight,
                         problem.friction_coefficient)
    kept, search.facet_counts = finder.best(search.stop_requested)
    like = search.current.grasp
    best = None
    for assignment in kept:
        start = search.evaluate(finder.grasp(assignment, like))
        if start is None:
            continue
        climbed = climb(start)
        if search.cancelled:
            break
        assignment.q1 = -np.inf  # polish from the climb's end, whatever it gives
        assignment.parameters = finder.parameters_of(assignment.facets, climbed.grasp)
        finder.polish(assignment, LONG_POLISH)
        polished = search.evaluate(finder.grasp(assignment, like))
        for evaluation in (start, climbed, polished):
            if evaluation is not None and (best is None or evaluation.q1 > best.q1):
                best = evaluation
    return best
