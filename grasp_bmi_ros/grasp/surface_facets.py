"""Contact regions on a measured surface (mesh or point cloud): admissible facets of a polytope.

Eq. 15-17 grasp a convex polytope Q = conv(``vertices``): eq. 16 makes c.y + d = 0 a
supporting plane of Q at x, and eq. 17 keeps x in P_s = conv(shrunk admissible polygons).
Here only some facets of Q carry the real surface; each of those holds one ADMISSIBLE convex
polygon, the part of the facet the surface covers (``covered_polygon``), and the others
(hull facets spanning holes and concavities) hold none. This stays sound: a polygon shrunk
about its own centroid lies strictly inside its facet, so strictly inside every other facet's
half-space; P_s therefore meets the plane of a facet F only in F's own shrunk polygon (and
not at all if F is not admissible). Eq. 16 puts x on the boundary of Q, so on some facet's
plane, so in that facet's shrunk admissible polygon: on the real surface.
"""

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .geometry import (Facet, _hull_planes, _ordered_polygon,
                       _plane_basis, _points, _polygon_centroid, _positive, _read_only,
                       _FacetRegion, _scale_factor, vector)

# A convex polygon counts as covered when at most this fraction of its area is uncovered:
# the pieces it is tested against (triangles, grid cells) meet exactly, up to round-off.
UNCOVERED_FRACTION = 1e-7
# Growing a covered polygon tries at most this many pieces (the largest), so a finely
# tessellated facet costs no more than a coarse one; all of them count as cover.
MAX_PIECES = 48
# An admissible polygon smaller than this fraction of size^2 is not worth a facet.
MIN_AREA = 1e-6
# Admissible facets kept per object: eq. 16-17 cost rows per vertex and facet, and 64 facets
# spread over the directions leave force closure plenty of choice.
MAX_CONTACT_FACETS = 64


@dataclass(frozen=True, eq=False)
class FacetedSurface(_FacetRegion):
    """Admissible facets of the polytope conv(``vertices``) (see the module docstring).

    The Polyhedron interface eq. 15-17 and the facet search use: ``vertices`` (eq. 16),
    ``facets`` (admissible only; ``polygon`` is the covered convex part of the facet),
    ``halfspaces`` of Q, ``shrunk_halfspaces`` of P_s (eq. 17), ``facet_shrink``;
    ``center`` and ``size`` (the bounding-sphere radius of the real surface about it).
    ``incomplete`` is "" when the admissible polygons are every hull facet whole (a convex
    surface: then they are its facets shrunk by ``facet_shrink``, as a Polyhedron's), and
    otherwise says what they leave out: a certificate about them proves nothing for the
    rest of the surface.
    """

    vertices: np.ndarray
    facets: tuple
    halfspaces: tuple
    shrunk_halfspaces: tuple
    facet_shrink: float
    center: np.ndarray
    size: float
    incomplete: str

    def _mapped_fields(self, factor, offset):
        """Extra array fields of a subclass, scaled by factor then moved by offset."""
        return {}

    def _mapped(self, factor, offset):
        def move(points):
            return _read_only(np.asarray(points) * factor + offset)

        def planes(halfspaces):
            normals, offsets = halfspaces
            return (normals, _read_only(offsets * factor + normals @ offset))

        facets = tuple(Facet(f.normal, float(f.offset * factor + f.normal @ offset),
                             move(f.polygon), move(f.centroid), move(f.shrunk_polygon))
                       for f in self.facets)
        return dataclasses.replace(self, vertices=move(self.vertices), facets=facets,
                                   halfspaces=planes(self.halfspaces),
                                   shrunk_halfspaces=planes(self.shrunk_halfspaces),
                                   center=move(self.center), size=self.size * factor,
                                   **self._mapped_fields(factor, offset))

    def scaled(self, factor):
        """Return the surface scaled about the local origin."""
        return self._mapped(_scale_factor(factor), np.zeros(3))

    def translated(self, offset):
        """Return the surface moved by ``offset`` (local frame)."""
        return self._mapped(1.0, vector(offset, 3, "offset"))


