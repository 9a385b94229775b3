"""Where the meshes a URDF names are: package://, file:// and paths relative to the URDF.

Third-party URDFs name meshes ``package://NAME/rel/path`` (ROS packages) or relative to
the URDF file. A ``package://`` URI is looked up, in this order, in

1. ``robot.package_paths`` ({NAME: DIR}: DIR is the package's folder),
2. ``AMENT_PREFIX_PATH`` (``<prefix>/share/NAME``, an installed ROS 2 package) and
   ``ROS_PACKAGE_PATH`` (an entry that is the folder NAME, or holds it directly, or one
   folder down with a package.xml, as in a source checkout of several packages),
3. the folders above the URDF file: one named NAME holding a package.xml, or holding a
   folder NAME with a package.xml (a package, or a workspace's src/, being checked out).

``file://PATH`` and plain paths are absolute, or relative to the URDF file's folder. A
URDF given as text (the node's robot_description) has no folder: only 1 and 2 apply.
``MeshPaths`` is a yourdfpy ``filename_handler``, so yourdfpy resolves the same files.
"""

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError

PACKAGE = "package://"
FILE = "file://"


def package_paths(value, base_dir=None, name="robot.package_paths"):
    """Validate {NAME: DIR} (or a list of "NAME=DIR" strings) into {str: Path}.

    A relative DIR is relative to ``base_dir`` (the problem file's folder) when given.
    """
    if isinstance(value, (list, tuple)):
        pairs = {}
        for entry in value:
            if not isinstance(entry, str) or "=" not in entry:
                raise InputError(name, f"entries must be 'NAME=DIR', got {entry!r}")
            key, _, folder = entry.partition("=")
            pairs[key.strip()] = folder.strip()
        value = pairs
    if not isinstance(value, dict):
        raise InputError(name, f"must map package names to folders, got {value!r}")
    paths = {}
    for key, folder in value.items():
        if not isinstance(key, str) or not key or "/" in key:
            raise InputError(name, f"{key!r} is not a package name")
        if not isinstance(folder, (str, os.PathLike)) or not str(folder):
            raise InputError(f"{name}.{key}", f"must be a folder, got {folder!r}")
        path = Path(folder) if base_dir is None else Path(base_dir) / folder
        if not path.is_dir():
            raise InputError(f"{name}.{key}", f"{str(path)!r} is not an existing folder")
        paths[key] = path.resolve()
    return paths


def _environment_folders(name):
    """Yield the package folders AMENT_PREFIX_PATH and ROS_PACKAGE_PATH offer for ``name``."""
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        yield Path(prefix) / "share" / name
    for entry in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        entry = Path(entry)
        yield entry if entry.name == name else entry / name
        if entry.is_dir():
            yield from sorted(folder for folder in entry.glob(f"*/{name}")
                              if (folder / "package.xml").is_file())


def _checkout_folders(name, start):
    """Yield the folders above ``start`` that are the package ``name`` (with package.xml)."""
    for folder in (start, *start.parents):
        for candidate in ((folder,) if folder.name == name else ()) + (folder / name,):
            if (candidate / "package.xml").is_file():
                yield candidate


@dataclass(frozen=True)
class MeshPaths:
    """Resolves a URDF's mesh file names; ``urdf_dir`` is None for a URDF given as text."""

    packages: dict = field(default_factory=dict)  # {NAME: Path}
    urdf_dir: Path = None

    def package_folder(self, name):
        """Return the folder of package ``name``, or None (order: the module's 1-3)."""
        if name in self.packages:
            return self.packages[name]
        found = (folder for folder in _environment_folders(name) if folder.is_dir())
        if self.urdf_dir is not None:
            found = (*found, *_checkout_folders(name, self.urdf_dir))
        return next(iter(found), None)

    def candidate(self, uri):
        """Return (the file ``uri`` names, or None, why not); the file may not exist."""
        if uri.startswith(PACKAGE):
            name, _, rest = uri[len(PACKAGE):].partition("/")
            folder = self.package_folder(name)
            if folder is None:
                where = "robot.package_paths, AMENT_PREFIX_PATH, ROS_PACKAGE_PATH"
                where += " or the folders above the URDF file" if self.urdf_dir is not None \
                    else " (the URDF is text, not a file: no folder above it is searched)"
                return None, f"package {name!r} is in none of {where}"
            return folder / rest, f"package {name!r} is {folder}"
        scheme, separator, _ = uri.partition("://")
        if separator and not uri.startswith(FILE):
            return None, f"{scheme}:// is not read (package:// and file:// are)"
        path = Path(uri[len(FILE):] if uri.startswith(FILE) else uri)
        if path.is_absolute():
            return path, "absolute path"
        if self.urdf_dir is None:
            return None, ("a relative path, and the URDF is text, not a file: give it as "
                          "package:// or an absolute path")
        return self.urdf_dir / path, f"relative to {self.urdf_dir}"

    def __call__(self, fname):
        """Return the resolved file, or ``fname`` itself: a yourdfpy filename_handler."""
        path, _ = self.candidate(fname)
        return str(path) if path is not None and path.is_file() else fname

    def resolve(self, uri, where, field_name="robot.urdf"):
        """Return the existing file ``uri`` names; InputError naming ``where`` if none."""
        if not isinstance(uri, str) or not uri:
            raise InputError(field_name, f"{where}: mesh without a filename")
        path, why = self.candidate(uri)
        if path is None or not path.is_file():
            if uri.startswith(PACKAGE):
                field_name = "robot.package_paths"
            missing = "" if path is None else f"no file {path}: "
            raise InputError(field_name, f"{where}: mesh {uri!r} not found: {missing}{why}")
        return path
