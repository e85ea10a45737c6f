"""A sweep on Dask with 2 workers against the same points run one after the other.

    python benchmarks/sweep.py [--smoke] [--fmu PATH] [--results csv|arrow]

Both sides are `cosim.sweep.sweep` (the same bookkeeping: sweep.csv, sweep.png), one with
`workers=0` (in this process, one point after the other), one on Dask with 2 workers,
cluster start included. They run the same grid of 64 full runs of 2 s (the extended
Jacobian on the paper's task: 4 obstacle centres × 2 obstacle radii × 2 gains × 2 steps ×
2 couplings, each with its stability check) into fresh folders.

Every point is a new loop for both sides: its law (the obstacle and the gain change it) is
compiled once beforehand, by a first pass that is not timed, and before each timed side
the cache's index of laws and its kept starts and stability reports are emptied (as in
benchmarks/run_wall.py's cold run), so each point builds its law's expressions, finds its
start and runs its check, as the first sweep over a grid does once its laws are compiled.
The sides alternate (--rounds). Prints both medians, the ratio and points per second, with
the machine's load. `--fmu` is the plant FMU to use instead of the example's fmu.path.
Writes only into a temporary folder (and builds the FMU where fmu.path says if it is
missing).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from selfmotion.cosim.studies.sweep import parse_grid, sweep

CONFIG = Path(__file__).parent.parent / "examples" / "paper_fig5_extended_jacobian.toml"
GRID = ["obstacles.0.center=[0.22,0.12],[0.24,0.12],[0.22,0.14],[0.24,0.14]",
        "obstacles.0.radius=0.04,0.05", "controller.kp=10000,12500",
        "cosim.step=0.001,0.0005", "cosim.coupling=gauss-seidel,jacobi"]


def forget(cache: Path) -> None:
    """Empties what runs keep, the compiled libraries aside."""
    for kept in ("keys", "runs"):
        shutil.rmtree(cache / kept, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="two short points, for the tests")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the example's "
                                                 "fmu.path)")
    parser.add_argument("--results", choices=("csv", "arrow"), default="csv")
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    if args.smoke:
        grid, overrides = parse_grid(["cosim.step=0.001,0.002"]), ["cosim.duration=0.1"]
    else:
        grid, overrides = parse_grid(GRID), ["cosim.duration=2.0"]
    overrides += ["output.plots=false", f'output.results=["{args.results}"]']
    if args.fmu is not None:
        overrides.append(f"fmu.path={json.dumps(str(args.fmu.resolve()), ensure_ascii=False)}")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        os.environ["SELFMOTION_CACHE"] = str(cache)  # the workers inherit it

        def timed(name: str, workers: int) -> float:
            shutil.rmtree(Path(tmp) / name, ignore_errors=True)
            forget(cache)
            start = time.perf_counter()
            sweep(CONFIG, grid, Path(tmp) / name, overrides, workers=workers, progress=False,
                  log=lambda m: None)
            return time.perf_counter() - start

        timed("compile", 0)  # compiles every point's law (not timed)
        times: dict[str, list[float]] = {"one after the other": [], "Dask, 2 workers": []}
        for _ in range(1 if args.smoke else args.rounds):
            times["one after the other"].append(timed("sequential", 0))
            times["Dask, 2 workers"].append(timed("dask", 2))
    n = 1
    for _, values in grid:
        n *= len(values)
    sequential = statistics.median(times["one after the other"])
    parallel = statistics.median(times["Dask, 2 workers"])
    print(f"{n} points of {overrides[0].split('=')[1]} s, results {args.results}, load "
          f"average {os.getloadavg()[0]:.2f}: one after the other {sequential:.2f} s "
          f"({n / sequential:.2f} points/s), Dask with 2 workers {parallel:.2f} s "
          f"({n / parallel:.2f} points/s, cluster start included): {sequential / parallel:.2f}x")


if __name__ == "__main__":
    main()
