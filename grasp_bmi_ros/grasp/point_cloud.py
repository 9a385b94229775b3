"""A measured point cloud grasped on a surface reconstructed from it (``type: point_cloud``).

With band = max(3 noise, BAND * size) (noise: the sensor's standard deviation):

1. an epsilon-approximate hull: the farthest outside point per facet added in rounds until
   every point is within the band of the hull;
2. each hull facet's plane refit by least squares to the points near it whose local normal
   (PCA of their neighbourhood) agrees with it, in narrowing windows: the hull plane rides
   on the outermost noise, and a hull facet across an edge would fit both faces; fits
   that leave points well outside them are dropped, near-identical planes merged;
3. the polytope Q: the half-space intersection of the fitted planes, inside a cage of
   hull planes held off by 3 bands (never admissible: no point is near them);
4. on each facet of Q, the admissible polygon: the largest convex polygon (greedy) whose
   grid cells (CELLS_PER_SPACING median point spacings) hold points within 2 noise of the
   plane with agreeing normals, up to ragged edges (UNCOVERED, one cell of slack), then
   moved in by one cell (so no slack is left at its rim), and at least MIN_WIDTH cells
   wide. Hull facets spanning holes and concavities have such points
   along their edges at most, and hold none.

Contacts then lie within about the plane fit's error of a flat face, and within about 2
noise of a curved one (its facets are chords). The verification checks each contact's
distance to the nearest measured point (``surface_tolerances``).
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError, cKDTree

from ..errors import InputError
from .geometry import _read_only
from .mesh_surface import _hull_centroid, _require_solid
from .point_files import read_points
from .surface_facets import (FacetedSurface, build_surface, checked_array, covered_polygon,
                             facet_frame, lift, shrink_factor)

BAND = 1e-3
CELLS_PER_SPACING = 5.0
CLOSING = 2
# Up to this share of an admissible polygon may be empty cells, each within a cell of
# occupied ones: the ragged ends of sampled rows.
UNCOVERED = 0.05
MIN_WIDTH = 2.0
INSET = 1.0
# The share of a cell's nearby points that must be in the band for the cell to count.
CELL_SHARE = 0.5
MAX_POINTS = 1_000_000
RECONSTRUCTION_POINTS = 50_000
NORMAL_NEIGHBOURS = 30
NORMAL_AGREEMENT = np.radians(15.0)
MIN_SUPPORT = 10
_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class PointCloudSurface(FacetedSurface):
    """The admissible facets reconstructed from ``points``; ``band`` and ``cell`` in metres."""

    points: np.ndarray
    band: float
    cell: float

    def _mapped_fields(self, factor, offset):
        return {"points": _read_only(self.points * factor + offset), "band": self.band * factor,
                "cell": self.cell * factor}

    @cached_property
    def _tree(self):
        return cKDTree(self.points)

    def surface_deviation(self, points_local, normals_local):
        """Distance of each point to the nearest measured point; no normal is measured."""
        distance, _ = self._tree.query(np.reshape(np.asarray(points_local, float), (-1, 3)))
        return distance, None

    def surface_tolerances(self):
        """Return how close (distance, no angle) a contact must be to a measured point.

        A contact in a supported cell has a point in the band within the cell diagonal in
        the plane, plus a cell of slack at ragged edges and CLOSING cells for the gaps the
        closing filled.
        """
        return (np.sqrt(2) + 1 + CLOSING) * self.cell + self.band, None


def point_cloud_surface(points, noise=None, facet_shrink=0.8, field="object.points"):
    """Reconstruct a PointCloudSurface from an (n, 3) cloud; errors name ``field``."""
    shrink = shrink_factor(facet_shrink)
    noise = 0.0 if noise is None else _noise(noise)
    points = checked_array(points, field, 4)
    if len(points) > MAX_POINTS:
        raise InputError(field, f"{len(points)} points is over the limit of {MAX_POINTS}")
    _require_solid(points, field)
    measured = points
    if len(points) > RECONSTRUCTION_POINTS:
        # Reconstruction time grows with the points (100k: ~10 s); a seeded sample keeps
        # it at ~5 s, and the check still uses every measured point.
        points = points[np.random.default_rng(0).choice(len(points), RECONSTRUCTION_POINTS,
                                                        replace=False)]
    try:
        hull_center = _hull_centroid(points)
    except QhullError:
        raise InputError(field, "the points are flat (coplanar or colinear)") from None
    size = float(np.linalg.norm(measured - hull_center, axis=1).max())
    band = max(3.0 * noise, BAND * size)
    # Support needs points closer than the hull's band: within 2 sigma on a flat face (95%
    # of them), and on a curved face, less of the chord's sag counts as surface.
    cover_band = max(2.0 * noise, BAND * size)
    spacing = float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))
    cell = CELLS_PER_SPACING * max(spacing, 1e-9 * size)
    hull = _approximate_hull(points, band)
    local = _local_normals(points)
    planes = _merged(_refit(points, hull, band, cover_band, local), band, size)
    equations = ConvexHull(points[hull]).equations
    vertices = _polytope(planes, [(e[:3], 3 * band - e[3]) for e in equations])

    def cover(normal, offset, polygon):
        # Points along an edge of the face lie in the band too; their neighbourhoods face
        # elsewhere, and a facet they alone support is no face of the object.
        heights = points @ normal - offset
        column = (np.abs(heights) <= 2 * band) & \
            (np.abs(local @ normal) >= np.cos(NORMAL_AGREEMENT))
        if np.count_nonzero(column) < 3:
            return None
        origin, basis = facet_frame(normal, offset)
        flat = covered_polygon((polygon - origin) @ basis.T,
                               _occupied_cells((points[column] - origin) @ basis.T,
                                               np.abs(heights[column]) <= cover_band, cell),
                               slack=cell, uncovered=UNCOVERED)
        if flat is None or _width(flat) < MIN_WIDTH * cell:
            return None
        flat = _inset(flat, INSET * cell)
        return None if flat is None else lift(origin, basis, flat)

    return build_surface(PointCloudSurface, vertices, cover, shrink, hull_center, size, field,
                         points=_read_only(measured), band=band, cell=cell)


def _noise(value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
            or not (np.isfinite(value) and value >= 0):
        raise InputError("object.noise", f"must be a finite number >= 0 (metres), got {value!r}")
    return float(value)


def _approximate_hull(points, band):
    """Return indices of points whose hull has every point within ``band`` of it."""
    directions = np.vstack([np.eye(3), -np.eye(3), np.array(np.meshgrid(*[[-1, 1]] * 3))
                            .reshape(3, -1).T / np.sqrt(3)])
    chosen = set(np.argmax(points @ directions.T, axis=0).tolist())
    while True:
        hull = ConvexHull(points[sorted(chosen)])
        added = set()
        for start in range(0, len(points), _CHUNK):
            heights = points[start:start + _CHUNK] @ hull.equations[:, :3].T + \
                hull.equations[:, 3]
            facet = np.argmax(heights, axis=1)
            outside = np.flatnonzero(heights[np.arange(len(facet)), facet] > band)
            # The farthest point of each facet in this chunk: enough to make progress.
            order = outside[np.lexsort((-heights[outside, facet[outside]], facet[outside]))]
            _, first = np.unique(facet[order], return_index=True)
            added.update((order[first] + start).tolist())
        if not added - chosen:
            return np.array(sorted(chosen))
        chosen |= added


def _refit(points, indices, band, fit_band, local):
    """Return (normal, offset) of the hull facets, each refit to the points near it.

    Only points whose local normal (PCA of their NORMAL_NEIGHBOURS nearest points) is
    within NORMAL_AGREEMENT of the plane's count: a hull facet bridging two faces across an
    edge would otherwise be fit to a mixture of both. Facets with too few such points are
    dropped, and so are fits with points well outside them (the faces they bridge bound
    the polytope instead; ``_polytope`` adds a cage).
    """
    hull = ConvexHull(points[indices])
    fitted = []
    for normal, offset in zip(hull.equations[:, :3], -hull.equations[:, 3]):
        # A hull facet may touch a face along a strip only, and a strip fixes no tilt
        # across it: so a wide window first, then narrower ones about the fit. The last
        # is the cover band: symmetric about a flat face (no bias), and on a curved one
        # a narrower strip, so the chord sits closer to the surface.
        for window in (4 * band, 2 * band, band, fit_band):
            heights = points @ normal - offset
            near = (np.abs(heights) <= window) & \
                (np.abs(local @ normal) >= np.cos(NORMAL_AGREEMENT))
            if np.count_nonzero(near) < MIN_SUPPORT:
                break
            normal, offset = _plane_fit(points[near], normal)
        else:
            # A fit to the mixed points along an edge tilts between two faces and cuts one
            # of them off: points well outside it betray it.
            if np.count_nonzero(points @ normal - offset > 2 * band) <= MIN_SUPPORT:
                fitted.append((normal, offset))
    return fitted


def _local_normals(points):
    """Return the unit normal of the plane best fitting each point's neighbourhood."""
    k = min(NORMAL_NEIGHBOURS, len(points))
    _, neighbours = cKDTree(points).query(points, k=k)
    normals = np.empty_like(points)
    for start in range(0, len(points), _CHUNK):
        patch = points[neighbours[start:start + _CHUNK]]
        patch = patch - patch.mean(axis=1, keepdims=True)
        normals[start:start + _CHUNK] = np.linalg.eigh(
            np.einsum("nki,nkj->nij", patch, patch))[1][:, :, 0]
    return normals


