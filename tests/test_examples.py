"""The examples run: the tour notebook executes cell by cell without an error, and its outputs
hold no terminal codes (its sweep's progress bar is one Jupyter shows)."""

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow
def test_the_tour_notebook_runs() -> None:
    nb = nbformat.read(EXAMPLES / "tour.ipynb", as_version=4)
    client = NotebookClient(nb, timeout=120, resources={"metadata": {"path": str(EXAMPLES)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs)
    assert "rmse_y [mm, mm, mrad]" in text and "ubf: rmse_y" in text and "win: rmse_y" in text
    shown = text + "".join(str(v) for o in outputs for v in o.get("data", {}).values())
    assert not re.search(r"\x1b\[", shown), "terminal codes in the notebook's outputs"
    assert "<progress" in shown and "report.md" in shown  # ubfmpc.sweep's bar, ubfmpc.report
