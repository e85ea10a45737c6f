"""The benchmark scripts run (smoke mode: a few steps, no timing assertions)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


@pytest.mark.parametrize(("script", "expected"), [
    ("loop.py", "naive / master(extended-jacobian)"),
    ("qp_controller.py", "ratio fresh/persistent"),
    ("sweep.py", "Dask with 2 workers"),
    ("verdicts.py", "agree of"),
    ("suite.py", "tasks x 5 controllers"),
])
def test_benchmark_smoke(fmu_path: Path, script: str, expected: str) -> None:
    # The scripts use the examples' FMU path, build/Puma560Planar.fmu, relative to ROOT.
    target = ROOT / "build" / "Puma560Planar.fmu"
    if not target.exists():
        target.parent.mkdir(exist_ok=True)
        target.write_bytes(fmu_path.read_bytes())
    args = [sys.executable, str(ROOT / "benchmarks" / script), "--smoke"]
    if script == "loop.py":
        args.append("--memory")
    result = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert expected in result.stdout
