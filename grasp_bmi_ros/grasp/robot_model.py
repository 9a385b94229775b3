"""Robot kinematic model from a URDF: joint records in the form of Fig. 6, FK, collisions.

Quaternions are unit (w, x, y, z) arrays, Hamilton convention, rotating vectors from the
child frame into the parent frame (``p_parent = R(q) p_child + t``), as in Eq. (18).
"""

import io
import math
import os
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from grasp_bmi_ros.errors import InputError
from grasp_bmi_ros.robots import SHIPPED_ROBOTS, shipped_robot_path

from .collision_elements import (describe_collisions, frozen, homogeneous, read_collisions,
                                 yourdfpy_xml)
from .mesh_paths import MeshPaths

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class Joint:
    """One URDF joint, with its motion rewritten about the z axis of an axis frame (Fig. 6).

    ``origin_xyz``/``origin_quat`` (w, x, y, z) give the joint frame in the parent link
    frame. ``axis`` is the unit joint axis in the joint frame. ``axis_frame_quat``
    (w, x, y, z) is the fixed rotation R_a with R_a z = axis, so that the child link frame
    is ``parent * origin * R_a * Rz(theta) * R_a^T`` (a translation along z instead of Rz
    for prismatic joints). Fixed joints carry axis z and R_a = identity. ``lower`` and
    ``upper`` are None for continuous and fixed joints. A mimic joint follows joint
    ``mimic``: value = ``multiplier`` * leader value + ``offset``.
    """

    name: str
    type: str
    parent: str
    child: str
    origin_xyz: np.ndarray
    origin_quat: np.ndarray
    axis: np.ndarray
    axis_frame_quat: np.ndarray
    lower: float | None
    upper: float | None
    mimic: str | None = None
    multiplier: float = 1.0
    offset: float = 0.0

    def transform(self, value=0.0):
        """Return the 4x4 transform parent link -> child link at joint value ``value``."""
        origin = Rotation.from_quat(self.origin_quat, scalar_first=True)
        axis_frame = homogeneous(Rotation.from_quat(self.axis_frame_quat, scalar_first=True))
        if self.type == "prismatic":
            motion = homogeneous(translation=value * _Z)
        elif self.type == "fixed":
            motion = np.eye(4)
        else:
            motion = homogeneous(Rotation.from_rotvec(value * _Z))
        # axis_frame is a pure rotation, so its transpose is its inverse.
        return homogeneous(origin, self.origin_xyz) @ axis_frame @ motion @ axis_frame.T


