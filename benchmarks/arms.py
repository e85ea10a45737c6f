"""The controllers on the suite's random certified tasks of the planar 4R and 7R arms.

    python benchmarks/arms.py [--tasks 100] [--seed 2026] [--workers 2] [--out DIR]

For each arm (planar-4r, planar-7r; docs/robots.md) runs `selfmotion suite --robot ARM`
(cosim/studies/suite.py: the same distribution of tasks as the PUMA's, sized to the arm's
reach, each certified by the planner of robot/planner.py) with the four controllers of the
registry, and prints each suite.md (success rates, failures by class) with its wall time.
The plant FMUs are built into a temporary folder; `--out DIR` keeps DIR/ARM/ (the tasks,
every run folder, suite.csv).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from suite import run_suite

from selfmotion.cosim.config import LAWS
from selfmotion.fmu import build_fmu, default_path
from selfmotion.robot import PRESETS

ARMS = ("planar-4r", "planar-7r")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="keep the suites here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for arm in ARMS:
            fmu = build_fmu(Path(tmp) / default_path(PRESETS[arm]).name, PRESETS[arm])
            out = args.out / arm if args.out else None
            print(f"## {arm}\n")
            print(run_suite(args.tasks, args.seed, arm, args.workers, out, False, fmu,
                            ",".join(LAWS)).replace("# Suite\n", ""))
            print()


if __name__ == "__main__":
    main()
