"""The collision elements of URDF links, read from the XML without loading any mesh.

yourdfpy refuses geometry that URDF 1.0 does not define, such as the <capsule> that
Gazebo and drake write, so the elements are read here, in URDF order (their indices are
what ``collision: K`` of a contact names), and yourdfpy gets capsules as cylinders.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.errors import InputError

COLLISION_TYPES = ("box", "sphere", "cylinder", "capsule", "mesh")


def frozen(values):
    """Return ``values`` as a read-only float array (records stay frozen)."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


def homogeneous(rotation=None, translation=None):
    """Return the 4x4 transform of a scipy Rotation and a translation (either optional)."""
    matrix = np.eye(4)
    if rotation is not None:
        matrix[:3, :3] = rotation.as_matrix()
    if translation is not None:
        matrix[:3, 3] = translation
    return matrix


@dataclass(frozen=True, eq=False)
class CollisionElement:
    """The ``index``-th (0-based) <collision> of ``link``, in URDF order.

    ``type`` is one of COLLISION_TYPES (or the unknown tag, refused where it is used);
    ``origin`` is the 4x4 pose of the geometry in the link frame. Boxes have ``size``;
    spheres, cylinders and capsules ``radius``; cylinders and capsules ``length`` (of the
    cylindrical part, along the geometry's z axis); meshes ``mesh_file`` (as written in the
    URDF, package:// unresolved) and ``mesh_scale`` (3,).
    """

    link: str
    index: int
    type: str
    origin: np.ndarray
    size: np.ndarray = None
    radius: float = None
    length: float = None
    mesh_file: str = None
    mesh_scale: np.ndarray = None


def describe_collisions(elements):
    """'0 box, 1 mesh' for error messages; 'none' for a link without collisions."""
    return ", ".join(f"{e.index} {e.type}" for e in elements) or "none"


def yourdfpy_xml(xml):
    """Return the URDF with <capsule> geometry read as <cylinder>.

    yourdfpy refuses capsules, and geometry plays no part in its forward kinematics.
    """
    if b"capsule" not in xml:
        return xml
    from lxml import etree  # 50 ms to import: not for a plan without a robot

    root = etree.fromstring(xml)
    for capsule in root.iter("capsule"):
        capsule.tag = "cylinder"
    return etree.tostring(root)


def _numbers(text, count, where):
    try:
        values = np.array([float(v) for v in (text or "").split()])
    except ValueError:
        values = np.array([])
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise InputError("robot.urdf", f"{where}: expected {count} numbers, got {text!r}")
    return values


def _collision_element(link_name, index, element):
    where = f"link {link_name!r} collision {index}"
    origin = np.eye(4)
    origin_element = element.find("origin")
    if origin_element is not None:
        xyz = _numbers(origin_element.get("xyz", "0 0 0"), 3, where + " origin xyz")
        rpy = _numbers(origin_element.get("rpy", "0 0 0"), 3, where + " origin rpy")
        origin = homogeneous(Rotation.from_euler("xyz", rpy), xyz)
    geometry = element.find("geometry")
    shapes = [] if geometry is None else [c for c in geometry if isinstance(c.tag, str)]
    if not shapes:
        return CollisionElement(link_name, index, "empty", frozen(origin))
    shape = shapes[0]
    fields = {}
    if shape.tag == "box":
        fields["size"] = frozen(_numbers(shape.get("size"), 3, where + " box size"))
        positive = fields["size"]
    elif shape.tag in ("sphere", "cylinder", "capsule"):
        fields["radius"] = float(_numbers(shape.get("radius"), 1, where + " radius")[0])
        positive = [fields["radius"]]
        if shape.tag != "sphere":
            fields["length"] = float(_numbers(shape.get("length"), 1, where + " length")[0])
            positive.append(fields["length"])
    elif shape.tag == "mesh":
        fields["mesh_file"] = shape.get("filename")
        fields["mesh_scale"] = frozen(_numbers(shape.get("scale", "1 1 1"), 3,
                                               where + " mesh scale"))
        positive = fields["mesh_scale"]
    else:
        positive = [1.0]
    if not np.all(np.asarray(positive) > 0):
        raise InputError("robot.urdf", f"{where}: {shape.tag} dimensions must be positive")
    return CollisionElement(link_name, index, shape.tag, frozen(origin), **fields)


def read_collisions(xml, links):
    """Return every <collision> of ``links`` in URDF order, read from the XML itself.

    yourdfpy refuses geometry it does not know, such as capsules.
    """
    from lxml import etree  # 50 ms to import: not for a plan without a robot

    root = etree.fromstring(xml)
    found = {link: () for link in links}
    for element in root.findall("link"):
        name = element.get("name")
        if name in found:
            found[name] = tuple(_collision_element(name, k, c)
                                for k, c in enumerate(element.findall("collision")))
    return found
