"""The examples give the results they gave before the robot seam (issue 11), to 1e-12.

tests/data/reference_rows.json holds every 100th row of results.csv (all columns but the
timings) of each example, written by the code before the arm became a parameter; qp_osqp's
rewritten when the planned self-motion's rate became continuous (issue 12: it jumped at
every sample of the plan)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from selfmotion.cosim.config import load_config
from selfmotion.cosim.output.results import read_results
from selfmotion.cosim.run.master import run

ROOT = Path(__file__).parent.parent
REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_rows.json").read_text())


@pytest.mark.parametrize("example", sorted(REFERENCE))
def test_example_results_are_unchanged(example: str, fmu_path: Path, tmp_path: Path) -> None:
    cfg = load_config(ROOT / "examples" / f"{example}.toml",
                      [f"fmu.path={json.dumps(str(fmu_path))}", "output.plots=false",
                       "stability.check=false"])
    summary = run(cfg, tmp_path, force=True, log=lambda m: None)
    assert summary["status"] == "completed"
    rows = read_results(tmp_path / "results.csv")
    for column, expected in REFERENCE[example].items():
        got = rows[column][::100]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=column)
