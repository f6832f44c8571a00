"""The notebooks: ``notebooks/`` (the lab's Tasks 1-5 and tuning) run from top to bottom with
outputs stripped in git, and the dashboard shows in a notebook (``from app import Dashboard``).

Each notebook runs in a fresh kernel of this environment (nbclient, ipykernel), in a
temporary directory, and must not raise.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def run(nb: nbformat.NotebookNode, cwd: Path) -> nbformat.NotebookNode:
    NotebookClient(nb, timeout=180, kernel_name="python3",
                   resources={"metadata": {"path": str(cwd)}}).execute()
    return nb


def test_the_lab_is_there_as_notebooks():
    names = {p.stem for p in NOTEBOOKS}
    for task in range(1, 6):
        assert any(n.startswith(f"task{task}-") for n in names), f"no notebook of Task {task}"
    assert "tuning-and-consistency" in names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_outputs_are_committed(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, (
                f"{path.name}: a cell with outputs; strip them before committing")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_runs(path, tmp_path):
    nb = run(nbformat.read(path, as_version=4), tmp_path)
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.get("output_type") == "display_data" and "image/png" in o.get("data", {})]
    assert images, f"{path.name} draws no figure"


def test_the_dashboard_shows_in_a_notebook(tmp_path):
    """``Dashboard(T1=5.0)`` as a cell's last expression displays as a Panel/Bokeh bundle, and
    its session starts from T1 = 5 s (its first run used it)."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell("import panel as pn\npn.extension()\nfrom app import Dashboard"),
        nbformat.v4.new_code_cell("d = Dashboard(T1=5.0)\nd"),
        nbformat.v4.new_code_cell("print('T1', d.state.T1, d.last.scenario.T1)"),
    ]
    run(nb, tmp_path)
    shown = [o for o in nb.cells[1].outputs if o.get("output_type") in ("display_data", "execute_result")]
    mimes = {m for o in shown for m in o.get("data", {})}
    assert "application/vnd.holoviews_exec.v0+json" in mimes, mimes
    assert "text/html" in mimes
    assert nb.cells[2].outputs[0]["text"].strip() == "T1 5.0 5.0"