@dataclass(frozen=True, eq=False)
class Face:
    """A collision-box face in the link frame (Fig. 7).

    ``vertices`` (4, 3) run counter-clockwise seen from outside the box, so the right-hand
    rule over them gives ``normal``, the outward unit normal.
    """

    vertices: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Kinematic tree hanging from ``base_link``; ``joints`` are parents-first.

    ``collisions`` maps every link of the tree to its tuple of ``CollisionElement``
    (``collision_elements`` module); ``urdf_xml`` is the source, kept for the yourdfpy
    check. ``movable_joints`` are the actuated ones: mimic joints follow their leader and
    have no value of their own. ``meshes`` finds the files the URDF's meshes name.
    """

    name: str
    base_link: str
    joints: list
    collisions: dict
    urdf_xml: bytes
    meshes: MeshPaths = MeshPaths()

    def mesh_path(self, element):
        """Return the file of a mesh ``CollisionElement``; InputError naming link and URI."""
        return self.meshes.resolve(element.mesh_file,
                                   f"link {element.link!r} collision {element.index}")

    @property
    def collision_boxes(self):
        """{link: (size (3,), 4x4 box origin in the link frame)} of each link's first box."""
        boxes = {link: self.first_box(link) for link in self.collisions}
        return {link: (box.size, box.origin) for link, box in boxes.items() if box is not None}

    def collision_elements(self, link, field="robot.link"):
        """Return the link's ``CollisionElement`` tuple (empty when it has none)."""
        if link not in self.link_names:
            raise InputError(field, f"unknown link {link!r}; links: {self.link_names}")
        return self.collisions[link]

    def first_box(self, link, field="robot.link"):
        """Return the link's first box ``CollisionElement``, or None."""
        return next((e for e in self.collision_elements(link, field) if e.type == "box"),
                    None)

    def collision_element(self, link, index, field="robot.contact_faces"):
        """Return the link's ``index``-th collision element, or raise InputError."""
        elements = self.collision_elements(link, field)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or not 0 <= index < len(elements):
            raise InputError(field, f"link {link!r} has {len(elements)} collision elements "
                                    f"({describe_collisions(elements)}); no index {index!r}")
        return elements[index]

    @property
    def link_names(self):
        """Links of the tree, base first, each after its parent."""
        return [self.base_link] + [joint.child for joint in self.joints]

    @property
    def movable_joints(self):
        """Names of the actuated joints (neither fixed nor mimic), in tree order."""
        return [joint.name for joint in self.joints
                if joint.type != "fixed" and joint.mimic is None]

    @property
    def mimic_joints(self):
        """Return the mimic ``Joint`` records, in tree order."""
        return [joint for joint in self.joints if joint.mimic is not None]

    def joint_limits(self, overrides=None):
        """Return {movable joint: (lower, upper)}, (None, None) when continuous.

        ``overrides`` maps joint names to [lower, upper] and replaces their URDF limits.
        A leader's range is cut to where each of its mimic joints stays within its own
        limits (a linear map of the leader's value).
        """
        movable = set(self.movable_joints)
        limits = {j.name: (j.lower, j.upper) for j in self.joints if j.name in movable}
        field = "robot.joint_limits_override"
        if overrides is None:
            return self._mimic_limited(limits)
        if not isinstance(overrides, Mapping):
            raise InputError(field, f"expected {{joint: [lower, upper]}}, got {overrides!r}")
        for name, bounds in overrides.items():
            if name not in limits:
                raise InputError(field, f"unknown joint {name!r}; movable joints: {list(limits)}")
            try:
                lower, upper = (float(bound) for bound in bounds)
            except (TypeError, ValueError):
                raise InputError(
                    field, f"{name}: expected [lower, upper], got {bounds!r}") from None
            if not (math.isfinite(lower) and math.isfinite(upper)):
                raise InputError(field, f"{name}: limits must be finite, got {bounds!r}")
            if lower > upper:
                raise InputError(field, f"{name}: lower {lower} > upper {upper}")
            limits[name] = (lower, upper)
        return self._mimic_limited(limits)

    def _mimic_limited(self, limits):
        for joint in self.mimic_joints:
            if joint.lower is None or joint.multiplier == 0.0:
                continue
            ends = sorted((bound - joint.offset) / joint.multiplier
                          for bound in (joint.lower, joint.upper))
            lower, upper = limits[joint.mimic]
            lower = ends[0] if lower is None else max(lower, ends[0])
            upper = ends[1] if upper is None else min(upper, ends[1])
            if lower > upper:
                raise InputError("robot.joint_limits_override",
                                 f"{joint.mimic}: no value keeps its mimic joint "
                                 f"{joint.name!r} within [{joint.lower}, {joint.upper}]")
            limits[joint.mimic] = (lower, upper)
        return limits

    def mimic_values(self, values):
        """Return ``values`` (every movable joint) with each mimic joint's value added."""
        values = dict(values)
        for joint in self.mimic_joints:
            values[joint.name] = joint.multiplier * values[joint.mimic] + joint.offset
        return values

    def _joint_values(self, q):
        # Joints left out stay at zero, as in yourdfpy's default configuration.
        values = dict.fromkeys(self.movable_joints, 0.0)
        for name, value in (q or {}).items():
            if name not in values:
                raise InputError("q", f"unknown joint {name!r}; movable joints: {list(values)}")
            try:
                values[name] = float(value)
            except (TypeError, ValueError):
                raise InputError("q", f"{name}: expected a number, got {value!r}") from None
            if not math.isfinite(values[name]):
                raise InputError("q", f"{name}: joint value must be finite, got {value!r}")
        return values

    def forward_kinematics(self, q=None):
        """Return {link: 4x4 pose in the base frame} for joint values ``q`` (default 0)."""
        values = self.mimic_values(self._joint_values(q))
        poses = {self.base_link: np.eye(4)}
        for joint in self.joints:
            value = values.get(joint.name, 0.0)
            poses[joint.child] = poses[joint.parent] @ joint.transform(value)
        return poses

    def forward_kinematics_yourdfpy(self, q=None):
        """Return forward_kinematics computed by yourdfpy's scene graph (independent check).

        yourdfpy scales prismatic motion by the raw, unnormalised URDF axis; the two agree
        for URDFs with unit prismatic axes, as the URDF specification requires.
        """
        values = self._joint_values(q)
        urdf = self.yourdfpy_urdf()
        urdf.update_cfg(values)
        return {
            link: urdf.get_transform(frame_to=link, frame_from=self.base_link)
            for link in self.link_names
        }

    def yourdfpy_urdf(self, build_scene_graph=True):
        """Return the URDF loaded by yourdfpy (meshes never loaded), for independent FK."""
        import yourdfpy  # 1.3 s to import: only robot problems load it

        return yourdfpy.URDF.load(io.BytesIO(yourdfpy_xml(self.urdf_xml)),
                                  build_scene_graph=build_scene_graph, load_meshes=False,
                                  filename_handler=self.meshes)

    def collision_box(self, link, field="robot.link", index=None):
        """Return (size (3,), 4x4 box origin in the link frame) of a box of the link.

        The box is the link's ``index``-th collision element, or its first box.
        """
        if index is not None:
            box = self.collision_element(link, index, field)
            if box.type != "box":
                raise InputError(field, f"collision {index} of link {link!r} is a {box.type}, "
                                        "not a box: it has no faces")
        else:
            box = self.first_box(link, field)
            if box is None:
                elements = describe_collisions(self.collisions[link])
                raise InputError(field, f"link {link!r} has no box collision geometry "
                                        f"(collision elements: {elements}); pick one by "
                                        "its collision index or declare a pad")
        return box.size, box.origin

    def box_face(self, link, face, field="robot.contact_faces", index=None):
        """Return the ``face`` ("+x", ..., "-z" of the box frame) of a link's box, link frame.

        The box is the link's ``index``-th collision element, or its first box.
        """
        if face not in FACES:
            raise InputError(field, f"unknown face {face!r} of {link!r}; faces: {FACES}")
        size, origin = self.collision_box(link, field, index)
        k = "xyz".index(face[1])
        sign = 1.0 if face[0] == "+" else -1.0
        # (u, v, normal) must be right-handed for the corners to run counter-clockwise.
        u, v = ((k + 1) % 3, (k + 2) % 3) if sign > 0 else ((k + 2) % 3, (k + 1) % 3)
        half = np.asarray(size) / 2.0
        corners = []
        for cu, cv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            corner = np.zeros(3)
            corner[k], corner[u], corner[v] = sign * half[k], cu * half[u], cv * half[v]
            corners.append(corner)
        normal = np.zeros(3)
        normal[k] = sign
        vertices = np.array(corners) @ origin[:3, :3].T + origin[:3, 3]
        return Face(vertices=frozen(vertices), normal=frozen(origin[:3, :3] @ normal))

    def link_point_default(self, link, field="robot.link"):
        """Return the centre of the link's first box in the link frame, else its origin.

        The second element says which: "box centre" or "link origin".
        """
        box = self.first_box(link, field)
        if box is None:
            return frozen(np.zeros(3)), "link origin"
        return frozen(box.origin[:3, 3]), "box centre"


