"""The one map between an object's world pose and the unit-size frame the BMIs are posed in.

Unit coordinates are u = (x - center) / size for a local point x: the object's own centre
(``shape.center``) goes to the origin and its bounding sphere to the unit sphere, wherever
its local origin is. Force closure is invariant under this (G changes by an invertible
linear map of wrench space) while SDP conditioning is not: an object 1 m from its local
origin posed about that origin gives torque arms of ~1 m against a ~0.1 m grasp.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .quality import skew


@dataclass(frozen=True)
class Contacts:
    """A grasp's contacts in one frame: (n, 3) points and normals, and what else is known.

    ``forces`` (n, 3), ``edges`` (one (n_e, 3) array per contact, linearized cones) and
    ``torsions`` (n,) (soft contacts: torque about each normal) may be None.
    """

    points: np.ndarray
    normals: np.ndarray
    forces: np.ndarray | None = None
    edges: list | None = None
    torsions: np.ndarray | None = None


class UnitFrame:
    """Object ``shape`` placed by ``pose``, and its copy ``unit`` at the origin, of size 1."""

    def __init__(self, shape, pose):
        self.shape = shape
        self.pose = pose
        self.center = np.asarray(shape.center, dtype=float)
        self.size = float(shape.size)

    @cached_property
    def unit(self):
        """Return the shape moved to its centre, scaled to unit size (built once, on demand)."""
        return self.shape.translated(-self.center).scaled(1.0 / self.size)

    def to_unit(self, points_local):
        """Return the unit coordinates (x - center) / size of local points."""
        return (np.asarray(points_local, dtype=float) - self.center) / self.size

    def to_local(self, points_unit):
        """Return the local coordinates center + size u of unit points (or polynomials)."""
        return self.center + self.size * np.asarray(points_unit)

    def to_world(self, points_unit):
        """Return the world coordinates of unit points, (3,) or (n, 3)."""
        return self.pose.to_world(self.to_local(points_unit))

    def from_world(self, points_world):
        """Return the unit coordinates of world points."""
        return self.to_unit(self.pose.to_local(points_world))

    def world_expression(self, point_unit):
        """Return p + R (center + size u) for one point whose entries may be polynomials."""
        return self.pose.position + self.pose.rotation @ self.to_local(point_unit)

    def vector_to_world(self, vectors):
        """Rotate unit-frame vectors (normals, forces, cone edges) into the world."""
        return self.pose.vector_to_world(vectors)

    def vector_to_local(self, vectors_world):
        """Rotate world vectors into the unit (= local) frame's axes."""
        return self.pose.vector_to_local(vectors_world)

    def contacts_to_world(self, contacts):
        """Return unit-frame ``Contacts`` in the world: the inverse of ``contacts_to_unit``.

        Points are placed, vectors rotated; a torsion of the unit-size object, times size,
        is the N m of the same forces on the real one.
        """
        rotate = self.vector_to_world
        return Contacts(self.to_world(contacts.points), rotate(contacts.normals),
                        _mapped(rotate, contacts.forces),
                        _mapped(lambda edges: [rotate(e) for e in edges], contacts.edges),
                        _mapped(lambda torsions: np.asarray(torsions) * self.size,
                                contacts.torsions))

    def contacts_to_unit(self, contacts):
        """Return world ``Contacts`` in the unit frame: the inverse of ``contacts_to_world``."""
        rotate = self.vector_to_local
        return Contacts(self.from_world(contacts.points), rotate(contacts.normals),
                        _mapped(rotate, contacts.forces),
                        _mapped(lambda edges: [rotate(e) for e in edges], contacts.edges),
                        _mapped(lambda torsions: np.asarray(torsions) / self.size,
                                contacts.torsions))

    def wrench_map(self):
        """Return M with w_world = M w_unit, world torques about ``pose.position``.

        A unit-frame wrench is (f, u x f) with torques about the centre in units of
        ``size``; in the world f' = R f and tau' = R (size (u x f) + center x f).
        """
        rotation = np.kron(np.eye(2), self.pose.rotation)
        local = np.block([[np.eye(3), np.zeros((3, 3))],
                          [skew(self.center), self.size * np.eye(3)]])
        return rotation @ local


def _mapped(function, value):
    """Return function(value), or None for a quantity the contacts do not have."""
    return None if value is None else function(value)
