"""The architecture is executable: the import contracts of pyproject.toml ([tool.importlinter])
hold — the layers from the CLI down to the numerical core, no import cycle between sibling
modules, and a core that imports no config, storage, figures or terminal code."""

import subprocess
import sys
from pathlib import Path


def test_the_import_contracts_hold():
    lint = Path(sys.executable).with_name("lint-imports")
    done = subprocess.run([str(lint), "--no-cache"], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "0 broken" in done.stdout


def test_the_plants_import_nothing_above_the_core():
    """The plant modules draw nothing and store nothing (issue: the robot imported plots)."""
    import grimp

    graph = grimp.build_graph("ubfmpc", cache_dir=None)
    above = ("ubfmpc.plots", "ubfmpc.archive", "ubfmpc.report", "ubfmpc.cli", "ubfmpc.config")
    for module in graph.find_descendants("ubfmpc.plants") | {"ubfmpc.plants"}:
        for imported in graph.find_modules_directly_imported_by(module):
            assert not imported.startswith(above), f"{module} imports {imported}"
