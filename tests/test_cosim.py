"""The co-simulation master end to end through the real FMU."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from selfmotion.cosim.cli import main
from selfmotion.cosim.config import load_config
from selfmotion.cosim.output.results import sha256
from selfmotion.cosim.run.master import prepare, stability_check

from conftest import HELD_RUN

EXAMPLE = Path(__file__).parent.parent / "examples" / "paper_fig2_pinv.toml"
KP = 12500.0


def run(fmu_path: Path, out: Path, *overrides: str, force: bool = False,
        config: Path = EXAMPLE) -> tuple[int, dict]:
    argv = ["run", str(config), "--out", str(out), "--quiet", "--set", f"fmu.path={fmu_path}"]
    for o in overrides:
        argv += ["--set", o]
    code = main(argv + (["--force"] if force else []))
    return code, json.loads((out / "summary.json").read_text())


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_paper_fig2_tracks_but_intrudes(fmu_path: Path, tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path)
    # Completed, but a link enters both protected zones: the run fails its requirements.
    assert code == 5 and summary["status"] == "completed"
    failed = {f["requirement"]: f for f in summary["verdict"]["failed"]}
    assert set(failed) == {"min_clearance_m.obstacle", "min_clearance_m.virtual"}
    assert failed["min_clearance_m.obstacle"]["value"] == summary["min_clearance_m"]["obstacle"]
    assert failed["min_clearance_m.obstacle"]["limit"] == 0
    assert 0 < failed["min_clearance_m.obstacle"]["time_s"] < 2
    assert summary["steps"] == 2000 and summary["sim_time_s"] == pytest.approx(2.0)
    assert summary["max_tracking_error_m"] < 1e-4
    assert summary["rms_tracking_error_m"] <= summary["max_tracking_error_m"]
    # The point of the paper's Fig. 2: a link enters the obstacle's protected zone and the
    # arm crosses the trajectory (the virtual obstacle's zone).
    assert summary["min_clearance_m"]["obstacle"] < 0
    assert summary["min_clearance_m"]["virtual"] < 0
    assert summary["intrusion_steps"] > 0
    assert 10 < summary["peak_torque_Nm"][0] < 200
    assert summary["stability"]["stable"] and summary["stability"]["coupling"] == "gauss-seidel"
    assert any("self-motion" in w for w in summary["warnings"])
    assert summary["fmu"]["sha256"] == sha256(fmu_path)
    assert summary["config"]["controller"]["kp"] == KP
    table = rows(tmp_path / "results.csv")
    assert len(table) == 2001
    expected = {"time", "q[1]", "qd[3]", "tau[2]", "x[1]", "xd[2]", "e[1]",
                "clearance.obstacle.upper_arm", "clearance.obstacle.forearm",
                "clearance.virtual.hand"}
    assert expected <= set(table[0])
    last = table[-1]
    assert float(last["time"]) == pytest.approx(2.0)
    e = float(last["xd[1]"]) - float(last["x[1]"])
    assert float(last["e[1]"]) == pytest.approx(e, abs=1e-12)
    minimum = min(float(r[f"clearance.obstacle.{k}"]) for r in table
                  for k in ("upper_arm", "forearm", "hand"))
    assert minimum == pytest.approx(summary["min_clearance_m"]["obstacle"], abs=1e-9)
    for png in ("trajectory", "torques", "tracking_error", "clearance"):
        assert (tmp_path / f"{png}.png").stat().st_size > 10_000


@pytest.fixture(scope="module")
def setup(fmu_path: Path):
    return prepare(load_config(EXAMPLE, [f"fmu.path={fmu_path}"]))


@pytest.mark.parametrize(("coupling", "ideal"), [("gauss-seidel", 2 / math.sqrt(KP)),
                                                 ("jacobi", 4.31e-3)])
def test_stability_reproduces_the_feedback_linearised_limits(setup, coupling: str,
                                                             ideal: float) -> None:
    report = stability_check(setup, coupling)
    assert report.feedback_linearised_max_step_s == pytest.approx(ideal, rel=1e-3)
    # At rest the real plant matches the ideal analysis; moving, torque held over a step
    # while q and q̇ change lowers the limit a little (docs/stability.md).
    assert report.max_stable_step_at_start_s == pytest.approx(ideal, rel=0.01)
    assert 0.9 * ideal < report.max_stable_step_s <= report.max_stable_step_at_start_s
    assert report.max_stable_step_uncertainty_s < 1e-3 * report.max_stable_step_s
    # ρ at h = 1 ms: the ideal poles exp(λh), λ = −Kv/2 ± i·√(Kp − Kv²/4).
    if coupling == "gauss-seidel":
        assert report.spectral_radius == pytest.approx(math.exp(-math.sqrt(KP) / 2 * 1e-3),
                                                       rel=0.01)
    assert report.stable and report.nominal["status"] == "completed"
    assert report.points == 2000 and report.finite_horizon_gain < 10
    # The pseudo-inverse leaves the self-motion alone: reported, not counted.
    assert [m["mode"] for m in report.uncontrolled_modes] == ["self-motion"]


def test_h_max_does_not_depend_on_the_seed_points(fmu_path: Path) -> None:
    limits = []
    for points in (1, 9, 41):
        cfg = load_config(EXAMPLE, [f"fmu.path={fmu_path}", f"stability.points={points}",
                                    "controller.type=extended-jacobian"])
        report = stability_check(prepare(cfg))
        limits.append((report.max_stable_step_s, report.max_stable_step_uncertainty_s))
    (h1, u1), (h9, _), (h41, _) = limits
    assert h9 == pytest.approx(h1, abs=u1) and h41 == pytest.approx(h1, abs=u1)


def test_unstable_step_is_refused_then_forced_and_diverges(fmu_path: Path,
                                                           tmp_path: Path) -> None:
    refused = tmp_path / "refused"
    code, summary = run(fmu_path, refused, "cosim.step=0.02")
    assert code == 3 and summary["status"] == "refused"
    assert "the nominal loop diverges" in summary["reason"]
    assert "spectral radius" in summary["reason"] and "largest stable step" in summary["reason"]
    assert summary["stability"]["refused_by"] == ["nominal", "finite-horizon"]
    assert summary["stability"]["spectral_radius"] >= 1
    # h_max from a nominal at a smaller step that completes, not from the diverging one.
    assert summary["stability"]["max_stable_step_s"] == pytest.approx(0.01657, rel=0.01)
    assert not (refused / "results.csv").exists()

    forced = tmp_path / "forced"
    code, summary = run(fmu_path, forced, "cosim.step=0.005", "cosim.coupling=jacobi",
                        force=True)
    assert code == 4 and summary["status"] == "diverged"
    assert summary["reason"]
    table = rows(forced / "results.csv")
    assert 1 < len(table) < 400
    assert len(table) == summary["steps"] + 1
    assert all(math.isfinite(float(v)) for v in table[-1].values())


def test_jacobi_coupling_runs_with_a_larger_error(fmu_path: Path, tmp_path: Path) -> None:
    _, gs = run(fmu_path, tmp_path / "gs", "cosim.duration=0.5", "output.plots=false")
    code, jac = run(fmu_path, tmp_path / "jacobi", "cosim.duration=0.5", "output.plots=false",
                    "cosim.coupling=jacobi")
    assert code == 0 and jac["stability"]["coupling"] == "jacobi"
    assert jac["max_tracking_error_m"] > 2 * gs["max_tracking_error_m"]
    assert jac["max_tracking_error_m"] < 5e-3


def test_model_mismatch_in_the_controller(fmu_path: Path, tmp_path: Path) -> None:
    _, exact = run(fmu_path, tmp_path / "exact", "output.plots=false")
    code, mismatch = run(fmu_path, tmp_path / "mismatch", "output.plots=false",
                         "controller.model.rotor_inertia=false")
    assert code == 5 and mismatch["status"] == "completed"
    assert mismatch["max_tracking_error_m"] > 10 * exact["max_tracking_error_m"]
    assert mismatch["config"]["controller"]["model"]["rotor_inertia"] is False


def test_stability_command(fmu_path: Path, tmp_path: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", str(EXAMPLE), "--out", str(tmp_path), "--set",
                 f"fmu.path={fmu_path}"]) == 0
    out = capsys.readouterr().out
    assert "gauss-seidel" in out and "jacobi" in out and "stable" in out
    assert (tmp_path / "stability.png").stat().st_size > 10_000
    reports = json.loads((tmp_path / "stability.json").read_text())
    assert reports["jacobi"]["max_stable_step_s"] < reports["gauss-seidel"]["max_stable_step_s"]
    assert main(["stability", str(EXAMPLE), "--out", str(tmp_path), "--set",
                 f"fmu.path={fmu_path}", "--set", "cosim.step=0.025"]) == 3


def test_ctrl_c_keeps_what_was_computed(fmu_path: Path, tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "selfmotion", "run", str(EXAMPLE), "--out", str(tmp_path),
           "--quiet", "--set", f"fmu.path={fmu_path}", *HELD_RUN]
    proc = subprocess.Popen(cmd, cwd=Path(__file__).parent.parent, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        results = tmp_path / "results.csv"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not results.exists() or results.stat().st_size
                                               < 200_000):
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "aborted" and "Ctrl-C" in summary["reason"]
    assert len(rows(results)) >= summary["steps"] > 100
    assert np.isfinite(summary["max_tracking_error_m"])