def _read_source(source):
    """Return (the URDF's XML bytes, its file's folder or None for XML text)."""
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return source.encode("utf-8"), None
    if isinstance(source, str) and source in SHIPPED_ROBOTS:
        path = shipped_robot_path(source)
        return path.read_bytes(), path.parent
    if not isinstance(source, (str, os.PathLike)):
        raise InputError("robot.urdf", f"expected a path, robot name or URDF XML, got {source!r}")
    path = pathlib.Path(source)
    if not path.is_file():
        raise InputError(
            "robot.urdf",
            f"{str(source)!r} is no URDF XML, shipped robot {SHIPPED_ROBOTS} or existing file",
        )
    return path.read_bytes(), path.resolve().parent


def _parse(xml, meshes):
    import yourdfpy  # 1.3 s to import: only robot problems load it
    from lxml import etree  # 50 ms: not for a plan without a robot

    # yourdfpy silently "recovers" broken XML, so check well-formedness first.
    try:
        root = etree.fromstring(xml)
    except etree.XMLSyntaxError as error:
        raise InputError("robot.urdf", f"not well-formed XML: {error}") from error
    if root.tag != "robot":
        raise InputError("robot.urdf", f"root element is <{root.tag}>, not <robot>")
    _refuse_xacro(root)
    try:
        # No scene graph yet: yourdfpy's base-link search crashes on kinematic loops.
        # A non-finite origin warns in yourdfpy's transforms; _joint_record refuses it.
        with np.errstate(invalid="ignore", over="ignore"):
            return yourdfpy.URDF.load(io.BytesIO(yourdfpy_xml(xml)), build_scene_graph=False,
                                      load_meshes=False, filename_handler=meshes)
    except (KeyError, AttributeError, TypeError, ValueError) as error:
        reason = f"not a valid URDF: {type(error).__name__}: {error}"
        raise InputError("robot.urdf", reason) from error


