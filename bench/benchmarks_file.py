"""BENCHMARKS.md holds one section per benchmark; each benchmark rewrites only its own.

Also what every section says about where it ran: the machine, the versions, the tree.
"""

import os
import platform
import subprocess
from pathlib import Path

import clarabel
import numpy as np


def write_section(path, name, body):
    """Replace (or append) the section between ``<!-- name:begin/end -->`` in ``path``."""
    path = Path(path)
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    section = f"{begin}\n{body.strip()}\n{end}"
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + section + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(text)


def cpu_model():
    """Return the CPU's model name (/proc/cpuinfo), or what ``platform`` knows of it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_text(root):
    """Return CPU, cores, OS, Python, clarabel and numpy versions, and the git tree of root."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"],
                               capture_output=True, text=True, check=True).stdout.strip()
        commit += " + uncommitted changes" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "?"
    return (f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()} "
            f"{platform.release()}, Python {platform.python_version()}, clarabel "
            f"{clarabel.__version__}, numpy {np.__version__}; tree {commit}")