def _plane_fit(points, outward):
    mean = points.mean(axis=0)
    normal = np.linalg.svd(points - mean, full_matrices=False)[2][-1]
    normal = normal if normal @ outward >= 0 else -normal
    return normal, float(normal @ mean)


def _merged(planes, band, size):
    """Planes that move each other by less than ``band`` over the object become one."""
    kept = []
    for normal, offset in planes:
        if not any(abs(offset - o) <= band and np.linalg.norm(normal - n) * size <= band
                   for n, o in kept):
            kept.append((normal, offset))
    return kept


def _polytope(planes, cage):
    """Vertices of the intersection of the half-spaces normal . x <= offset.

    ``cage`` (more half-spaces, held off the points by more than the band, so never
    admissible) keeps it bounded where fitted planes were dropped.
    """
    from scipy.optimize import linprog

    normals = np.array([n for n, _ in planes] + [n for n, _ in cage])
    offsets = np.array([o for _, o in planes] + [o for _, o in cage])
    # Chebyshev centre: the intersection's deepest point, strictly inside every half-space.
    solution = linprog([0, 0, 0, -1], A_ub=np.column_stack([normals, np.ones(len(normals))]),
                       b_ub=offsets, bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if solution.status != 0 or solution.x[3] <= 0:
        raise InputError("object.points", "the reconstructed surface encloses no volume")
    halfspaces = np.column_stack([normals, -offsets])
    return HalfspaceIntersection(halfspaces, solution.x[:3]).intersections


def _occupied_cells(flat, in_band, cell):
    """Return the grid cells where the surface is on the plane, as rectangles (k, 4, 2).

    ``flat`` holds the 2D points near the plane, ``in_band`` says which are within the
    cover band. A cell counts when most of its points are in the band: one stray noisy
    point is not enough (where the surface has left the plane by 3 sigma, 1 point in 700
    still is); gaps of about two cells are closed.
    """
    from scipy.ndimage import binary_closing

    low = flat.min(axis=0) - cell
    index = np.floor((flat - low) / cell).astype(int)
    shape = tuple(index.max(axis=0) + 2)
    total, inside = np.zeros(shape), np.zeros(shape)
    np.add.at(total, (index[:, 0], index[:, 1]), 1.0)
    np.add.at(inside, (index[:, 0], index[:, 1]), in_band.astype(float))
    grid = (inside > 0) & (inside >= CELL_SHARE * total)
    # Sampling leaves a few cells empty (0.4% at 5 spacings); closing fills such gaps (up to
    # about 2 cells), and the padding keeps scipy's zero border from eating edge cells.
    pad = CLOSING + 1
    closed = binary_closing(np.pad(grid, pad), structure=np.ones((3, 3), bool),
                            iterations=CLOSING)[pad:-pad, pad:-pad]
    grid = closed | grid
    pieces = []
    for i, row in enumerate(grid):
        # Runs of occupied cells along the row: one rectangle each, so few pieces.
        edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            x0, x1 = low[0] + i * cell, low[0] + (i + 1) * cell
            y0, y1 = low[1] + start * cell, low[1] + stop * cell
            pieces.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    return pieces


def _inset(polygon, distance):
    """Return the convex polygon moved in by ``distance`` on every side, or None if gone.

    The covered polygon may reach a cell of slack past its points; on a curved face that
    rim is where the chord has left the surface, so it is given up.
    """
    from shapely import Polygon

    inner = Polygon(polygon).buffer(-distance, join_style="mitre")
    if inner.is_empty or inner.geom_type != "Polygon":
        return None
    ring = np.asarray(inner.exterior.coords)[:-1]
    return ring if inner.exterior.is_ccw else ring[::-1]


def _width(polygon):
    """Minimum width of a convex polygon: the least extent across any edge."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.column_stack([-edges[:, 1], edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    extents = polygon @ normals.T
    return float(np.min(extents.max(axis=0) - extents.min(axis=0)))


def load_point_cloud(path, noise=None, facet_shrink=0.8):
    """Read a point file into a PointCloudSurface; errors name object.points_file."""
    points = read_points(path)
    try:
        return point_cloud_surface(points, noise, facet_shrink, "object.points_file")
    except InputError as error:
        if error.field in ("object.facet_shrink", "object.noise"):
            raise
        raise InputError("object.points_file", f"{path}: {error.reason}") from None
