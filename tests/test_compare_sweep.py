"""`selfmotion compare` and `selfmotion sweep` end to end on short runs."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from selfmotion.cosim.cli import main
from selfmotion.cosim.studies.sweep import split_values

EXAMPLES = Path(__file__).parent.parent / "examples"
ROOT = Path(__file__).parent.parent


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_compare_variants_table_matches_the_summaries(fmu_path: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["compare", str(EXAMPLES / "paper_fig5_extended_jacobian.toml"),
                 "--variants", "pseudo-inverse,extended-jacobian", "--out", str(tmp_path),
                 "--set", f"fmu.path={fmu_path}", "--set", "cosim.duration=0.5",
                 "--set", "output.plots=false"])
    assert code == 0
    rows = {r["variant"]: r for r in read_csv(tmp_path / "comparison.csv")}
    assert set(rows) == {"pseudo-inverse", "extended-jacobian"}
    for name, row in rows.items():
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        assert row["controller"] == summary["controller"] == name
        assert float(row["max_tracking_error_mm"]) == pytest.approx(
            summary["max_tracking_error_m"] * 1e3)
        assert float(row["min_clearance_virtual_mm"]) == pytest.approx(
            summary["min_clearance_m"]["virtual"] * 1e3)
        assert float(row["peak_torque_1_Nm"]) == pytest.approx(summary["peak_torque_Nm"][0])
        assert float(row["spectral_radius"]) == pytest.approx(
            summary["stability"]["spectral_radius"])
        assert float(row["controller_median_us"]) > 0
    md = (tmp_path / "comparison.md").read_text()
    assert "| pseudo-inverse | pseudo-inverse | completed |" in md
    for png in ("paths", "clearance", "tracking_error"):
        assert (tmp_path / f"{png}.png").stat().st_size > 10_000
    assert "extended-jacobian" in capsys.readouterr().out


def test_compare_configs_warns_when_tasks_differ(fmu_path: Path, tmp_path: Path) -> None:
    config = EXAMPLES / "paper_fig2_pinv.toml"
    assert main(["compare", str(config), str(EXAMPLES / "qp_blocked.toml"), "--out",
                 str(tmp_path), "--set", f"fmu.path={fmu_path}", "--set", "cosim.duration=0.2",
                 "--set", "output.plots=false"]) == 0
    assert "do not share one task" in (tmp_path / "comparison.md").read_text()


def test_split_values() -> None:
    assert split_values("0.1,0.2") == ["0.1", "0.2"]
    assert split_values("[0.2,0.1],[0.3, 0.4]") == ["[0.2,0.1]", "[0.3, 0.4]"]
    assert split_values('"a,b",c') == ['"a,b"', "c"]


def test_sweep_on_a_local_cluster_records_failures_and_resumes(fmu_path: Path,
                                                               tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "selfmotion", "sweep",
           str(EXAMPLES / "paper_fig5_extended_jacobian.toml"),
           "--grid", "cosim.step=0.001,0.02", "--grid", "trajectory.radius=0.23,5.0",
           "--workers", "2", "--out", str(out), "--set", f"fmu.path={fmu_path}",
           "--set", "cosim.duration=1.0", "--set", "output.plots=false"]
    first = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    rows = {(r["cosim.step"], r["trajectory.radius"]): r for r in read_csv(out / "sweep.csv")}
    assert len(rows) == 4
    assert rows[("0.001", "0.23")]["status"] == "completed"
    assert rows[("0.02", "0.23")]["status"] == "refused"  # unstable: recorded, not fatal
    assert rows[("0.001", "5.0")]["status"] == "invalid"
    assert "unreachable" in rows[("0.001", "5.0")]["reason"]
    done = rows[("0.001", "0.23")]
    summary = json.loads((out / done["point"] / "summary.json").read_text())
    assert float(done["max_tracking_error_m"]) == pytest.approx(summary["max_tracking_error_m"])
    assert (out / "sweep.png").stat().st_size > 10_000
    # Resume: one point lost its summary (an interrupted sweep); only that one runs again.
    (out / rows[("0.02", "0.23")]["point"] / "summary.json").unlink()
    stamp = (out / done["point"] / "summary.json").stat().st_mtime_ns
    second = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "resuming: 3 of 4 points already done" in second.stderr
    assert (out / done["point"] / "summary.json").stat().st_mtime_ns == stamp
    assert len(read_csv(out / "sweep.csv")) == 4


def test_sweep_refuses_an_unknown_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(EXAMPLES / "paper_fig2_pinv.toml"), "--grid",
                 "cosim.stepp=0.1,0.2", "--out", str(tmp_path)]) == 2
    assert "cosim.stepp: unknown key" in capsys.readouterr().err


def test_points_that_finish_while_a_sweep_stops_are_in_its_table(fmu_path: Path,
                                                                  tmp_path: Path) -> None:
    """Ctrl-C while workers still finish points: run_jobs stops its workers, then saves
    every point that finished, those its workers finished during the stop too (sweep.csv
    lacked 1-2 of them). The pool stands in for Dask: one point comes back, the other is
    run to its end but its row never arrives."""
    from selfmotion.cosim.studies.sweep import Job, point_identity, run_jobs

    class Stopping:
        closed = False

        def completed(self, function, items, *args):  # noqa: ANN001, ANN202
            yield function(items[0], *args)
            function(items[1], *args)  # finished in a worker as the sweep stops
            raise KeyboardInterrupt

        def close(self) -> None:
            self.closed = True

    config = str(EXAMPLES / "paper_fig2_pinv.toml")
    overrides = [f"fmu.path={fmu_path}", "cosim.duration=0.05", "output.plots=false",
                 "stability.check=false"]
    jobs = [Job(config, overrides, {"controller.kp": kp}, tmp_path / f"p{i:03d}",
                point_identity(config, overrides, {"controller.kp": kp}, False, {}))
            for i, kp in enumerate(("10000", "12000", "14000"))]
    saved: list[list[dict]] = []
    pool = Stopping()
    with pytest.raises(KeyboardInterrupt):
        run_jobs(jobs, "sweep", lambda rows: saved.append(list(rows)), pool, False, False,
                 lambda m: None)
    assert pool.closed
    assert sorted(row["point"] for row in saved[-1]) == ["p000", "p001"]
