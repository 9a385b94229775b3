"""The node's object topics' messages read into the problem schema's object dicts."""

from geometry_msgs.msg import Point
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField
from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.node_objects import cloud_object, cloud_points, mesh_object, primitive_object
from grasp_bmi_ros.planner import problem_from_dict

POINTS = np.array([[0.1, -0.2, 0.3], [np.nan, np.nan, np.nan], [1.5, 2.5, -3.5],
                   [0.0, np.nan, 1.0], [-0.25, 0.125, 4.0], [7.0, 8.0, 9.0]])


def _cloud(points, dtype, offsets, point_step, height=1, row_padding=0, big_endian=False,
           extra=()):
    """Return a PointCloud2 of ``points`` laid out as asked, the gaps filled with 0xAB."""
    order = ">" if big_endian else "<"
    width = len(points) // height
    row_step = width * point_step + row_padding
    data = bytearray(b"\xab" * (row_step * height))
    for k, point in enumerate(points):
        row, column = divmod(k, width)
        start = row * row_step + column * point_step
        for value, offset in zip(point, offsets):
            data[start + offset:start + offset + np.dtype(dtype).itemsize] = \
                np.array(value, dtype=order + dtype).tobytes()
    datatype = {"f4": PointField.FLOAT32, "f8": PointField.FLOAT64}[dtype]
    fields = [PointField(name=name, offset=offset, datatype=datatype, count=1)
              for name, offset in zip("xyz", offsets)] + list(extra)
    message = PointCloud2(height=height, width=width, fields=fields, is_bigendian=big_endian,
                          point_step=point_step, row_step=row_step, data=bytes(data),
                          is_dense=False)
    message.header.frame_id = "camera"
    return message


VALID = POINTS[np.all(np.isfinite(POINTS), axis=1)]


@pytest.mark.parametrize("layout", [
    {"dtype": "f4", "offsets": (0, 4, 8), "point_step": 16},  # the usual x y z + padding
    {"dtype": "f4", "offsets": (8, 0, 4), "point_step": 32, "height": 2, "row_padding": 8,
     "extra": [PointField(name="rgb", offset=12, datatype=PointField.UINT32, count=1)]},
    {"dtype": "f8", "offsets": (0, 8, 16), "point_step": 24, "big_endian": True},
    {"dtype": "f8", "offsets": (16, 24, 0), "point_step": 40, "height": 3},
])
def test_cloud_points_reads_any_float_layout_and_skips_nan_points(layout):
    points = cloud_points(_cloud(POINTS, **layout))
    tolerance = 1e-7 if layout["dtype"] == "f4" else 0.0
    np.testing.assert_allclose(points, VALID, rtol=tolerance)


def test_a_cloud_is_a_point_cloud_object_in_its_header_frame():
    obj = cloud_object(_cloud(POINTS, "f4", (0, 4, 8), 16))
    assert obj["type"] == "point_cloud" and obj["frame_id"] == "camera"
    assert obj["position"] == [0.0, 0.0, 0.0] and obj["orientation"] == [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(obj["points"], VALID, rtol=1e-7)


def _without_z():
    message = _cloud(POINTS, "f4", (0, 4, 8), 16)
    message.fields = message.fields[:2]
    return message


def _integer_z():
    message = _cloud(POINTS, "f4", (0, 4, 8), 16)
    message.fields[2].datatype = PointField.INT32
    return message


def _short_data():
    message = _cloud(POINTS, "f4", (0, 4, 8), 16)
    message.data = message.data[:-1]
    return message


def _no_frame():
    message = _cloud(POINTS, "f4", (0, 4, 8), 16)
    message.header.frame_id = ""
    return message


def _all_nan():
    return _cloud(np.full((4, 3), np.nan), "f4", (0, 4, 8), 16)


@pytest.mark.parametrize("make, field, reason", [
    (_without_z, "~/object_cloud.fields", "has no z field"),
    (_integer_z, "~/object_cloud.fields", "field z must be one float32 or float64"),
    (_short_data, "~/object_cloud.data", "do not hold 1 rows of 6 points"),
    (_no_frame, "~/object_cloud.header.frame_id", "is empty"),
    (_all_nan, "~/object_cloud.data", "has no valid point among 4"),
])
def test_a_cloud_that_cannot_be_read_is_refused_naming_the_field(make, field, reason):
    with pytest.raises(InputError) as raised:
        cloud_object(make())
    assert raised.value.field == field and reason in raised.value.reason


def test_a_point_step_too_small_for_the_fields_is_refused():
    message = PointCloud2(height=1, width=1, point_step=8, row_step=8, data=bytes(8), fields=[
        PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32, count=1)
        for k, n in enumerate("xyz")])
    message.header.frame_id = "camera"
    with pytest.raises(InputError, match="cannot hold the x, y, z fields"):
        cloud_object(message)


def test_a_mesh_message_is_an_inline_mesh_without_a_pose():
    message = Mesh(vertices=[Point(x=0.0, y=0.0, z=0.0), Point(x=1.0, y=0.0, z=0.0),
                             Point(x=0.0, y=1.0, z=0.0), Point(x=0.0, y=0.0, z=1.0)],
                   triangles=[MeshTriangle(vertex_indices=t)
                              for t in ((0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3))])
    assert mesh_object(message) == {
        "type": "mesh", "vertices": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                                     [0.0, 0.0, 1.0]],
        "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}
    with pytest.raises(InputError, match="a mesh needs both"):
        mesh_object(Mesh(vertices=message.vertices))


def test_primitives_are_the_schemas_sphere_cylinder_and_box_polyhedron():
    sphere = primitive_object(SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[0.05]))
    assert sphere == {"type": "sphere", "radius": 0.05}
    cylinder = primitive_object(SolidPrimitive(type=SolidPrimitive.CYLINDER,
                                               dimensions=[0.2, 0.03]))
    assert cylinder == {"type": "cylinder", "radius": 0.03, "height": 0.2}
    box = primitive_object(SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.1, 0.2, 0.4]))
    assert box["type"] == "polyhedron"
    corners = np.array(box["vertices"])
    assert len(corners) == 8 and len({tuple(c) for c in corners.tolist()}) == 8
    np.testing.assert_allclose(corners.min(axis=0), [-0.05, -0.1, -0.2])
    np.testing.assert_allclose(corners.max(axis=0), [0.05, 0.1, 0.2])
    for obj in (sphere, cylinder, box):
        problem = problem_from_dict({"object": obj})
        assert problem.object.type == obj["type"]


@pytest.mark.parametrize("kind, dimensions, reason", [
    (SolidPrimitive.CONE, [0.1, 0.05], "CONE is not supported"),
    (SolidPrimitive.PRISM, [0.1], "PRISM is not supported"),
    (SolidPrimitive.SPHERE, [], "[radius] needed"),
    (SolidPrimitive.CYLINDER, [0.1], "[height, radius] needed"),
    (SolidPrimitive.BOX, [0.1, 0.0, 0.1], "box sizes must be positive"),
])
def test_other_primitives_are_refused_with_the_reason(kind, dimensions, reason):
    with pytest.raises(InputError) as raised:
        primitive_object(SolidPrimitive(type=kind, dimensions=dimensions))
    assert raised.value.field.startswith("~/object_primitive.")
    assert reason in raised.value.reason
