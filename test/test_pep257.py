"""Docstrings of the whole package checked by ament_pep257, as its test template does.

One change to ament's convention: the summary goes on the docstring's first line (D212),
as everywhere in this package, instead of on the second (D213).
"""

from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    monkeypatch.chdir(ROOT)
    rc = main(argv=[".", "--exclude", "build", "install", "log",
                    "--add-ignore", "D213", "--add-select", "D212"])
    assert rc == 0, "Found code style errors / warnings"
