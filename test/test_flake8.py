"""flake8 over the whole package, run the way ament_flake8's test template runs it.

The configuration is setup.cfg's [flake8] section: ament_flake8's own, plus the project's
choices that it explains. Directories colcon or pytest leave in the tree are skipped.
"""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    # ament_flake8 lints, and walks for AMENT_IGNORE files, the working directory.
    monkeypatch.chdir(ROOT)
    rc, errors = main_with_errors(
        argv=[".", "--config", "setup.cfg", "--exclude", "build", "install", "log"])
    assert rc == 0, f"Found {len(errors)} code style errors / warnings:\n" + "\n".join(errors)
