"""The co-simulation master and the `selfmotion` command line."""

from __future__ import annotations

import os
import sys

BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")
"""Set to 1 for the command (unless set): its matrices are a few joints wide, and BLAS
threads, started when numpy is imported, spin beside other runs on the same cores (a new
task's run 2.9 times as long beside two others on 2 cores, 1.6 with one thread:
benchmarks/load.py). A run in a notebook gets the limit from `master.run`."""


def main() -> int:
    """The `selfmotion` command (`selfmotion.cosim.cli.main`); Ctrl-C while it starts (its
    imports take about a second) ends it quietly too."""
    for name in BLAS_THREADS:  # before numpy is imported
        os.environ.setdefault(name, "1")
    try:
        if sys.argv[1:2] == ["run"] and "output.plots=false" not in \
                {a.replace(" ", "") for a in sys.argv}:
            from selfmotion.cosim.figures.plotter import start_early

            start_early()  # its imports beside ours (a run without figures closes it)
        from selfmotion.cosim.cli import main as command

        return command()
    except KeyboardInterrupt:
        print("selfmotion: interrupted (Ctrl-C)", file=sys.stderr)
        return 1