def _refuse_xacro(root):
    """Refuse an unexpanded xacro file, which yourdfpy reads as its literal links only.

    A xacro macro file (say robotiq_2f_85_gripper.urdf.xacro) is a <robot> whose links
    sit inside <xacro:...> elements; read as URDF it had none of them, and the error was
    then about an unknown contact link, not about the file. ${...} and $(...) count only
    in the links and joints: a <gazebo> or <ros2_control> attribute is not read.
    """
    for element in root.iter():
        if isinstance(element.tag, str) and element.tag.startswith("{") \
                and element.tag[1:].split("}")[0].endswith("/xacro"):
            raise InputError("robot.urdf", f"unexpanded xacro (<xacro:"
                                           f"{element.tag.split('}')[1]}> at line "
                                           f"{element.sourceline}): expand it first, "
                                           f"xacro FILE > robot.urdf")
    for part in root:
        if part.tag not in ("link", "joint"):
            continue
        for element in part.iter():
            for value in element.attrib.values():
                if "${" in value or "$(" in value:
                    raise InputError("robot.urdf", f"unexpanded xacro ({value!r} at line "
                                                   f"{element.sourceline}): expand it "
                                                   f"first, xacro FILE > robot.urdf")


def _tree(robot, base_link):
    """Return (base link, joints parents-first), refusing anything but a tree of known links."""
    links = [link.name for link in robot.links]
    for kind, names in (("link", links), ("joint", [j.name for j in robot.joints])):
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise InputError("robot.urdf", f"duplicate {kind} names {duplicates}")
    parent_joint = {}
    for joint in robot.joints:
        for end in (joint.parent, joint.child):
            if end not in links:
                raise InputError("robot.urdf", f"joint {joint.name!r}: unknown link {end!r}")
        if joint.child in parent_joint:
            raise InputError(
                "robot.urdf",
                f"kinematic loop: link {joint.child!r} is the child of joints "
                f"{parent_joint[joint.child].name!r} and {joint.name!r}",
            )
        parent_joint[joint.child] = joint
    children = {link: [] for link in links}
    for joint in robot.joints:
        children[joint.parent].append(joint)

    def descend(link):
        for joint in children[link]:
            yield joint
            yield from descend(joint.child)

    roots = [link for link in links if link not in parent_joint]
    reached = set(roots) | {j.child for root in roots for j in descend(root)}
    if len(reached) < len(links):
        looped = [link for link in links if link not in reached]
        raise InputError("robot.urdf", f"kinematic loop through links {looped}")
    if base_link is None:
        if len(roots) != 1:
            raise InputError("robot.base_link", f"several root links {roots}; name one")
        base_link = roots[0]
    elif base_link not in links:
        raise InputError("robot.base_link", f"unknown link {base_link!r}; links: {links}")
    return base_link, list(descend(base_link))