def shrink_factor(value):
    """Return facet_shrink validated: in (0, 1)."""
    shrink = _positive(value, "object.facet_shrink")
    if shrink >= 1:
        # At 1 a polygon touches its neighbours' planes and the argument above fails.
        raise InputError("object.facet_shrink", f"must be in (0, 1), got {shrink!r}")
    return shrink


def build_surface(cls, vertices, cover, facet_shrink, center, size, field, hull_facets=None,
                  **extra):
    """Q = conv(vertices); keep each facet's covered polygon; return ``cls``.

    ``cover(normal, offset, polygon)`` returns the facet's admissible convex polygon (k, 3)
    on its plane, or None. At most MAX_CONTACT_FACETS admissible facets are kept (largest
    and most spread), and Q is then rebuilt on their vertices alone: eq. 16 costs one row
    per vertex, and each kept facet is a facet of the smaller polytope too (its plane
    supports Q, so the smaller one inside it, which contains the facet). ``hull_facets``:
    how many facets the hull of the whole surface has, when ``vertices`` are only some of
    its points (default: Q's). Raises InputError(field) when no facet is admissible.
    """
    normals, offsets, corners = _hull_planes(vertices)
    found = []
    for normal, offset, corner in zip(normals, offsets, corners):
        polygon = _ordered_polygon(corner, normal)
        admissible = cover(normal, offset, polygon)
        if admissible is not None:
            found.append((normal, offset, polygon, admissible))
    if not found:
        raise InputError(field, "no flat convex patch of the surface can hold a contact "
                         "(no hull facet is covered by the surface)")
    areas = np.array([_area_3d(admissible) for *_, admissible in found])
    chosen = spread_choice(np.array([f[0] for f in found]), areas, MAX_CONTACT_FACETS)
    found = [found[k] for k in chosen]
    incomplete = _left_out(found, areas[chosen],
                           len(normals) if hull_facets is None else hull_facets)
    kept = np.unique(np.concatenate([polygon for _, _, polygon, _ in found]), axis=0)
    spread = np.linalg.svd(kept - kept.mean(axis=0), compute_uv=False)
    if spread[-1] > 1e-9 * spread[0]:
        normals, offsets, _ = _hull_planes(kept)
    else:  # one admissible facet: Q itself, its polygon being a facet of Q
        kept = np.unique(np.concatenate(corners), axis=0)
    facets = []
    for normal, offset, _, polygon in found:
        centroid = _polygon_centroid(polygon)
        facets.append(Facet(_read_only(normal), float(offset), _read_only(polygon),
                            _read_only(centroid),
                            _read_only(centroid + facet_shrink * (polygon - centroid))))
    shrunk = np.concatenate([facet.shrunk_polygon for facet in facets])
    return cls(_read_only(kept), tuple(facets), (_read_only(normals), _read_only(offsets)),
               _flat_safe_halfspaces(shrunk), facet_shrink, _read_only(center), float(size),
               incomplete, **extra)


def _left_out(found, region_areas, hull_facets):
    """``FacetedSurface.incomplete`` for the admissible (normal, offset, polygon, region)."""
    # covered_polygon returns a covered facet's polygon itself: the same area to round-off.
    whole = sum(area >= (1 - 1e-9) * _area_3d(polygon)
                for (_, _, polygon, _), area in zip(found, region_areas))
    if whole == hull_facets:
        return ""
    return (f"the contact regions are {whole} of the surface's {hull_facets} hull facets "
            f"whole and {len(found) - whole} in part; the rest of the surface (hull facets "
            "spanning holes or concavities, the parts of facets it does not cover or a "
            "cloud does not resolve, facets left out) holds none")


def spread_choice(normals, weights, count):
    """Pick at most ``count`` rows: all, or by farthest-point sampling over the normals.

    Each pick maximises (angle to the nearest pick) x sqrt(weight / max weight): large
    patches first, then patches facing new directions.
    """
    if len(normals) <= count:
        return np.arange(len(normals))
    weight = np.sqrt(weights / weights.max())
    chosen = [int(np.argmax(weight))]
    gap = np.full(len(normals), np.pi)
    for _ in range(count - 1):
        gap = np.minimum(gap, np.arccos(np.clip(normals @ normals[chosen[-1]], -1, 1)))
        chosen.append(int(np.argmax(gap * weight)))
    return np.array(chosen)


