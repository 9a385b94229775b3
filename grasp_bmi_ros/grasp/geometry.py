"""The objects to grasp, each in its own local frame (Section 3.1.2).

Every shape describes the admissible contact region S_i of eq. 8d: ``project`` maps points
to their nearest admissible contact points and the outward unit normals there (the friction
cone axes c_i of eq. 10), ``region_distance`` says how far points are from the region,
``center`` is a local point inside the object (the centre of a sphere, ellipsoid or
cylinder; a polyhedron's hull centroid) and ``size`` the radius of the bounding sphere
about it, so that the planner can normalise an object with (x - center) / size
(``unit_frame``, by ``translated`` and ``scaled``). Shapes are frozen; array fields are
stored read-only, so shapes holding arrays compare by identity.
"""

from dataclasses import dataclass, field
import functools
import reprlib

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree
from scipy.spatial.transform import Rotation

from ..errors import InputError

# Accepted drift of a quaternion's norm from 1 before normalising it (rounded YAML, say).
QUATERNION_NORM_TOLERANCE = 1e-3
# Two hull facets whose unit normals differ by less than this are one facet: qhull
# triangulates, and meshes stored in float32 tilt coplanar triangles by ~1e-7.
COPLANAR_TOLERANCE = 1e-6
# _FacetRegion.project takes as many points at once as keep its (facets, points, corners,
# 3) arrays below this many entries.
_PROJECTION_ENTRIES = 200000

_X, _Z = np.eye(3)[0], np.eye(3)[2]


