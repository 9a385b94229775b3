"""Reading problem files (YAML); paths inside them are relative to the file."""

from pathlib import Path

import yaml

from ..errors import InputError
from .schema import problem_from_dict


def load_problem(path):
    """Parse and validate a problem YAML file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise InputError("problem", f"cannot read {path}: {error.strerror or error}")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise InputError("problem", f"{path} is not valid YAML: {error}".splitlines()[0])
    return problem_from_dict(data, base_dir=path.parent)
