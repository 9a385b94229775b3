"""What the node draws for a grasp, as plain geometry: no ROS types, so it tests without rclpy.

``grasp_markers`` returns one ``MarkerShape`` per rviz marker: the object in namespace
``object``, and per contact a point (``contacts``), its outward normal (``normals``), its
friction cone (``cones``) and its force (``forces``). Everything is in the frame the
problem's object pose is given in; marker sizes follow the object's size so that a 1 cm
part and a 1 m box both read well.
"""

from dataclasses import dataclass, field

import numpy as np

from .grasp.geometry import Cylinder, Ellipsoid, Polyhedron, Sphere
from .grasp.mesh_surface import MeshSurface
from .grasp.surface_facets import FacetedSurface

NAMESPACES = ("object", "contacts", "normals", "cones", "forces")
# Marker dimensions as fractions of the object's bounding radius.
CONTACT_DIAMETER = 0.12
NORMAL_LENGTH = 0.5
CONE_HEIGHT = 0.4
LONGEST_FORCE = 0.6
SHAFT_DIAMETER = 0.03
# Facets drawn around a nonlinear (circular) friction cone.
CONE_SEGMENTS = 24

_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_COLORS = {
    "object": (0.6, 0.6, 0.65, 0.5),
    "contacts": (0.9, 0.1, 0.1, 1.0),
    "normals": (0.1, 0.3, 0.9, 1.0),
    "cones": (0.1, 0.8, 0.2, 0.35),
    "forces": (1.0, 0.6, 0.0, 1.0),
}


@dataclass(frozen=True, eq=False)
class MarkerShape:
    """One rviz marker: ``kind`` is sphere, cylinder, arrow or triangles.

    Spheres and cylinders are placed by ``position``/``orientation`` (x, y, z, w) and sized
    by ``scale`` (diameters, and the height along the local z axis for a cylinder).
    Arrows run from ``points[0]`` to ``points[1]`` with ``scale`` = (shaft diameter, head
    diameter, head length). Triangles are the rows of ``points``, three by three, in the
    frame given by ``position``/``orientation``.
    """

    namespace: str
    id: int
    kind: str
    color: tuple
    position: tuple = (0.0, 0.0, 0.0)
    orientation: tuple = _IDENTITY
    scale: tuple = (1.0, 1.0, 1.0)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def grasp_markers(object_spec, contacts, friction_coefficient):
    """Return the markers of an object (a problem's ``object``) and its grasp's contacts.

    ``contacts`` are the result's contact dicts (``position``, ``normal``, ``force`` and,
    for linearized cones, ``cone_edges``); an empty list draws the object alone.
    """
    size = object_spec.shape.size
    markers = [_object_marker(object_spec)]
    forces = [np.asarray(c["force"], dtype=float) for c in contacts]
    longest = max((np.linalg.norm(f) for f in forces), default=0.0)
    for i, contact in enumerate(contacts):
        point = np.asarray(contact["position"], dtype=float)
        normal = np.asarray(contact["normal"], dtype=float)
        markers.append(MarkerShape("contacts", i, "sphere", _COLORS["contacts"],
                                   position=tuple(point),
                                   scale=(CONTACT_DIAMETER * size,) * 3))
        markers.append(_arrow("normals", i, point, point + NORMAL_LENGTH * size * normal, size))
        cone = _cone_triangles(point, normal, friction_coefficient, CONE_HEIGHT * size,
                               contact.get("cone_edges"))
        if len(cone):
            markers.append(MarkerShape("cones", i, "triangles", _COLORS["cones"], points=cone))
        if longest > 0 and np.linalg.norm(forces[i]) > 0:
            end = point + LONGEST_FORCE * size * forces[i] / longest
            markers.append(_arrow("forces", i, point, end, size))
    return markers


def _object_marker(object_spec):
    shape = object_spec.shape
    pose = {"position": tuple(object_spec.pose.position),
            "orientation": tuple(object_spec.pose.orientation)}
    color = _COLORS["object"]
    if isinstance(shape, Sphere):
        return MarkerShape("object", 0, "sphere", color, scale=(2 * shape.radius,) * 3, **pose)
    if isinstance(shape, Ellipsoid):
        # rviz stretches its sphere along the local axes: an ellipsoid in the object frame.
        return MarkerShape("object", 0, "sphere", color, scale=tuple(2 * shape.semi_axes),
                           **pose)
    if isinstance(shape, Cylinder):
        return MarkerShape("object", 0, "cylinder", color,
                           scale=(2 * shape.radius, 2 * shape.radius, shape.height), **pose)
    if isinstance(shape, MeshSurface):  # the mesh itself, not the facets grasped on
        return MarkerShape("object", 0, "triangles", color,
                           points=shape.mesh_vertices[shape.mesh_faces].reshape(-1, 3), **pose)
    if isinstance(shape, (Polyhedron, FacetedSurface)):
        return MarkerShape("object", 0, "triangles", color, points=_facet_triangles(shape),
                           **pose)
    raise TypeError(f"no marker for shape {type(shape).__name__}")


def _facet_triangles(polyhedron):
    """Fan triangles of every hull facet; the polygons run counter-clockwise seen outside."""
    triangles = []
    for facet in polyhedron.facets:
        polygon = facet.polygon
        for k in range(1, len(polygon) - 1):
            triangles.extend((polygon[0], polygon[k], polygon[k + 1]))
    return np.array(triangles)


def _arrow(namespace, marker_id, start, end, size):
    shaft = SHAFT_DIAMETER * size
    return MarkerShape(namespace, marker_id, "arrow", _COLORS[namespace],
                       scale=(shaft, 2 * shaft, 3 * shaft), points=np.array([start, end]))


def _cone_triangles(apex, axis, mu, height, edges=None):
    """Side of the friction cone about ``axis``, cut at ``height`` along it.

    With ``edges`` (a linearized cone's unit edge vectors, in order about the axis) the
    pyramid they span; without, a circular cone of half-angle atan(mu). A frictionless
    cone is a ray and draws nothing.
    """
    if mu <= 0:
        return np.zeros((0, 3))
    axis = axis / np.linalg.norm(axis)
    if edges is None:
        # Any two unit vectors orthogonal to the axis span the cone's base circle.
        helper = np.eye(3)[np.argmin(np.abs(axis))]
        u = np.cross(axis, helper)
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        angles = 2 * np.pi * np.arange(CONE_SEGMENTS) / CONE_SEGMENTS
        rim = apex + height * (axis + mu * (np.outer(np.cos(angles), u)
                                            + np.outer(np.sin(angles), v)))
    else:
        edges = np.asarray(edges, dtype=float)
        edges /= np.linalg.norm(edges, axis=1, keepdims=True)
        # A unit edge of the cone of friction mu makes cos = 1 / sqrt(1 + mu^2) with the axis.
        rim = apex + height * np.sqrt(1 + mu**2) * edges
    following = np.roll(rim, -1, axis=0)
    return np.stack([np.broadcast_to(apex, rim.shape), rim, following], axis=1).reshape(-1, 3)
