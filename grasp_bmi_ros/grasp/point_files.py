"""Point cloud files: PLY, PCD (ascii or binary), XYZ/CSV/TXT and NPY, read to (n, 3)."""

import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError
from .mesh_surface import _check_file


def read_points(path, field="object.points_file"):
    """(n, 3) points of a PLY, PCD (ascii or binary), XYZ/CSV/TXT or NPY file."""
    path = Path(path)
    _check_file(path, field)
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            points = np.load(path, allow_pickle=False)
        elif suffix == ".pcd":
            points = _read_pcd(path.read_bytes())
        elif suffix == ".ply":
            import trimesh

            points = np.asarray(trimesh.load(path).vertices)
        elif suffix in (".xyz", ".csv", ".txt"):
            points = _read_table(path.read_text())
        else:
            raise InputError(field, f"unknown point format {suffix!r} "
                             "(use .ply, .pcd, .xyz, .csv, .txt or .npy)")
    except InputError:
        raise
    except Exception as error:  # numpy, trimesh and the PCD parser raise many types
        raise InputError(field, f"cannot read {path}: {error}") from None
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise InputError(field, f"{path} must hold (n, 3) points, got shape {points.shape}")
    return points[:, :3].astype(float)


def _read_table(text):
    """x, y, z columns of a text table: delimiter ',', ';' or blanks, optional header line.

    Exported clouds often start with a header (pandas' "x,y,z", CloudCompare's "//X,Y,Z",
    "intensity,x,y,z"), which numpy refused as a number: its x, y, z names pick the
    columns; a table without them has x, y, z first. The header is the line just above
    the first row of numbers, or above the "#" comments just above it, that names x, y
    and z, and the delimiter is that row's (not a comment's above it, "# exported by foo,
    v1.2"); a trailing one ("1,2,3,", as some exporters write) ends the row, it is no
    empty column.
    """
    lines = [line for line in text.splitlines() if line.strip()]
    first = next((i for i, line in enumerate(lines) if _is_row(line)), len(lines))
    row = lines[first] if first < len(lines) else ""
    # ';' first: European CSV writes decimal commas inside ';'-delimited rows.
    delimiter = next((d for d in (";", ",") if d in row), None)
    columns = [0, 1, 2]
    for line in reversed(lines[:first]):  # up through the "#" comments above the rows
        names = [word.strip().lower() for word in line.lstrip("/# ").split(delimiter)]
        if {"x", "y", "z"} <= set(names):
            columns = [names.index(axis) for axis in "xyz"]
            break
        if not line.startswith("#"):
            break
    rows = [line.rstrip().rstrip(delimiter) for line in lines[first:]] if delimiter \
        else lines[first:]
    with warnings.catch_warnings():  # a header alone: "no data", refused by the caller
        warnings.simplefilter("ignore", UserWarning)
        table = np.loadtxt(rows, delimiter=delimiter, ndmin=2)
    if columns != [0, 1, 2] and len(table) and table.shape[1] <= max(columns):
        raise ValueError(f"its header puts x, y, z in columns {[c + 1 for c in columns]} "
                         f"but its rows have {table.shape[1]}")
    return table[:, columns] if table.shape[1] > max(columns) else table


def _is_row(line):
    """Say whether a table line starts with a number (nan too: organised clouds' holes)."""
    word = line.replace(",", " ").replace(";", " ").split()[0]
    try:
        float(word)
    except ValueError:
        return False
    return True


def _read_pcd(data):
    """x, y, z of a PCD file (DATA ascii or binary; binary_compressed is refused)."""
    header, rest = {}, data
    while True:
        line, _, rest = rest.partition(b"\n")
        words = line.decode("ascii", "replace").split()
        if words and not words[0].startswith("#"):
            header[words[0].upper()] = words[1:]
        if not rest or (words and words[0].upper() == "DATA"):
            break
    fields, sizes = header.get("FIELDS", []), [int(s) for s in header.get("SIZE", [])]
    types, counts = header.get("TYPE", []), [int(c) for c in header.get("COUNT", ["1"] * 99)]
    if not {"x", "y", "z"} <= set(fields) or len(sizes) != len(fields):
        raise ValueError("PCD header needs FIELDS with x y z and one SIZE per field")
    count = int(header.get("POINTS", header.get("WIDTH", ["0"]))[0])
    mode = header.get("DATA", [""])[0]
    columns = [fields.index(axis) for axis in "xyz"]
    if mode == "ascii":
        table = np.loadtxt(rest.decode("ascii").splitlines(), ndmin=2)
        offsets = np.cumsum([0] + counts[:len(fields)])[:-1]
        return table[:, [offsets[c] for c in columns]]
    if mode != "binary":
        raise ValueError(f"PCD DATA {mode!r} is not supported (use ascii or binary)")
    kinds = {"F": "f", "I": "i", "U": "u"}
    dtype = np.dtype([(name, f"<{kinds[t]}{s}", (n,)) for name, t, s, n in
                      zip(fields, types, sizes, counts[:len(fields)])])
    records = np.frombuffer(rest, dtype=dtype, count=count)
    return np.column_stack([records[axis][:, 0] for axis in "xyz"]).astype(float)
