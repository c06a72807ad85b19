"""examples/notebook.ipynb runs top to bottom, so it never rots."""

from __future__ import annotations

import nbformat
from nbclient import NotebookClient

from conftest import ROOT


def test_the_notebook_runs():
    nb = nbformat.read(ROOT / "examples" / "notebook.ipynb", as_version=4)
    NotebookClient(nb, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT / "examples")}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    # the four figures were drawn (the map, the sweep, the traces, the
    # bifurcation set)
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 4
