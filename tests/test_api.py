"""The Python interface (selfmotion/api.py): what a notebook calls, on the real FMU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import selfmotion
from selfmotion.cosim.config import ConfigError

EXAMPLES = Path(__file__).parent.parent / "examples"
FIG2 = EXAMPLES / "paper_fig2_pinv.toml"
FIG5 = EXAMPLES / "paper_fig5_extended_jacobian.toml"
QUICK = {"output.plots": False, "stability.check": False}


def test_overrides_as_a_mapping_are_those_of_set() -> None:
    """{"key": value} gives the config that --set key=value gives, for every kind of value."""
    values = {"output.plots": False, "cosim.step": 0.002, "fmu.path": "build/a \"quoted\".fmu",
              "trajectory.center": [0.7, 0.1], "controller.type": "qp"}
    texts = ["output.plots=false", "cosim.step=0.002", 'fmu.path="build/a \\"quoted\\".fmu"',
             "trajectory.center=[0.7, 0.1]", "controller.type=qp"]
    assert selfmotion.load_config(FIG5, values) == selfmotion.load_config(FIG5, texts)
    numpy = {"cosim.step": np.float32(0.002), "trajectory.center": np.array([0.7, 0.1]),
             "stability.points": np.int64(5)}
    assert selfmotion.load_config(FIG5, numpy) == selfmotion.load_config(
        FIG5, ["cosim.step=0.0020000000949949026", "trajectory.center=[0.7, 0.1]",
               "stability.points=5"])
    with pytest.raises(ConfigError, match="no TOML value"):
        selfmotion.load_config(FIG5, {"name": None})
    with pytest.raises(ConfigError, match="cosim.stpe"):
        selfmotion.load_config(FIG5, {"cosim.stpe": 0.001})


def test_a_run_returns_its_summary_verdict_and_rows(fmu_path: Path, tmp_path: Path) -> None:
    cfg = selfmotion.load_config(FIG5, {**QUICK, "fmu.path": str(fmu_path)})
    done = selfmotion.run(cfg, tmp_path / "fig5", log=None)
    assert done.folder == tmp_path / "fig5" and done.exit_status == 0
    assert done.verdict.passed and not done.verdict.failed
    s = done.summary
    assert s.status == "completed" and s.controller == "extended-jacobian"
    assert s.max_tracking_error_m is not None and s.max_tracking_error_m < 1e-5
    assert set(s.min_clearance_m) == {"obstacle", "virtual"} and len(s.peak_torque_Nm) == 3
    table = done.results
    assert table.num_rows == s.steps + 1 and "q[1]" in table.column_names
    frame = table.to_pandas()
    assert frame["time"].iloc[-1] == pytest.approx(s.sim_time_s)
    assert selfmotion.Run.read(done.folder) == done
    assert done.report_path == done.folder / "report.html"  # docs/report.md


def test_a_failed_run_raises_what_its_exit_status_says(fmu_path: Path, tmp_path: Path) -> None:
    """Fig. 2 intrudes (exit 5: Failed, the Run attached); check=False returns it; an
    obstacle on the path is infeasible (exit 2), and its summary is on disk."""
    with pytest.raises(selfmotion.Failed) as raised:
        selfmotion.run(FIG2, tmp_path / "fig2", overrides={**QUICK, "fmu.path": str(fmu_path)},
                       log=None)
    failed = raised.value.run
    assert raised.value.exit_status == failed.exit_status == 5
    assert {f.requirement for f in failed.verdict.failed} == {"min_clearance_m.obstacle",
                                                              "min_clearance_m.virtual"}
    assert "min_clearance_m.obstacle" in str(raised.value)
    again = selfmotion.run(FIG2, tmp_path / "fig2", overrides={**QUICK, "fmu.path":
                                                               str(fmu_path)},
                           check=False, log=None)
    assert not again.verdict.passed and again.summary.status == "completed"
    blocked = {**QUICK, "fmu.path": str(fmu_path), "obstacles.0.center": [0.72, 0.37]}
    with pytest.raises(selfmotion.Infeasible) as raised_infeasible:
        selfmotion.run(FIG5, tmp_path / "blocked", overrides=blocked, log=None)
    assert raised_infeasible.value.exit_status == 2
    assert raised_infeasible.value.run.summary.status == "infeasible"
    assert (tmp_path / "blocked" / "summary.json").exists()
    with pytest.raises(ConfigError, match="frozen"):
        selfmotion.run(selfmotion.load_config(FIG5), tmp_path / "x", overrides=QUICK)


def test_a_comparison_returns_its_rows_and_runs(fmu_path: Path, tmp_path: Path) -> None:
    study = selfmotion.compare(FIG5, variants=["pseudo-inverse", "extended-jacobian"],
                               overrides={**QUICK, "fmu.path": str(fmu_path)},
                               out=tmp_path / "cmp", log=None)
    assert [r["variant"] for r in study.rows] == ["pseudo-inverse", "extended-jacobian"]
    assert study.table.exists() and {r.summary.controller for r in study.runs()} == {
        "pseudo-inverse", "extended-jacobian"}
    with pytest.raises(ConfigError, match="each once"):
        selfmotion.compare(FIG5, variants=["qp", "qp"], out=tmp_path / "again", log=None)


def test_the_examples_of_docs_python_md_run(fmu_path: Path, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """Every ```python block of docs/python.md, in order, from a folder laid out as the
    repository's top (examples/, build/ with the test's FMU)."""
    text = (Path(__file__).parent.parent / "docs" / "python.md").read_text()
    blocks = [b.split("```")[0] for b in text.split("```python\n")[1:]]
    assert len(blocks) >= 3
    (tmp_path / "examples").symlink_to(EXAMPLES, target_is_directory=True)
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / fmu_path.name).symlink_to(fmu_path)
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "docs/python.md", "exec"), {})  # noqa: S102
    printed = capsys.readouterr().out
    assert printed.startswith("True ") and "min_clearance_m.obstacle" in printed
    assert "extended-jacobian completed True" in printed
