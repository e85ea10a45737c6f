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
                      "extended_jacobian.jacobian_a=paper", config=FIG5)
    assert code == 0 and paper["max_tracking_error_m"] <= 0.5e-3
    for name, value in paper["min_clearance_m"].items():
        assert value == pytest.approx(exact["min_clearance_m"][name], abs=1e-3)


def test_model_mismatch_is_refused_and_diverges_when_forced(fmu_path: Path,
                                                           tmp_path: Path) -> None:
    """Rotor inertia off in the controller only: the check sees it, the run confirms it
    (the paper's law: the hand-over at a fold of h would keep this run bounded)."""
    paper = "extended_jacobian.max_self_motion_acceleration=1e9"
    code, summary = run(fmu_path, tmp_path / "refused", "controller.model.rotor_inertia=false",
                        paper, config=FIG5)
    assert code == 3 and summary["stability"]["refused_by"][0] == "nominal"
    assert "the nominal loop diverges" in summary["reason"]
    code, summary = run(fmu_path, tmp_path / "forced", "controller.model.rotor_inertia=false",
                        paper, "output.plots=false", force=True, config=FIG5)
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


TWO_OBSTACLES = (  # below the shoulder; from this start (q3 turned by 2π, as the start
    # search once found it) the tracked minimum of h folds away at t = 1.465 s
    "plant.q0=[-0.517581332761018, -2.379378521291091, 4.566008269409876]",
    "trajectory.radius=0.13", "trajectory.center=[0.45, -0.35]",
    'obstacles=[{name = "base", center = [0.1, -0.3], radius = 0.05, safety_distance = 0.03},'
    ' {name = "above", center = [0.0, 0.25], radius = 0.03, safety_distance = 0.03}]',
    "output.plots=false")


def test_extended_jacobian_crosses_a_fold_of_h(fmu_path: Path, tmp_path: Path) -> None:
    """The hand-over to the descent of h carries the arm over the fold (docs/method.md);
    without it the law follows the vanishing minimum until the torque runs away."""
    code, summary = run(fmu_path, tmp_path / "handed-over", *TWO_OBSTACLES, config=FIG5)
    assert code == 0, summary["reason"]
    assert summary["max_tracking_error_m"] < 1e-5 and summary["torque_limit_violations"] == 0
    assert min(summary["min_clearance_m"].values()) > 0.01
    assert summary["singularity_fallback_steps"] > 0 and summary["events"]
    # The event names its cause: the fold (the margin is far above its threshold there).
    handed = [e for e in summary["events"] if "hands" in e or "handed" in e]
    assert handed and all("a fold of h is near" in e and "algorithmic" not in e
                          for e in handed), summary["events"]
    code, summary = run(fmu_path, tmp_path / "paper", *TWO_OBSTACLES,
                        "extended_jacobian.max_self_motion_acceleration=1e9",
                        "stability.check=false",
                        config=FIG5)
    assert code == 4 and summary["status"] == "diverged"


def test_gradient_projection_refusal_names_a_stable_gain(fmu_path: Path,
                                                         tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path, "gradient_projection.null_gain=2e5",
                        "gradient_projection.null_gain_scaling=curvature", config=GRADIENT)
    assert code == 3 and summary["status"] == "refused"
    assert "gradient_projection.null_gain = 200000 1/s² at h = 0.001 s: below 8e+04 1/s²" in \
        summary["reason"]
    code, summary = run(fmu_path, tmp_path / "below", "gradient_projection.null_gain=6e4",
                        "gradient_projection.null_gain_scaling=curvature", "output.plots=false",
                        config=GRADIENT)
    assert summary["status"] == "completed"
