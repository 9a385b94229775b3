"""Moves of one contact onto another facet of a polyhedron (Algorithms 2 and 3).

The trust-region steps of the alternation keep every contact on its facet: linearised,
|c| = 1 pins the cone axis to the facet's normal. Algorithm 1 on the BMI of Algorithm 3
could move contacts across facets, but above the best grasp of the current facets it
does not converge (rank gaps of 15-18 after 15 SDPs on the diamond of Fig. 18-20). So
when the search stalls, each contact is tried on every other facet (``moved_grasps``).
The FACET_TRIALS moves of highest exact Q1 are each climbed by trust-region steps, and the
best climb is kept if its certified bound beats the current one.

Those moves alone are greedy: which facets they reach depends on the start (on the
diamond of Fig. 18-20 the alternation ended at 67-98% of the best grasp from four
starts). So the moves are also made from RESTARTS grasps that plan() finds with other
seeds (``Search.restart_grasps``), whatever the start, and those grasps compete too:
every start then competes with the same diverse candidates (on the diamond, 98% of the
best grasp from five starts), and the best certified climb is kept.
"""

import dataclasses
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:  # names used in annotations only
    from ..grasp.geometry import Polyhedron
    from ..grasp.surface_facets import FacetedSurface
    from .optimization import Evaluation, Grasp, Search


FACET_TRIALS = 3


def move_to_another_facet(search: "Search", current: "Evaluation",
                          climb: Callable[["Evaluation"], "Evaluation"]
                          ) -> "Evaluation | None":
    """Return the best certified grasp reached by moving a contact of ``current``, or None.

    None also when no move beats ``current``. ``climb(evaluation)`` runs trust-region
    steps from a certified grasp and returns the certified grasp it ends at. Only for
    polyhedra without a robot: a hand's posture cannot jump with its contact.
    """
    if not search.faceted:
        return None
    shape = search.shape
    # The moves of the current grasp and of the restarts, and the restarts, compete by
    # exact Q1; only the best are climbed.
    restarts = search.restart_grasps()
    moves = sorted([moved for grasp in [current.grasp] + restarts
                    for moved in moved_grasps(shape, grasp)] + restarts,
                   key=search.exact_q1, reverse=True)
    best = current
    for grasp in moves[:FACET_TRIALS]:
        start = search.evaluate(grasp)
        if search.cancelled:
            return None
        if start is None:
            continue
        reached = climb(start)
        if reached.radius > best.radius:
            best = reached
        if search.cancelled:
            break
    return None if best is current else best


def moved_grasps(shape: "Polyhedron | FacetedSurface", grasp: "Grasp") -> Iterator["Grasp"]:
    """Yield the grasp with one contact moved onto another facet (nearest point, centre).

    The pyramid turns with the normal. (Also trying each corner of the admissible polygon
    and a second spin ranked the moves no better on four starts of the diamond.)
    """
    normals = np.array([facet.normal for facet in shape.facets])
    for i, normal in enumerate(grasp.normals):
        own = int(np.argmax(normals @ normal))
        for j, facet in enumerate(shape.facets):
            if j == own:
                continue
            turn = Rotation.align_vectors([facet.normal], [normal])[0]
            for place in (shape.nearest_on_facet(j, grasp.points[i]), facet.centroid):
                points, moved_normals, edges = (np.array(grasp.points), np.array(grasp.normals),
                                                np.array(grasp.edges))
                points[i] = place
                moved_normals[i] = facet.normal
                edges[i] = turn.apply(grasp.edges[i])
                yield dataclasses.replace(grasp, points=points, normals=moved_normals,
                                          edges=edges)
