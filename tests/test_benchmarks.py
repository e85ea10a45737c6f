"""The benchmark scripts run (smoke mode: a few steps, no timing assertions) on the session's
FMU (`--fmu`), from a temporary working folder, writing nothing into the repository."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
WATCHED = ("build", "runs")
"""Where the scripts would write into the repository if they ignored --fmu or wrote their
outputs next to the examples (fmu.path and output.folder of the examples)."""


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file under the watched folders of `root`."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for folder in WATCHED if (root / folder).is_dir()
            for p in (root / folder).rglob("*") if p.is_file()}


@pytest.mark.parametrize(("script", "expected"), [
    ("loop.py", "Python loop / compiled loop (EJ)"),
    ("run_wall.py", "plots cost"),
    ("qp_controller.py", "ratio fresh/persistent"),
    ("sweep.py", "Dask with 2 workers"),
    ("verdicts.py", "agree of"),
    ("suite.py", "tasks x 5 controllers"),
    ("scaling.py", "Per step by joints"),
    ("load.py", "beside 1 others"),
    ("check_cost.py", "median s"),
    ("zones.py", "µs/step"),
    ("planner.py", "planner and grid agree"),
    ("spatial.py", "panda / puma"),
    ("report.py", "MB"),
])
def test_benchmark_smoke(fmu_path: Path, tmp_path: Path, script: str, expected: str) -> None:
    args = [sys.executable, str(ROOT / "benchmarks" / script), "--smoke", "--fmu",
            str(fmu_path)]
    if script == "loop.py":
        args.append("--memory")
    before = snapshot(ROOT)
    fmu_bytes = fmu_path.read_bytes()
    work = tmp_path / "cwd"
    work.mkdir()
    result = subprocess.run(args, cwd=work, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert expected in result.stdout
    assert snapshot(ROOT) == before, "the script wrote into the repository"
    assert not any(work.iterdir()), f"the script wrote {sorted(work.iterdir())} into its cwd"
    assert fmu_path.read_bytes() == fmu_bytes  # used, not rebuilt
