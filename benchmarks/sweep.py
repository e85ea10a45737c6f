"""A sweep on Dask with 2 workers against the same points run one after the other.

    python benchmarks/sweep.py [--smoke] [--fmu PATH]

Both sides are `cosim.sweep.sweep` (the same bookkeeping: sweep.csv, sweep.png), one with
`workers=0` (in this process, one point after the other), one on Dask with 2 workers. They
run the same grid of 16 full runs (extended Jacobian, the paper's task, 20 s
simulated each) into fresh folders; the Dask side includes starting its LocalCluster.
Prints both times and the ratio. `--fmu` is the plant FMU to use instead of the example's
fmu.path. Writes only into a temporary folder (and builds the FMU where fmu.path says if it
is missing).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from selfmotion.cosim.sweep import parse_grid, sweep

CONFIG = Path(__file__).parent.parent / "examples" / "paper_fig5_extended_jacobian.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="two short points, for the tests")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the example's "
                                                 "fmu.path)")
    args = parser.parse_args()
    if args.smoke:
        grid, overrides = parse_grid(["cosim.step=0.001,0.002"]), ["cosim.duration=0.1"]
    else:
        grid = parse_grid(["obstacles.0.center=[0.22,0.12],[0.24,0.12],[0.22,0.14],[0.24,0.14]",
                           "cosim.step=0.001,0.0005", "cosim.coupling=gauss-seidel,jacobi"])
        overrides = ["cosim.duration=20.0"]
    overrides.append("output.plots=false")
    if args.fmu is not None:
        overrides.append(f"fmu.path={json.dumps(str(args.fmu.resolve()), ensure_ascii=False)}")
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        sweep(CONFIG, grid, Path(tmp) / "sequential", overrides, workers=0, progress=False,
              log=lambda m: None)
        sequential = time.perf_counter() - start
        start = time.perf_counter()
        rows = sweep(CONFIG, grid, Path(tmp) / "dask", overrides, workers=2, progress=False,
                     log=lambda m: None)
        parallel = time.perf_counter() - start
    n = len(rows)
    print(f"{n} points: one after the other {sequential:.2f} s, Dask with 2 workers "
          f"{parallel:.2f} s (cluster start included): {sequential / parallel:.2f}x")


if __name__ == "__main__":
    main()