def _joint_record(joint):
    where = f"joint {joint.name!r}"
    if joint.type not in MOVABLE_TYPES + ("fixed",):
        raise InputError("robot.urdf", f"{where}: {joint.type} joints are not supported")
    origin = np.eye(4) if joint.origin is None else joint.origin
    if not np.all(np.isfinite(origin)):
        raise InputError("robot.urdf", f"{where}: <origin> xyz and rpy must be finite "
                                       "numbers")
    axis, lower, upper = _Z, None, None
    if joint.type in MOVABLE_TYPES:
        norm = np.linalg.norm(joint.axis)
        if not (np.all(np.isfinite(joint.axis)) and norm > 1e-9):
            raise InputError("robot.urdf", f"{where}: bad axis {joint.axis}")
        axis = joint.axis / norm
    if joint.type in ("revolute", "prismatic"):
        if joint.limit is None:
            raise InputError("robot.urdf", f"{where}: a {joint.type} joint needs a <limit>")
        # The URDF specification defaults missing bounds to 0.
        lower = 0.0 if joint.limit.lower is None else float(joint.limit.lower)
        upper = 0.0 if joint.limit.upper is None else float(joint.limit.upper)
        if lower > upper:
            raise InputError("robot.urdf", f"{where}: lower limit {lower} > upper {upper}")
    axis_frame, _ = Rotation.align_vectors([axis], [_Z])
    return Joint(
        name=joint.name,
        type=joint.type,
        parent=joint.parent,
        child=joint.child,
        origin_xyz=frozen(origin[:3, 3]),
        origin_quat=frozen(
            Rotation.from_matrix(origin[:3, :3]).as_quat(canonical=True, scalar_first=True)
        ),
        axis=frozen(axis),
        axis_frame_quat=frozen(axis_frame.as_quat(canonical=True, scalar_first=True)),
        lower=lower,
        upper=upper,
        **_mimic_fields(joint, where),
    )


def _mimic_fields(joint, where):
    if joint.mimic is None:
        return {}
    if joint.type == "fixed":
        raise InputError("robot.urdf", f"{where}: a fixed joint cannot mimic")
    multiplier, offset = float(joint.mimic.multiplier), float(joint.mimic.offset)
    if not (math.isfinite(multiplier) and math.isfinite(offset)):
        raise InputError("robot.urdf", f"{where}: mimic multiplier and offset must be finite")
    return {"mimic": joint.mimic.joint, "multiplier": multiplier, "offset": offset}


def _check_mimics(records):
    by_name = {record.name: record for record in records}
    for record in records:
        if record.mimic is None:
            continue
        leader = by_name.get(record.mimic)
        where = f"joint {record.name!r}"
        if leader is None:
            raise InputError("robot.urdf", f"{where} mimics {record.mimic!r}, which is no "
                                           "joint of the tree below the base link")
        if leader.type == "fixed" or leader.mimic is not None:
            kind = "a fixed joint" if leader.type == "fixed" else "a mimic joint itself"
            raise InputError("robot.urdf", f"{where} mimics {leader.name!r}, {kind}")


def load_robot(source, base_link=None, package_paths=None):
    """Load a RobotModel from a URDF file path, a shipped robot name, or URDF XML text.

    The tree below ``base_link`` (default: the single root link) is kept. Meshes are never
    loaded; ``package_paths`` ({NAME: folder}, ``mesh_paths.package_paths``) is where
    the package:// meshes it names are found first. Malformed XML, unknown links,
    kinematic loops, planar and floating joints and mimic joints of joints outside the
    tree below the base raise InputError.
    """
    xml, urdf_dir = _read_source(source)
    meshes = MeshPaths(dict(package_paths or {}), urdf_dir)
    robot = _parse(xml, meshes).robot
    base_link, joints = _tree(robot, base_link)
    records = [_joint_record(joint) for joint in joints]
    _check_mimics(records)
    tree_links = [base_link] + [joint.child for joint in joints]
    return RobotModel(
        name=robot.name,
        base_link=base_link,
        joints=records,
        collisions=read_collisions(xml, tree_links),
        urdf_xml=xml,
        meshes=meshes,
    )
