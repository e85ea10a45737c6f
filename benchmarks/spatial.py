"""Cost per step on the spatial Panda beside the planar PUMA, measured side by side.

    python benchmarks/spatial.py [--rounds 5] [--smoke] [--fmu PATH]

Cells (rows), each the master's loop with its rows in memory (benchmarks/loop.py
`in_memory`: FMU instantiation and the steps, timed, divided by the steps; the set-up,
`prepare`, done beforehand and not timed; h = 1 ms, stability check and plots off):

- the extended Jacobian's compiled loop: the paper's Fig. 5 task on the planar PUMA
  (examples/paper_fig5_extended_jacobian.toml, m = 2, r = 1) and the Panda with its tool's
  orientation held (examples/panda_extended_jacobian.toml, m = 6, r = 1);
- the QP, natively (its law in Python around OSQP): examples/qp_osqp.toml on the PUMA and
  the Panda example with `controller.type = "qp"`;
- the QP as a controller FMU (`selfmotion export`, then `controller.type = "fmu"` on the
  exported FMU: its C QP inside, the master calling it through FMI).

The cells are timed in alternating rounds (each round runs every cell once) and the
medians printed, with the ratio of each Panda cell to the PUMA's of the same kind and the
law's median call (`law us`, the loop's controller time). `--fmu` is the planar PUMA's
plant FMU (default: built in the temporary folder, as the Panda's is). `--smoke` (for the
tests): 0.05 s runs, one round, and no controller-FMU cells (their export, two minutes of
gcc cold, is tests/test_spatial_examples.py's). Writes only into a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from loop import in_memory  # benchmarks/loop.py, beside this script  # noqa: E402

from selfmotion.cosim.config import load_config  # noqa: E402
from selfmotion.cosim.exchange.export import export  # noqa: E402
from selfmotion.cosim.run.master import Setup, prepare  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
KINDS = (("extended Jacobian, compiled", "paper_fig5_extended_jacobian.toml",
          "panda_extended_jacobian.toml", []),
         ("QP, native", "qp_osqp.toml", "panda_extended_jacobian.toml",
          ["controller.type='qp'"]),
         ("QP, controller FMU", "qp_osqp.toml", "panda_extended_jacobian.toml",
          ["controller.type='qp'"]))
OFF = ["stability.check=false", "output.plots=false"]


def _quiet(message: str) -> None:
    """No log."""


class Cell:
    def __init__(self, kind: str, arm: str, config: Path, overrides: list[str],
                 folder: Path, as_fmu: bool, plant: Path | None) -> None:
        self.kind, self.arm = kind, arm
        plant = plant or folder.parent / f"{arm}.fmu"
        fmu = f"fmu.path={json.dumps(str(plant))}"
        cfg = load_config(config, [fmu, *OFF, *overrides])
        if as_fmu:
            files = export(cfg, folder / f"{config.stem}-export", log=_quiet)
            path = json.dumps(str(files["controller"]))
            cfg = load_config(config, [fmu, *OFF, *overrides, "controller.type='fmu'",
                                       f"controller_fmu.path={path}"])
        self.setup: Setup = prepare(cfg, log=_quiet)
        self.walls: list[float] = []
        self.law_us: list[float] = []

    def measure(self) -> None:
        wall, outcome, _, _ = in_memory(self.setup)
        if outcome.status != "completed":
            raise SystemExit(f"{self.kind} on {self.arm}: {outcome.status}: {outcome.reason}")
        self.walls.append(wall / self.setup.cfg.steps)
        timed = outcome.controller_time[np.isfinite(outcome.controller_time)]
        if len(timed):
            self.law_us.append(1e6 * float(np.median(timed)))

    @property
    def us(self) -> float:
        return 1e6 * statistics.median(self.walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--smoke", action="store_true", help="0.05 s runs, one round")
    parser.add_argument("--fmu", type=Path, help="the planar PUMA's plant FMU")
    args = parser.parse_args()
    rounds = 1 if args.smoke else args.rounds
    duration = ["cosim.duration=0.05"] if args.smoke else []
    with tempfile.TemporaryDirectory() as tmp:
        cells = []
        for kind, puma, panda, overrides in KINDS[:2] if args.smoke else KINDS:
            for arm, config in (("puma560", puma), ("panda", panda)):
                cells.append(Cell(kind, arm, EXAMPLES / config, [*overrides, *duration],
                                  Path(tmp) / f"{len(cells)}", "FMU" in kind,
                                  args.fmu if arm == "puma560" else None))
        load = os.getloadavg()[0]
        for _ in range(rounds):
            for cell in cells:
                cell.measure()
        print(f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after; "
              f"{rounds} rounds, medians")
        print("| loop | arm | n | m | us/step | law us | panda / puma |")
        print("|---|---|---|---|---|---|---|")
        for k in range(0, len(cells), 2):
            for cell in cells[k:k + 2]:
                params = cell.setup.model.params
                law = f"{statistics.median(cell.law_us):.1f}" if cell.law_us else "–"
                ratio = f"{cell.us / cells[k].us:.2f}" if cell is not cells[k] else "1"
                print(f"| {cell.kind} | {cell.arm} | {params.n} | {params.task_dimension} | "
                      f"{cell.us:.1f} | {law} | {ratio} |")


if __name__ == "__main__":
    main()
