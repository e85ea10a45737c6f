"""The figures' child process (cosim/figures/plotter.py): it draws what the run wrote, says why when
it cannot, and never outlives its run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfmotion.cosim.config import load_config
from selfmotion.cosim.figures.plotter import Plotter
from selfmotion.cosim.run.master import prepare, run, scene

EXAMPLE = Path(__file__).parent.parent / "examples" / "paper_fig2_pinv.toml"
FIGURES = ("trajectory", "torques", "tracking_error", "clearance")


def test_a_run_with_plots_has_its_figures_when_it_returns(fmu_path: Path,
                                                           tmp_path: Path) -> None:
    cfg = load_config(EXAMPLE, [f"fmu.path={fmu_path}", "cosim.duration=0.3"])
    summary = run(cfg, tmp_path, log=lambda m: None)
    assert summary["status"] == "completed"
    assert not [w for w in summary["warnings"] if w.startswith("plots")]
    for name in FIGURES:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000


def test_a_figure_that_cannot_be_drawn_is_said(fmu_path: Path, tmp_path: Path) -> None:
    cfg = load_config(EXAMPLE, [f"fmu.path={fmu_path}", "cosim.duration=0.1"])
    plotter = Plotter()
    failed = plotter.draw(tmp_path, scene(prepare(cfg, lambda m: None)))  # no results there
    assert failed is not None and "FileNotFoundError" in failed and "results" in failed
    assert not any(tmp_path.iterdir())


def test_the_child_ends_with_a_run_that_draws_nothing() -> None:
    plotter = Plotter()
    process = plotter._process
    assert process is not None
    plotter.close()
    assert process.poll() is not None


def test_figures_of_rows_with_a_divergence(fmu_path: Path, tmp_path: Path) -> None:
    """A diverged run still gets its figures, from the rows it wrote (NaN-free up to the
    watch)."""
    cfg = load_config(EXAMPLE, [f"fmu.path={fmu_path}", "cosim.step=0.02",
                                "stability.check=false"])
    summary = run(cfg, tmp_path, log=lambda m: None)
    assert summary["status"] == "diverged" and summary["steps"] > 0
    assert not [w for w in summary["warnings"] if w.startswith("plots")]
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000
    assert np.isfinite(summary["max_tracking_error_m"])
