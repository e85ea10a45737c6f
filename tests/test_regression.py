"""The examples give the results they gave before the robot seam (issue 11), to 1e-12.

tests/data/reference_rows.json holds every 100th row of results.csv (all columns but the
timings) of each example, written by the code before the arm became a parameter; qp_osqp's
rewritten when the planned self-motion's rate became continuous (issue 12: it jumped at
every sample of the plan). They were written to 12 significant digits (results.csv's %.12g
then; it is exact now): a value may differ from its reference by that rounding, and by
`SCALED` of its column's scale (at least 1). The laws compiled with the task's numbers as
parameters (controllers/tunable.py) are not bit-equal to those with the numbers folded
into their C by CasADi (x·2·3 → 6·x): a few ulps a call (4e-15 of τ), which the closed
loop's gains bring to 5e-15 rad in q and about 4e-12 of the torques' scale; and a QP
solved to OSQP's eps (1e-7) at its iteration limit, as in the blocked task's soft QP,
takes other iterations from other ulps (`SCALED_QP`)."""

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
SCALED = 1e-11
SCALED_QP = {"qp_blocked": 1e-4}
"""The blocked task: q within 2e-7 rad of its reference, τ within 2e-3 N·m; its OSQP
iterations (a count of the solver's path) are not compared."""


@pytest.mark.parametrize("example", sorted(REFERENCE))
def test_example_results_are_unchanged(example: str, fmu_path: Path, tmp_path: Path) -> None:
    cfg = load_config(ROOT / "examples" / f"{example}.toml",
                      [f"fmu.path={json.dumps(str(fmu_path))}", "output.plots=false",
                       "stability.check=false"])
    summary = run(cfg, tmp_path, force=True, log=lambda m: None)
    assert summary["status"] == "completed"
    rows = read_results(tmp_path / "results.csv")
    for column, expected in REFERENCE[example].items():
        if example in SCALED_QP and column == "qp_iterations":
            continue
        got, expected = rows[column][::100], np.asarray(expected, dtype=float)
        magnitude = np.abs(expected)
        digits = np.floor(np.log10(np.where(magnitude > 0, magnitude, 1.0)))
        written = 0.5 * 10.0 ** (digits - 11)  # half a unit of the 12th significant digit
        scale = max(1.0, float(np.nanmax(magnitude, initial=0.0)))
        allowed = written + SCALED_QP.get(example, SCALED) * scale
        np.testing.assert_array_less(np.abs(got - expected), allowed, err_msg=column)