def finite_array(value: ArrayLike, field_name: str,
                 shape: tuple[int | None, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float array of ``shape`` with finite entries, or raise.

    ``shape`` None takes any shape, an entry None any length. The InputError names
    ``field_name``. The one check of numeric input arrays (shapes, poses, points, targets).
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field_name, f"must be {_wanted(shape)}, got "
                         f"{reprlib.repr(value)}") from None
    if shape is not None and (array.ndim != len(shape) or any(
            n is not None and n != m for n, m in zip(shape, array.shape))):
        raise InputError(field_name, f"must be {_wanted(shape)}, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise InputError(field_name, f"must be finite, got {reprlib.repr(value)}")
    return array


def _wanted(shape):
    """Say what ``finite_array`` asks for (only when refusing: a plan checks ~15 arrays)."""
    if shape is None:
        return "an array of numbers"
    if len(shape) == 1 and shape[0] is not None:
        return f"a list of {shape[0]} numbers"
    return "an array of numbers of shape (" + ", ".join(
        "n" if n is None else str(n) for n in shape) + ")"


def vector(value: ArrayLike, length: int, field_name: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of ``length`` entries (``finite_array``)."""
    return finite_array(value, field_name, (length,))


def _positive(value, field_name):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InputError(field_name, f"must be a positive finite number, got {value!r}")
    if not (np.isfinite(value) and value > 0):
        raise InputError(field_name, f"must be a positive finite number, got {value!r}")
    return float(value)


def _read_only(array):
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array


def _points(points, field_name="points"):
    return finite_array(points, field_name, (None, 3))


def _xyz(points):
    """One point (3,) or several (n, 3), as given."""
    array = finite_array(points, "points")
    if array.ndim not in (1, 2) or array.shape[-1] != 3:
        raise InputError("points", f"must be a (3,) or (n, 3) array, got shape {array.shape}")
    return array


def _unit_rows(vectors, fallback):
    """Rows scaled to unit length; zero rows (no preferred direction) become ``fallback``."""
    # Not np.linalg.norm: on a grasp's few rows its call overhead is most of the time.
    norms = np.sqrt((vectors * vectors).sum(axis=1, keepdims=True))
    safe = np.where(norms > 0, norms, 1.0)
    return np.where(norms > 0, vectors / safe, fallback)


def _plane_basis(normal):
    """Columns (u, v, normal) of a rotation, so u x v = normal (counter-clockwise about it)."""
    return Rotation.align_vectors([normal], [_Z])[0].as_matrix()


@dataclass(frozen=True, eq=False)
class Pose:
    """Placement of an object's local frame in the world: position and quaternion (x, y, z, w).

    The quaternion is ROS-ordered; one within QUATERNION_NORM_TOLERANCE of unit norm is
    normalised, any other is rejected rather than silently rescaled.
    """

    position: np.ndarray = (0.0, 0.0, 0.0)
    orientation: np.ndarray = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self):
        position = vector(self.position, 3, "object.position")
        quaternion = vector(self.orientation, 4, "object.orientation")
        norm = np.linalg.norm(quaternion)
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise InputError("object.orientation",
                             f"must be a unit quaternion (x, y, z, w), got norm {norm:.6g}")
        object.__setattr__(self, "position", _read_only(position))
        object.__setattr__(self, "orientation", _read_only(quaternion / norm))

    @functools.cached_property
    def rotation(self):
        """Return the 3x3 rotation matrix taking local vectors to world vectors."""
        # Once per pose (it is frozen): a plan maps points and vectors 6-10 times.
        return _read_only(Rotation.from_quat(self.orientation).as_matrix())

    def to_world(self, points_local):
        """World coordinates of local points, (3,) or (n, 3)."""
        return self.vector_to_world(points_local) + self.position

    def to_local(self, points_world):
        """Local coordinates of world points, (3,) or (n, 3)."""
        return self.vector_to_local(_xyz(points_world) - self.position)

    def vector_to_world(self, vectors_local):
        """Rotate local vectors (normals, forces) into the world frame; no translation."""
        return _xyz(vectors_local) @ self.rotation.T

    def vector_to_local(self, vectors_world):
        """Rotate world vectors into the local frame; no translation."""
        return _xyz(vectors_world) @ self.rotation


def _scale_factor(factor):
    return _positive(factor, "scale factor")


def _center(value):
    """Return a centre as floats in a tuple, so primitive shapes still compare by value."""
    return tuple(float(c) for c in vector(value, 3, "center"))


def _offset(offset):
    return vector(offset, 3, "offset")


class _Region:
    """Distance to and normals of the admissible region, derived from each shape's project."""

    def region_distance(self, points_local):
        """Euclidean distance of each point to the admissible contact region (0 on it)."""
        points = _points(points_local)
        return np.linalg.norm(points - self.project(points)[0], axis=1)

    def outward_normal(self, points_local):
        """Outward unit normal at the admissible point nearest to each point."""
        return self.project(points_local)[1]


@dataclass(frozen=True)
class Sphere(_Region):
    """Sphere |x| = radius; the whole surface is admissible."""

    radius: float
    center: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive(self.radius, "object.radius"))
        object.__setattr__(self, "center", _center(self.center))

    @property
    def size(self):
        """Bounding-sphere radius about the centre."""
        return self.radius

    def scaled(self, factor):
        """Return the sphere scaled about the local origin."""
        factor = _scale_factor(factor)
        return Sphere(self.radius * factor, np.multiply(self.center, factor))

    def translated(self, offset):
        """Return the sphere moved by ``offset``."""
        return Sphere(self.radius, np.add(self.center, _offset(offset)))

    def project(self, points_local):
        """Nearest surface points and outward normals; the centre maps to the +z pole."""
        normals = _unit_rows(_points(points_local) - self.center, _Z)
        return self.center + self.radius * normals, normals


@dataclass(frozen=True, eq=False)
class Ellipsoid(_Region):
    """Ellipsoid sum_i (x_i / a_i)^2 = 1 with a = semi_axes; the whole surface is admissible."""

    semi_axes: np.ndarray
    center: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        axes = vector(self.semi_axes, 3, "object.semi_axes")
        if not np.all(axes > 0):
            raise InputError("object.semi_axes", f"must be positive, got {self.semi_axes!r}")
        object.__setattr__(self, "semi_axes", _read_only(axes))
        object.__setattr__(self, "center", _center(self.center))

    @property
    def size(self):
        """Bounding-sphere radius about the centre: the longest semi-axis."""
        return float(self.semi_axes.max())

    def scaled(self, factor):
        """Return the ellipsoid scaled about the local origin."""
        factor = _scale_factor(factor)
        return Ellipsoid(self.semi_axes * factor, np.multiply(self.center, factor))

    def translated(self, offset):
        """Return the ellipsoid moved by ``offset``."""
        return Ellipsoid(self.semi_axes, np.add(self.center, _offset(offset)))

    def project(self, points_local):
        """Nearest surface points (exact, see _nearest_on_ellipsoid) and outward normals."""
        points = _points(points_local) - self.center
        nearest = _nearest_near_ellipsoid(self.semi_axes, points)
        for k in np.flatnonzero(np.isnan(nearest[:, 0])):
            nearest[k] = _nearest_on_ellipsoid(self.semi_axes, points[k])
        # The gradient of sum (x_i / a_i)^2 points outward.
        return self.center + nearest, _unit_rows(nearest / self.semi_axes**2, _Z)


def _nearest_near_ellipsoid(axes, points, steps=6):
    """_nearest_on_ellipsoid's y for points near the surface, all at once; others nan.

    Newton's method on F(t) (below) from t = 0, where F is about the point's distance
    from the surface: a planned contact's 1e-8. Rows it does not take to the root with
    y on the surface (to round-off) are left nan for the bracketing solver. Measured:
    0.1 ms for a grasp's 4 contacts, against 0.5 ms for brentq point by point.
    """
    squares = axes**2
    p = np.abs(points)
    t = np.zeros(len(points))
    # A far point's steps may leave the branch (t <= -a_min^2): that row is refused below.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for _ in range(steps):
            terms = (axes * p / (squares + t[:, None])) ** 2
            slope = -2.0 * np.sum(terms / (squares + t[:, None]), axis=1)
            update = (np.sum(terms, axis=1) - 1.0) / slope
            t = t - update
            # Steps at round-off change nothing: a contact's 1e-8 is there after 3 of 6
            # (a nan or inf step is no reason to stop: max keeps it).
            if np.abs(update).max() <= 1e-15 * squares.min():
                break
        nearest = np.sign(points) * squares * p / (squares + t[:, None])
        bad = ~(np.abs(t) < 1e-3 * squares.min()) \
            | ~(np.abs(np.sum((nearest / axes) ** 2, axis=1) - 1.0) < 1e-14)
    nearest[bad] = np.nan
    return nearest


def _nearest_on_ellipsoid(axes, point):
    """Nearest point to ``point`` on the ellipsoid with semi-axes ``axes`` (Eberly's method).

    Working with |p|, the nearest y satisfies p - y = t y / a^2, so y_i = a_i^2 p_i / (a_i^2 + t).
    Over the axes with p_i > 0, F(t) = sum (a_i p_i / (a_i^2 + t))^2 - 1 falls from +inf to -1
    on (-min a_i^2, inf) and its root gives y. The one exception: when p is zero along the
    shortest axis a_k and F(-a_k^2) < 0, the nearest point leaves the plane y_k = 0, with
    t = -a_k^2 and y_k = a_k sqrt(-F(-a_k^2)) (this is also the case p = 0).
    """
    signs = np.where(point < 0, -1.0, 1.0)
    p = np.abs(point)
    # Components at round-off level count as zero, so that F stays finite at the bracket.
    active = p > 1e-12 * axes.max()

    def excess(t):
        return np.sum((axes[active] * p[active] / (axes[active] ** 2 + t)) ** 2) - 1.0

    nearest = np.zeros(3)
    shortest = np.argmin(axes)
    t_edge = -axes[shortest] ** 2
    if not np.any(active[axes == axes[shortest]]) and excess(t_edge) < 0:
        t = t_edge
        nearest[shortest] = axes[shortest] * np.sqrt(-excess(t_edge))
    else:
        j = np.flatnonzero(active)[np.argmin(axes[active])]
        # F(lower) > 3 from term j alone; F(upper) <= |a p|^2 / (upper + a_j^2)^2 - 1 = 0.
        lower = -axes[j] ** 2 + axes[j] * p[j] / 2
        upper = np.linalg.norm(axes[active] * p[active]) - axes[j] ** 2
        from scipy.optimize import brentq  # 0.1-0.2 s to import: not for a sphere

        t = brentq(excess, lower, upper, xtol=1e-14 * axes.max() ** 2)
    nearest[active] = axes[active] ** 2 * p[active] / (axes[active] ** 2 + t)
    return signs * nearest


@dataclass(frozen=True)
class Cylinder(_Region):
    """Cylinder about the local z axis; admissible region: the lateral surface, |z| <= height/2."""

    radius: float
    height: float
    center: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive(self.radius, "object.radius"))
        object.__setattr__(self, "height", _positive(self.height, "object.height"))
        object.__setattr__(self, "center", _center(self.center))

    @property
    def size(self):
        """Bounding-sphere radius about the centre (centre to a rim point)."""
        return float(np.hypot(self.radius, self.height / 2))

    def scaled(self, factor):
        """Return the cylinder scaled about the local origin."""
        factor = _scale_factor(factor)
        return Cylinder(self.radius * factor, self.height * factor,
                        np.multiply(self.center, factor))

    def translated(self, offset):
        """Return the cylinder moved by ``offset``."""
        return Cylinder(self.radius, self.height, np.add(self.center, _offset(offset)))

    def project(self, points_local):
        """Nearest lateral-surface points and radial normals; points on the axis face +x.

        The lateral surface is a circle times an interval, so the radial and axial parts of
        the nearest point are found separately.
        """
        points = _points(points_local) - self.center
        normals = _unit_rows(points * [1.0, 1.0, 0.0], _X)
        axial = np.clip(points[:, 2], -self.height / 2, self.height / 2)
        return self.center + self.radius * normals + axial[:, None] * _Z, normals


@dataclass(frozen=True, eq=False)
class Facet:
    """One (merged) facet of a convex polyhedron: the plane normal . x = offset and its polygon.

    ``polygon`` (k, 3) runs counter-clockwise about the outward unit ``normal``;
    ``shrunk_polygon`` is it scaled about its area ``centroid`` by the polyhedron's
    facet_shrink: the facet's admissible contact region (Fig. 3).
    """

    normal: np.ndarray
    offset: float
    polygon: np.ndarray
    centroid: np.ndarray
    shrunk_polygon: np.ndarray


def _polygon_centroid(polygon):
    """Area centroid of a planar convex polygon, from the fan of triangles at vertex 0."""
    a, b, c = polygon[0], polygon[1:-1], polygon[2:]
    areas = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return areas @ ((a + b + c) / 3) / areas.sum()


def _hull_planes(points):
    """Return (normals, offsets, corners) of conv(points), coplanar qhull triangles merged.

    ``corners[i]`` holds, in no order, the points on facet i. qhull reports n . x + c <= 0
    inside with unit n, so the offset is -c. Distinct facets of a convex polytope have
    distinct normals, so grouping by normal alone suffices.
    """
    hull = ConvexHull(points)
    normals = hull.equations[:, :3]
    # A k-d tree keeps this near-linear in the facet count (mesh hulls have thousands).
    pairs = cKDTree(normals).query_pairs(COPLANAR_TOLERANCE, output_type="ndarray")
    close = coo_matrix((np.ones(len(pairs)), pairs.T), shape=(len(normals),) * 2)
    count, labels = connected_components(close, directed=False)
    groups = np.split(np.argsort(labels), np.cumsum(np.bincount(labels))[:-1])
    merged = np.array([normals[group].mean(axis=0) for group in groups])
    merged /= np.linalg.norm(merged, axis=1, keepdims=True)
    corners = [points[np.unique(hull.simplices[group])] for group in groups]
    offsets = np.array([np.mean(c @ n) for c, n in zip(corners, merged)])
    return merged, offsets, corners


def _ordered_polygon(corners, normal):
    """Order a facet's corners counter-clockwise about its normal, dropping any on an edge."""
    if len(corners) == 3:
        turn = np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ normal
        return corners if turn > 0 else corners[::-1]
    # A 2D hull in a right-handed plane basis runs counter-clockwise about the normal.
    return corners[ConvexHull(corners @ _plane_basis(normal)[:, :2]).vertices]


class _FacetRegion(_Region):
    """A region that is the union of ``self.facets``' shrunk (admissible) polygons."""

    def project(self, points_local):
        """Nearest points on the union of shrunk facet polygons, and those facets' normals.

        Each facet's nearest point is the point's projection onto its plane if that is
        inside the polygon, else the nearest point of its edges; all facets at once
        (``_polygons``), a few points at a time: a loop over the facets took 0.5 ms of
        a 9 ms plan on the peers' mesh (8 facets), this 0.07.
        """
        projected, best = self._project(points_local)
        return projected, self._polygons[4][best]

    def nearest_facets(self, points_local):
        """Return the facet (index into ``facets``) of each point's nearest point (``project``)."""
        return self._project(points_local)[1]

    def _project(self, points_local):
        """(nearest points, their facets) of ``project``, a few points at a time."""
        points = _points(points_local)
        starts, edges, inward, lengths, normals, offsets = self._polygons
        chunk = max(1, _PROJECTION_ENTRIES // starts.size)
        nearest = [self._nearest(points[i:i + chunk], starts, edges, inward, lengths, normals,
                                 offsets) for i in range(0, len(points), chunk)]
        best = np.concatenate([b for _, b in nearest]) if nearest else np.zeros(0, dtype=int)
        projected = np.concatenate([p for p, _ in nearest]) if nearest else np.zeros((0, 3))
        return projected, best

    @staticmethod
    def _nearest(points, starts, edges, inward, lengths, normals, offsets):
        """(nearest points, their facets) of ``project`` for a few points."""
        heights = points @ normals.T - offsets  # (n, F)
        in_plane = points[None] - heights.T[:, :, None] * normals[:, None]  # (F, n, 3)
        relative = in_plane[:, :, None] - starts[:, None]  # (F, n, K, 3)
        # (e x r) . c = r . (c x e) >= 0 for every edge e: inside the polygon.
        inside = np.all(np.sum(relative * inward[:, None], axis=3) >= 0, axis=2)
        along = np.clip(np.sum(relative * edges[:, None], axis=3) / lengths[:, None], 0, 1)
        on_edges = starts[:, None] + along[..., None] * edges[:, None]
        closest = np.argmin(np.linalg.norm(on_edges - in_plane[:, :, None], axis=3), axis=2)
        on_boundary = np.take_along_axis(on_edges, closest[..., None, None], axis=2)[:, :, 0]
        candidates = np.where(inside[..., None], in_plane, on_boundary)
        best = np.argmin(np.linalg.norm(candidates - points, axis=2), axis=0)
        return candidates[best, np.arange(len(points))], best

    @functools.cached_property
    def _polygons(self):
        """Every facet's shrunk polygon, padded to the longest by its last corner repeated.

        (corners, edges to the next corner, edges turned inward c x e, their squared
        lengths, normals, offsets); a padded edge has length 0, its squared length inf
        (its nearest point is its corner) and an inward normal 0 (it never says outside).
        """
        most = max(len(facet.shrunk_polygon) for facet in self.facets)
        starts = np.empty((len(self.facets), most, 3))
        edges = np.zeros_like(starts)
        for f, facet in enumerate(self.facets):
            polygon = facet.shrunk_polygon
            starts[f, :len(polygon)], starts[f, len(polygon):] = polygon, polygon[-1]
            edges[f, :len(polygon)] = np.roll(polygon, -1, axis=0) - polygon
        normals = np.array([facet.normal for facet in self.facets])
        lengths = np.sum(edges * edges, axis=2)
        lengths[lengths == 0] = np.inf
        inward = np.cross(normals[:, None], edges)
        offsets = np.array([facet.offset for facet in self.facets])
        return (_read_only(starts), _read_only(edges), _read_only(inward), _read_only(lengths),
                _read_only(normals), _read_only(offsets))

    def nearest_on_facet(self, index, point):
        """Return the nearest point of facet ``index``'s admissible polygon to ``point``."""
        one = [array[index:index + 1] for array in self._polygons]
        return self._nearest(_points(np.reshape(point, (1, 3))), *one)[0][0]


@dataclass(frozen=True, eq=False)
class Polyhedron(_FacetRegion):
    """Convex hull of ``vertices``; admissible region: every facet shrunk by ``facet_shrink``.

    On construction ``vertices`` becomes the unique hull vertices. Derived for eq. 15-17
    (Fig. 3-4): ``facets`` (merged coplanar triangles), ``halfspaces`` (A, b) with
    A x <= b the H-representation of P, and ``shrunk_halfspaces`` (A_s, b_s) of the shrunk
    polyhedron P_s = conv(all shrunk facet polygons) of eq. 17. Rows of A, A_s are unit
    outward normals, one per facet.
    """

    vertices: np.ndarray
    facet_shrink: float = 0.8
    center: np.ndarray = field(init=False, repr=False)
    facets: tuple = field(init=False, repr=False)
    halfspaces: tuple = field(init=False, repr=False)
    shrunk_halfspaces: tuple = field(init=False, repr=False)

    def __post_init__(self):
        shrink = _positive(self.facet_shrink, "object.facet_shrink")
        if shrink > 1:
            raise InputError("object.facet_shrink", f"must be in (0, 1], got {shrink!r}")
        points = _points(self.vertices, "object.vertices")
        flat = InputError("object.vertices", "need at least 4 affinely independent points "
                          "(these are coincident, colinear or (nearly) coplanar)")
        if len(points) < 4:
            raise flat
        singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
        if singular[-1] <= 1e-9 * singular[0]:
            raise flat
        try:
            normals, offsets, corners = _hull_planes(points)
        except QhullError:  # nearly flat input that passed the rank test above
            raise flat from None
        polygons = [_ordered_polygon(c, normal) for c, normal in zip(corners, normals)]
        facets = []
        for normal, offset, polygon in zip(normals, offsets, polygons):
            centroid = _polygon_centroid(polygon)
            facets.append(Facet(_read_only(normal), float(offset), _read_only(polygon),
                                _read_only(centroid),
                                _read_only(centroid + shrink * (polygon - centroid))))
        try:
            shrunk_normals, shrunk_offsets, _ = _hull_planes(
                np.concatenate([facet.shrunk_polygon for facet in facets]))
        except QhullError:  # the shrunk facets of a nearly flat hull are flatter still
            raise flat from None
        vertices = np.unique(np.concatenate(polygons), axis=0)
        object.__setattr__(self, "facet_shrink", shrink)
        object.__setattr__(self, "vertices", _read_only(vertices))
        object.__setattr__(self, "center", _read_only(_hull_centroid(vertices, facets)))
        object.__setattr__(self, "facets", tuple(facets))
        object.__setattr__(self, "halfspaces", (_read_only(normals), _read_only(offsets)))
        object.__setattr__(self, "shrunk_halfspaces",
                           (_read_only(shrunk_normals), _read_only(shrunk_offsets)))

    @property
    def size(self):
        """Bounding-sphere radius about ``center`` (the hull centroid): the farthest vertex."""
        return float(np.linalg.norm(self.vertices - self.center, axis=1).max())

    def scaled(self, factor):
        """Return the polyhedron scaled about the local origin, with the same facet_shrink."""
        return Polyhedron(self.vertices * _scale_factor(factor), self.facet_shrink)

    def translated(self, offset):
        """Return the polyhedron moved by ``offset``, with the same facet_shrink."""
        return Polyhedron(self.vertices + _offset(offset), self.facet_shrink)


def _hull_centroid(vertices, facets):
    """Volume centroid of a convex polyhedron: its cone of tetrahedra from an inner point.

    Unlike the vertex mean, it does not move when a mesh has more vertices on one side.
    """
    inner = vertices.mean(axis=0)
    volumes, centroids = [], []
    for facet in facets:
        a, b, c = facet.polygon[0], facet.polygon[1:-1], facet.polygon[2:]
        volumes.append(np.abs(np.cross(b - a, c - a) @ (a - inner)) / 6)
        centroids.append((inner + a + b + c) / 4)
    volumes, centroids = np.concatenate(volumes), np.concatenate(centroids)
    return volumes @ centroids / volumes.sum()
