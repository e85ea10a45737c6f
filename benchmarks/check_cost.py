"""The stability check's cost on new tasks: a 5 × 5 grid of obstacle positions, every law.

    python benchmarks/check_cost.py [--spread 0.01] [--controllers LIST] [--smoke]

Moves the paper's obstacle (examples/paper_fig5_extended_jacobian.toml) over a 5 × 5 grid
±`--spread` m around its centre and, for each controller (the four of the registry and the
QP without its null-space objective), times `master.stability_check` of each position's
loop: computed each time (the kept reports are not read), after the set-up (start, law),
whose libraries are compiled once per controller before the clock starts. Prints per
controller the check's median and worst time, the verdicts and the range of h_max.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from selfmotion.cosim.config import load_config
from selfmotion.cosim.run.master import one_blas_thread, prepare, stability_check
from selfmotion.cosim.run.task import InfeasibleTask

CONFIG = Path(__file__).parent.parent / "examples" / "paper_fig5_extended_jacobian.toml"
CONTROLLERS = {"pseudo-inverse": ["controller.type=pseudo-inverse"],
               "gradient-projection": ["controller.type=gradient-projection"],
               "extended-jacobian": ["controller.type=extended-jacobian"],
               "qp": ["controller.type=qp"],
               "barrier-only": ["controller.type=qp", "qp.null_space_objective=false"]}
CENTER = (0.22, 0.12)
"""m: the paper's obstacle."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spread", type=float, default=0.01, help="m either side")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the example's "
                                                 "fmu.path)")
    parser.add_argument("--smoke", action="store_true", help="a 1 × 2 grid, two laws (tests)")
    args = parser.parse_args()
    fmu = [f"fmu.path={json.dumps(str(args.fmu.resolve()))}"] if args.fmu else []
    offsets = np.linspace(-args.spread, args.spread, 2 if args.smoke else 5)
    names = ["pseudo-inverse", "qp"] if args.smoke else args.controllers.split(",")
    grid = [(CENTER[0] + float(dx), CENTER[1] + float(dy)) for dx in offsets for dy in
            (offsets[:1] if args.smoke else offsets)]
    print(f"{'controller':20s} {'median s':>9s} {'worst s':>8s}  verdicts  h_max (ms)")
    with one_blas_thread():
        for name in names:
            times, verdicts, steps = [], [], []
            for k, (x, y) in enumerate([CENTER, *grid]):  # the paper's first: it compiles
                cfg = load_config(CONFIG, [*CONTROLLERS[name], *fmu, "output.plots=false",
                                           f"obstacles.0.center=[{x!r}, {y!r}]"])
                try:
                    setup = prepare(cfg, log=lambda m: None)
                except InfeasibleTask:
                    verdicts.extend(["infeasible"] if k else [])
                    continue
                start = time.perf_counter()
                report = stability_check(setup)
                if k == 0:
                    continue
                times.append(time.perf_counter() - start)
                verdicts.append("stable" if report.stable else "refused")
                if report.max_stable_step_s is not None:
                    steps.append(report.max_stable_step_s * 1e3)
            counts = ", ".join(f"{verdicts.count(v)} {v}" for v in sorted(set(verdicts)))
            span = f"{min(steps):.4g} to {max(steps):.4g}" if steps else "-"
            print(f"{name:20s} {statistics.median(times) if times else float('nan'):9.3f} "
                  f"{max(times, default=float('nan')):8.3f}  {counts}  {span}", flush=True)


if __name__ == "__main__":
    main()