def _area_3d(polygon):
    a, b, c = polygon[0], polygon[1:-1], polygon[2:]
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def _flat_safe_halfspaces(points):
    """Return (A, b) with A x <= b describing conv(points), also for coplanar points.

    One admissible facet makes P_s a flat polygon: its 2D edges become rows, and its
    plane two opposite rows.
    """
    from scipy.spatial import ConvexHull

    mean = points.mean(axis=0)
    _, spread, axes = np.linalg.svd(points - mean)
    if spread[-1] > 1e-9 * spread[0]:
        normals, offsets, _ = _hull_planes(points)
        return _read_only(normals), _read_only(offsets)
    basis = _plane_basis(axes[-1])
    edges = ConvexHull((points - mean) @ basis[:, :2]).equations
    rows = np.vstack([edges[:, :2] @ basis[:, :2].T, basis[:, 2], -basis[:, 2]])
    offsets = np.concatenate([-edges[:, 2], [0.0, 0.0]]) + rows @ mean
    return _read_only(rows), _read_only(offsets)


def facet_frame(normal, offset):
    """Return (origin, 2x3 in-plane basis) of a plane: 2D coordinates are (p - o) @ B.T."""
    return normal * offset, _plane_basis(normal)[:, :2].T


def covered_polygon(polygon_2d, pieces_2d, slack=0.0, uncovered=0.0):
    """Largest convex part (greedy) of ``polygon_2d`` covered by the union of ``pieces_2d``.

    Both are convex 2D polygons. The whole polygon if covered; otherwise a convex hull of
    pieces grown from each of the two largest, one piece at a time (nearest first), each
    kept only if the hull stays covered. Covered: every point within ``slack`` of a piece,
    and at most the ``uncovered`` fraction of the area outside them (sampled data leave
    ragged edges; a mesh allows neither). Returns a (k, 2) counter-clockwise array or None.
    """
    from shapely import MultiPoint, Polygon, constrained_delaunay_triangles, unary_union

    facet = Polygon(polygon_2d)
    pieces = [Polygon(p).intersection(facet) for p in pieces_2d if len(p) >= 3]
    pieces = [p for p in pieces if p.area > 0]
    if not pieces:
        return None
    union = unary_union(pieces)
    near = union.buffer(slack) if slack > 0 else union

    def covered(shape):
        return shape.difference(near).area <= UNCOVERED_FRACTION * shape.area and \
            shape.difference(union).area <= max(uncovered, UNCOVERED_FRACTION) * shape.area

    if covered(facet):
        return np.asarray(polygon_2d)
    # Grow from the fewest triangles that tile the covered region, not from its own
    # (maybe fine) tessellation: an L-shaped face is 4 triangles however it was meshed.
    outline = union.simplify(slack / 2) if slack > 0 else union.simplify(0)
    pieces = sorted((t for t in constrained_delaunay_triangles(outline).geoms if t.area > 0),
                    key=lambda t: -t.area)[:MAX_PIECES]
    if not pieces:
        return None
    best = None
    for seed in pieces[:2]:
        current = seed.convex_hull
        order = sorted(pieces, key=lambda p: current.centroid.distance(p.centroid))
        for piece in order:
            if piece.within(current):
                continue
            grown = MultiPoint(list(current.exterior.coords) +
                               list(piece.exterior.coords)).convex_hull
            if covered(grown):
                current = grown
        if best is None or current.area > best.area:
            best = current
    ring = np.asarray(best.exterior.coords)[:-1]
    if best.exterior.is_ccw:
        return ring
    return ring[::-1]


def lift(origin, basis, points_2d):
    """Return the 3D points of a facet's plane at 2D coordinates."""
    return origin + np.asarray(points_2d) @ basis


def checked_array(value, field, minimum_rows):
    """Return ``value`` as an (n, 3) finite float array of at least ``minimum_rows`` rows."""
    points = _points(value, field)
    if len(points) < minimum_rows:
        raise InputError(field, f"needs at least {minimum_rows} points, got {len(points)}")
    return points
