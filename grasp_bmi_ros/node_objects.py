"""The node's object topics, read into the problem schema's object dicts.

``~/object_cloud`` (sensor_msgs/PointCloud2) becomes ``{type: point_cloud, points}`` in
the cloud's own frame (header.frame_id, identity pose); ``~/object_mesh``
(shape_msgs/Mesh) becomes ``{type: mesh, vertices, faces}`` and ``~/object_primitive``
(shape_msgs/SolidPrimitive) a sphere, a cylinder or, for a box, the polyhedron of its 8
corners. Mesh and SolidPrimitive carry no header, so those dicts have no pose: the node
adds its ``object.*`` pose parameters. Messages are only read here, never published, so
this module needs the message types' constants but not rclpy. Every reason a message
cannot be an object raises ``InputError`` naming the topic and the message field.
"""

import numpy as np
from sensor_msgs.msg import PointField
from shape_msgs.msg import SolidPrimitive

from .errors import InputError

CLOUD_TOPIC = "~/object_cloud"
MESH_TOPIC = "~/object_mesh"
PRIMITIVE_TOPIC = "~/object_primitive"
_FLOAT_FORMATS = {PointField.FLOAT32: "f4", PointField.FLOAT64: "f8"}
IDENTITY_POSE = {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]}


def cloud_points(message):
    """Return the x, y, z of every valid point of a PointCloud2, as an (n, 3) array.

    Any layout with float32 or float64 x, y and z fields is read (other fields, padding,
    either byte order, organised or not). Points with a NaN (or infinite) coordinate are
    skipped: PointCloud2 marks invalid points, a depth camera's missing returns, by NaN.
    """
    fields = {f.name: f for f in message.fields}
    missing = [axis for axis in "xyz" if axis not in fields]
    if missing:
        raise InputError(f"{CLOUD_TOPIC}.fields", f"has no {', '.join(missing)} field: "
                         "the cloud needs float32 or float64 x, y and z")
    order = ">" if message.is_bigendian else "<"
    formats = []
    for axis in "xyz":
        axis_field = fields[axis]
        if axis_field.datatype not in _FLOAT_FORMATS or axis_field.count != 1:
            raise InputError(f"{CLOUD_TOPIC}.fields", f"field {axis} must be one float32 or "
                             f"float64, got datatype {axis_field.datatype} x "
                             f"{axis_field.count}")
        formats.append(order + _FLOAT_FORMATS[axis_field.datatype])
    step, width, height = message.point_step, message.width, message.height
    if any(fields[a].offset + np.dtype(f).itemsize > step for a, f in zip("xyz", formats)):
        raise InputError(f"{CLOUD_TOPIC}.point_step", f"{step} bytes cannot hold the x, y, "
                         "z fields at their offsets")
    if message.row_step < width * step or len(message.data) < message.row_step * height:
        raise InputError(f"{CLOUD_TOPIC}.data", f"{len(message.data)} bytes do not hold "
                         f"{height} rows of {width} points ({message.row_step} bytes a row)")
    layout = np.dtype({"names": list("xyz"), "formats": formats,
                       "offsets": [fields[a].offset for a in "xyz"], "itemsize": step})
    raw = np.frombuffer(message.data, dtype=np.uint8, count=message.row_step * height)
    # Rows may end in padding (row_step > width * point_step): cut it before the view.
    rows = np.ascontiguousarray(raw.reshape(height, message.row_step)[:, :width * step])
    records = rows.reshape(-1).view(layout)
    points = np.stack([records[a].astype(float) for a in "xyz"], axis=1)
    return points[np.all(np.isfinite(points), axis=1)]


def cloud_object(message):
    """Return the point_cloud object dict of a PointCloud2, posed in its header's frame."""
    frame = message.header.frame_id
    if not frame:
        raise InputError(f"{CLOUD_TOPIC}.header.frame_id", "is empty: the frame the points "
                         "are in is needed")
    points = cloud_points(message)
    if len(points) == 0:
        raise InputError(f"{CLOUD_TOPIC}.data", f"has no valid point among "
                         f"{message.width * message.height} (all NaN)")
    return {"type": "point_cloud", "points": points.tolist(), "frame_id": frame,
            **IDENTITY_POSE}


def mesh_object(message):
    """Return the inline mesh object dict of a shape_msgs/Mesh (no pose: it has no header)."""
    vertices = [[p.x, p.y, p.z] for p in message.vertices]
    faces = [[int(i) for i in triangle.vertex_indices] for triangle in message.triangles]
    if not vertices or not faces:
        raise InputError(f"{MESH_TOPIC}.triangles", f"{len(vertices)} vertices and "
                         f"{len(faces)} triangles: a mesh needs both")
    return {"type": "mesh", "vertices": vertices, "faces": faces}


def primitive_object(message):
    """Return the object dict of a SolidPrimitive (no pose: it has no header).

    Sphere and cylinder (about z, centred, like ours) map one to one; a box is the
    polyhedron of its 8 corners. Cones and prisms are refused: the planner has no shape
    for them.
    """
    dims = list(message.dimensions)
    kind = message.type

    def needs(count, names):
        if len(dims) < count:
            raise InputError(f"{PRIMITIVE_TOPIC}.dimensions", f"{names} needed, got {dims}")

    if kind == SolidPrimitive.SPHERE:
        needs(1, "[radius]")
        return {"type": "sphere", "radius": dims[SolidPrimitive.SPHERE_RADIUS]}
    if kind == SolidPrimitive.CYLINDER:
        needs(2, "[height, radius]")
        return {"type": "cylinder", "radius": dims[SolidPrimitive.CYLINDER_RADIUS],
                "height": dims[SolidPrimitive.CYLINDER_HEIGHT]}
    if kind == SolidPrimitive.BOX:
        needs(3, "[x, y, z] sizes")
        if min(dims[:3]) <= 0:
            raise InputError(f"{PRIMITIVE_TOPIC}.dimensions", f"box sizes must be positive, "
                             f"got {dims[:3]}")
        half = [dims[axis] / 2 for axis in (SolidPrimitive.BOX_X, SolidPrimitive.BOX_Y,
                                            SolidPrimitive.BOX_Z)]
        return {"type": "polyhedron", "vertices": [[sx * half[0], sy * half[1], sz * half[2]]
                                                   for sx in (-1, 1) for sy in (-1, 1)
                                                   for sz in (-1, 1)]}
    names = {SolidPrimitive.CONE: "CONE", SolidPrimitive.PRISM: "PRISM"}
    raise InputError(f"{PRIMITIVE_TOPIC}.type", f"{names.get(kind, kind)} is not supported: "
                     "send a SPHERE, a CYLINDER or a BOX (or the shape as ~/object_mesh)")


# The object type each topic's messages become (a primitive's depends on the message).
TOPIC_TYPES = {CLOUD_TOPIC: "point_cloud", MESH_TOPIC: "mesh"}
CONVERTERS = {CLOUD_TOPIC: cloud_object, MESH_TOPIC: mesh_object,
              PRIMITIVE_TOPIC: primitive_object}
