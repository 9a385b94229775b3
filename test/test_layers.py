"""README's layer table ("How it is built") lists the package's modules as they are."""

from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "grasp_bmi_ros"
# Not layers: shared by all of them (README says so below the table).
SHARED = {"errors", "status"}


def _table():
    """{layer: set of module names} from README's layer table."""
    section = (ROOT / "README.md").read_text().split("## How it is built", 1)[1]
    table = section[section.index("| layer |"):].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        layer, modules, _ = line.strip("|").split("|")
        rows[layer.strip().strip("`")] = set(re.findall(r"`([a-z_0-9]+)/?`", modules))
    return rows


def _modules(directory):
    return {path.stem for path in directory.glob("*.py") if path.stem != "__init__"}


def test_the_layer_table_lists_every_module_and_no_other():
    table = _table()
    for layer in ("bmi", "grasp", "planner"):
        assert table[layer] == _modules(PACKAGE / layer), layer
    adapters = _modules(PACKAGE) - SHARED | {"commands"} | _modules(PACKAGE / "commands")
    assert table["adapters"] == adapters
    assert set(table) == {"bmi", "grasp", "planner", "adapters"}
