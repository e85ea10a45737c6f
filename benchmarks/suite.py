"""Every controller on a suite of random tasks certified feasible (cosim/studies/suite.py).

    python benchmarks/suite.py [--tasks 100] [--seed 2026] [--robot PRESET] [--workers 2]
                               [--out DIR] [--smoke] [--fmu PATH]

Runs `selfmotion suite` with the four controllers of the registry and the QP without its
null-space objective (`barrier-only`, the QP before the suite) on the same tasks, and
prints suite.md (success rate, median and worst error and clearance, failures by class)
with the wall time of the whole suite and the number of libraries it compiled (those new
in the cache folder, robot/compiled.py; run with an empty $SELFMOTION_CACHE to count them
all). The seed is not one the controllers were tuned on
(that was 101). A second run into the same --out resumes: it reruns nothing. `--fmu` is the
plant FMU to use instead of the default fmu.path (build/<model identifier>.fmu, relative to
the working folder, built there if missing); without --out it writes only into a temporary
folder. `--robot` is the arm (robot.preset; default the PUMA): benchmarks/arms.py runs
this for the planar 4R and 7R arms.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from selfmotion.cosim.studies.suite import parse_controllers, suite
from selfmotion.robot.compiled import LIBRARY_SUFFIX, cache_folder

CONTROLLERS = ("pseudo-inverse,gradient-projection,extended-jacobian,qp,"
               "barrier-only:qp+qp.null_space_objective=false")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--robot", help="the arm (robot.preset; default puma560)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="keep the suite here (default: a temporary "
                                                 "folder)")
    parser.add_argument("--smoke", action="store_true", help="one task, for the tests")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: "
                                                 "build/<model identifier>.fmu)")
    args = parser.parse_args()
    print(run_suite(args.tasks, args.seed, args.robot, args.workers, args.out, args.smoke,
                    args.fmu))


def run_suite(tasks: int, seed: int, robot: str | None, workers: int, out: Path | None,
              smoke: bool, fmu: Path | None, controllers: str = CONTROLLERS) -> str:
    """The suite's suite.md with the wall time and the libraries compiled."""
    overrides = ["output.plots=false", *([f"robot.preset={robot}"] if robot else [])]
    if fmu is not None:
        overrides.append(f"fmu.path={json.dumps(str(fmu.resolve()), ensure_ascii=False)}")
    if smoke:
        tasks, workers = 1, 0
        overrides += ["cosim.step=0.002", "stability.check=false"]
    variants = parse_controllers(controllers)
    with tempfile.TemporaryDirectory() as tmp:
        out = out or Path(tmp) / "suite"
        before = set(cache_folder().glob(f"*{LIBRARY_SUFFIX}"))
        start = time.perf_counter()
        suite(tasks, seed, variants, out, overrides, workers=workers, progress=False,
              log=lambda m: None)
        wall = time.perf_counter() - start
        compiled = len(set(cache_folder().glob(f"*{LIBRARY_SUFFIX}")) - before)
        return ((out / "suite.md").read_text().rstrip() +
                f"\n\nwall time {wall:.0f} s for {tasks} tasks x {len(variants)} controllers "
                f"on {workers} workers, task drawing and certification included; {compiled} "
                "libraries compiled")


if __name__ == "__main__":
    main()
