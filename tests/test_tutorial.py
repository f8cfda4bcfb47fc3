"""The tutorial notebook runs from top to bottom, so it cannot rot, and its plots show inline."""

from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]


def test_the_tutorial_runs():
    notebook = nbformat.read(ROOT / "docs" / "tutorial.ipynb", as_version=4)
    NotebookClient(notebook, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT)}}).execute()
    outputs = "".join(output.get("text", "") for cell in notebook.cells
                      if cell.cell_type == "code" for output in cell.get("outputs", []))
    assert "peak_force" in outputs and "largest increase" in outputs
    plot_cells = [cell for cell in notebook.cells
                  if cell.cell_type == "code" and "plt.subplots" in cell.source]
    assert plot_cells
    for cell in plot_cells:
        assert any("image/png" in output.get("data", {}) for output in cell.outputs), cell.source
