"""A new task's run alone, and beside other selfmotion runs on the same cores.

    python benchmarks/load.py [--rounds 3] [--beside 2] [--example NAME] [--blas-threads N]
                              [--fmu PATH] [--smoke]

Each round runs the example (default the Fig. 5 loop) with an obstacle position never run
before (a new stability check and start; the compiled laws warm) alone, then `--beside`
more such runs started with it, and prints the wall times and the ratio of the loaded run
to the one alone, median over the rounds. The command starts with one BLAS thread unless
OPENBLAS_NUM_THREADS is set (cosim/__init__.py `BLAS_THREADS`); `--blas-threads N` sets it
in the runs, to compare (N = 2 on this machine: the threads numpy starts by default).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def started(config: Path, center: tuple[float, float], out: Path, env: dict[str, str],
            overrides: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "selfmotion", "run", str(config), "--quiet", "--out", str(out),
         *[a for o in overrides for a in ("--set", o)], "--set",
         f"obstacles.0.center=[{center[0]!r},{center[1]!r}]"],
        cwd=out.parent, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def timed(processes: list[subprocess.Popen]) -> float:
    """The wall time until the first of `processes` ends (all are waited for)."""
    start = time.perf_counter()
    processes[0].wait()
    first = time.perf_counter() - start
    for p in processes[1:]:
        p.wait()
    failed = [p.args[-1] for p in processes if p.returncode not in (0, 5)]  # 5: a failed verdict
    if failed:
        raise SystemExit(f"runs failed: {', '.join(failed)}")
    return first


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--beside", type=int, default=2)
    parser.add_argument("--example", default="paper_fig5_extended_jacobian.toml")
    parser.add_argument("--blas-threads", type=int)
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the example's)")
    parser.add_argument("--smoke", action="store_true", help="one short round, for the tests")
    args = parser.parse_args()
    overrides = ["output.plots=false"]
    if args.fmu is not None:
        overrides.append(f"fmu.path={json.dumps(str(args.fmu.resolve()))}")
    if args.smoke:
        args.rounds, args.beside = 1, 1
        overrides += ["cosim.duration=0.2", "stability.check=false"]
    config = ROOT / "examples" / args.example
    env = dict(os.environ)
    if args.blas_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = str(args.blas_threads)
    rng = np.random.default_rng()  # unseeded: positions no earlier run kept a check of
    alone, loaded = [], []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        subprocess.run([sys.executable, "-m", "selfmotion", "run", str(config), "--quiet",
                        "--out", str(folder / "warm"),
                        *[a for o in overrides for a in ("--set", o)]],
                       cwd=folder, env=env, check=False, capture_output=True)

        def center() -> tuple[float, float]:
            return (round(0.22 + rng.uniform(-0.01, 0.01), 6),
                    round(0.12 + rng.uniform(-0.01, 0.01), 6))

        for k in range(args.rounds):
            alone.append(timed([started(config, center(), folder / f"a{k}", env, overrides)]))
            loaded.append(timed([started(config, center(), folder / f"l{k}-{j}", env,
                                         overrides) for j in range(args.beside + 1)]))
    a, b = statistics.median(alone), statistics.median(loaded)
    print(f"{args.example}, a new obstacle position per run, {os.cpu_count()} cores, "
          f"OPENBLAS_NUM_THREADS={env.get('OPENBLAS_NUM_THREADS', 'unset (the command: 1)')}")
    print(f"alone: {a:.2f} s (median of {args.rounds}: {', '.join(f'{t:.2f}' for t in alone)})")
    print(f"beside {args.beside} others: {b:.2f} s ({', '.join(f'{t:.2f}' for t in loaded)})")
    print(f"ratio {b / a:.2f}")


if __name__ == "__main__":
    main()
