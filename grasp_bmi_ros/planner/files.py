"""Reading problem files (YAML); paths inside them are relative to the file.

``StrictLoader`` is PyYAML's safe loader with two changes, for every problem file:
a key given twice in one mapping is an error (PyYAML keeps the last one silently), and
numbers such as ``1e-3`` are floats as in YAML 1.2 (YAML 1.1 wants ``1.0e-3`` and reads
``1e-3`` as a string).
"""

import re
from pathlib import Path
from typing import Any

import yaml

from ..errors import InputError
from .schema import Problem, problem_from_dict


class StrictLoader(yaml.SafeLoader):
    """Safe YAML loader that refuses duplicate keys and reads 1e-3 as a number."""


StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def load_yaml(text: str, what: str) -> Any:
    """Parse YAML ``text`` with ``StrictLoader``; errors are InputErrors of ``what``."""
    loader = None
    try:
        loader = StrictLoader(text)  # its reader refuses control characters already
        node = loader.get_single_node()
        if node is None:
            return None
        _refuse_duplicates(node, "")
        return loader.construct_document(node)
    except yaml.YAMLError as error:
        raise InputError(what, f"is not valid YAML: {error}".splitlines()[0]) from None
    finally:
        if loader is not None:
            loader.dispose()


def _refuse_duplicates(node, prefix):
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for key, value in node.value:
            name = key.value if isinstance(key, yaml.ScalarNode) else str(key.value)
            if name in seen:
                line = key.start_mark.line + 1
                raise InputError(f"{prefix}{name}", f"is given twice (line {line})")
            seen.add(name)
            _refuse_duplicates(value, f"{prefix}{name}.")
    elif isinstance(node, yaml.SequenceNode):
        for k, item in enumerate(node.value):
            _refuse_duplicates(item, f"{prefix.rstrip('.')}[{k}].")


def load_problem(path: str | Path) -> Problem:
    """Parse and validate a problem YAML file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as error:
        raise InputError("problem", f"cannot read {path}: {error.strerror or error}") from None
    except UnicodeDecodeError:
        raise InputError("problem", f"{path} is not a text file (not UTF-8): a problem "
                         "file is YAML") from None
    data = load_yaml(text, "problem")
    if isinstance(data, dict) and any(isinstance(v, dict) and "ros__parameters" in v
                                      for v in data.values()):
        raise InputError("problem", f"{path} is a ROS 2 parameters file (for the node's "
                         "--params-file), not a problem file: see config/sphere.yaml")
    return problem_from_dict(data, base_dir=path.parent)
