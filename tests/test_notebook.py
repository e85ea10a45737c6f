"""examples/quickstart.ipynb runs from start to end (nbclient, a real kernel), from a folder
laid out as the repository's top, so that it cannot go stale."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).parent.parent / "examples" / "quickstart.ipynb"


def test_the_quickstart_notebook_runs(fmu_path: Path, tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "examples").symlink_to(NOTEBOOK.parent, target_is_directory=True)
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / fmu_path.name).symlink_to(fmu_path)
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline figures
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(notebook, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    printed = "".join(o.get("text", "") for c in notebook.cells if c.cell_type == "code"
                      for o in c.get("outputs", []))
    assert "False ['min_clearance_m.obstacle', 'min_clearance_m.virtual']" in printed
    assert "True max tracking error" in printed
    for controller in ("pseudo-inverse", "gradient-projection", "extended-jacobian", "qp"):
        assert controller in printed
    images = [o for c in notebook.cells for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(images) == 2  # the paths and the clearances, drawn
    assert (tmp_path / "runs" / "quickstart" / "fig5" / "report.html").exists()
