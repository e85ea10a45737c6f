"""What a user waits for: the whole `selfmotion run` process, cold and warm, side by side.

    python benchmarks/run_wall.py [--smoke] [--rounds 5] [--fmu PATH] [--config TOML]

The Fig. 5 run (2 s at 1 ms), as a new process each time, in alternating rounds:

- **cold**: nothing kept from an earlier run of the config: the cache's index of laws by
  what they are made from and its kept starts and stability reports are emptied, so the run
  builds its law's and recorder's expressions, generates their C, finds the start and runs
  the stability check; the compiled libraries (named by the hash of their C) stay, as the
  compiler's output did before these caches existed;
- **warm**: the same config run before;
- **warm with plots**: the same with its four figures;
- **OMSimulator, plant alone**: the plant FMU for the same 2 s at 1 ms (CS, CSV out), when
  ../shared/tools/fmi-tools is there.

Plots are off except in the third. Once, before the rounds, a **first run** with an empty
cache (the compiler too) is timed. Prints the medians and the ratios, with the machine's
load. Writes only into temporary folders.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TOOLS = ROOT.parent / "shared" / "tools" / "fmi-tools" / "bin"


def timed(cmd: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    result = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if result.returncode not in (0, 5):
        raise SystemExit(f"{' '.join(cmd)} failed ({result.returncode}): {result.stderr[-2000:]}")
    return wall


def forget(cache: Path) -> None:
    """Empties what the runs keep, the compiled libraries aside."""
    shutil.rmtree(cache / "keys", ignore_errors=True)
    for path in (cache / "runs").glob("*.json"):
        path.unlink()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help="one short round, for the tests")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: built into the "
                                                 "temporary folder)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--config", default=str(ROOT / "examples" /
                                                "paper_fig5_extended_jacobian.toml"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="selfmotion-wall-") as tmp:
        cache, out = Path(tmp) / "cache", Path(tmp) / "out"
        env = {**os.environ, "SELFMOTION_CACHE": str(cache)}
        fmu = args.fmu.resolve() if args.fmu else Path(tmp) / "plant.fmu"
        base = [sys.executable, "-m", "selfmotion", "run", args.config, "--quiet",
                "--out", str(out), "--set", f"fmu.path={json.dumps(str(fmu))}"]
        if args.smoke:
            base += ["--set", "cosim.duration=0.2"]
        no_plots = [*base, "--set", "output.plots=false"]
        if args.fmu is None:
            subprocess.run([sys.executable, "-m", "selfmotion", "fmu", "build", "--out",
                            str(fmu)], cwd=ROOT, env=env, check=True, capture_output=True)
        first = timed(no_plots, env)
        rows: dict[str, list[float]] = {"cold": [], "warm": [], "warm with plots": []}
        oms = TOOLS / "OMSimulator"
        if oms.exists():
            rows["OMSimulator, plant alone"] = []
        for _ in range(1 if args.smoke else args.rounds):
            forget(cache)
            rows["cold"].append(timed(no_plots, env))
            rows["warm"].append(timed(no_plots, env))
            rows["warm with plots"].append(timed(base, env))
            if oms.exists():
                rows["OMSimulator, plant alone"].append(timed(
                    [str(oms), str(fmu), "--mode=cs", "--stopTime=2", "--stepSize=1e-3",
                     f"--resultFile={Path(tmp) / 'oms.csv'}"], env))
    medians = {name: statistics.median(values) for name, values in rows.items()}
    print(f"load average {os.getloadavg()[0]:.2f}; {args.rounds} rounds; medians")
    print(f"{'first run (empty cache, the compiler too)':<44}{first:8.3f} s")
    for name, value in medians.items():
        print(f"{name:<44}{value:8.3f} s")
    print(f"plots cost {medians['warm with plots'] - medians['warm']:.3f} s more")
    if "OMSimulator, plant alone" in medians:
        ratio = medians["warm"] / medians["OMSimulator, plant alone"]
        print(f"warm / OMSimulator plant alone: {ratio:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
