"""The paper's obstacle avoidance through the real FMU: Fig. 5 and its variants."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from test_cosim import run

EXAMPLES = Path(__file__).parent.parent / "examples"
FIG5 = EXAMPLES / "paper_fig5_extended_jacobian.toml"
GRADIENT = EXAMPLES / "paper_gradient_projection.toml"


@pytest.mark.parametrize("config", [FIG5, GRADIENT], ids=["extended-jacobian",
                                                          "gradient-projection"])
def test_tracks_and_avoids_both_obstacles(fmu_path: Path, tmp_path: Path, config: Path) -> None:
    code, summary = run(fmu_path, tmp_path, config=config)
    assert code == 0 and summary["status"] == "completed"
    assert summary["max_tracking_error_m"] <= 0.5e-3
    assert all(v >= 0 for v in summary["min_clearance_m"].values())
    assert summary["intrusion_steps"] == 0
    assert max(summary["peak_torque_Nm"]) < 100
    assert summary["stability"]["stable"] and summary["stability"]["uncontrolled_modes"] == []
    if config == FIG5:
        assert summary["max_abs_y"] < 1e-3
        assert 0 < summary["min_singularity_margin"] <= 1
        assert summary["singularity_fallback_steps"] == 0
        with (tmp_path / "results.csv").open() as f:
            header = next(csv.reader(f))
        assert {"y", "ydot", "singularity_margin", "fallback"} <= set(header)


def test_papers_jacobian_gives_the_same_result(fmu_path: Path, tmp_path: Path) -> None:
    _, exact = run(fmu_path, tmp_path / "exact", "output.plots=false", config=FIG5)
    code, paper = run(fmu_path, tmp_path / "paper", "output.plots=false",
                      "controller.jacobian_a=paper", config=FIG5)
    assert code == 0 and paper["max_tracking_error_m"] <= 0.5e-3
    for name, value in paper["min_clearance_m"].items():
        assert value == pytest.approx(exact["min_clearance_m"][name], abs=1e-3)


def test_model_mismatch_is_refused_and_diverges_when_forced(fmu_path: Path,
                                                           tmp_path: Path) -> None:
    """Rotor inertia off in the controller only: the check sees it, the run confirms it."""
    code, summary = run(fmu_path, tmp_path / "refused", "controller.model.rotor_inertia=false",
                        config=FIG5)
    assert code == 3 and summary["stability"]["refused_by"][0] == "nominal"
    assert "the nominal loop diverges" in summary["reason"]
    code, summary = run(fmu_path, tmp_path / "forced", "controller.model.rotor_inertia=false",
                        "output.plots=false", force=True, config=FIG5)
    assert code == 4 and summary["status"] == "diverged"


def test_start_at_an_algorithmic_singularity(fmu_path: Path, tmp_path: Path) -> None:
    """q0 where J_a lies in the row space of J (h = ½qᵀq, found by scanning the self-motion
    at x_d(0)): the fallback takes over and is reported, no NaN, no runaway torque."""
    code, summary = run(fmu_path, tmp_path, "plant.q0=[-0.045560376, 0.235041868, 1.738428489]",
                        "obstacles=[]", "virtual_obstacle.enabled=false",
                        "stability.check=false", "output.plots=false", force=True,
                        config=FIG5)
    assert summary["min_singularity_margin"] < 0.005
    assert summary["singularity_fallback_steps"] > 0
    assert any("algorithmic singularity" in e for e in summary["events"])
    assert summary["status"] in ("completed", "diverged")
    assert max(summary["peak_torque_Nm"]) < 1e4
    with (tmp_path / "results.csv").open() as f:
        assert all(math.isfinite(float(v)) for row in csv.DictReader(f) for v in row.values())
