"""The per-step cost of the co-simulation loop, as ratios measured side by side in one run.

    python benchmarks/loop.py [--smoke] [--duration 200] [--rounds 3] [--memory] [--fmu PATH]
                              [--against REV]

The paper's task at h = 1 ms over --duration s of simulated time (the half-circle as long,
2 s at least), the master's set-up (start, compilation, extracting the FMU) done once
beforehand, the stability check off; alternating rounds of:

- **fmusim, plant alone**: the Reference-FMUs' simulator running the same plant FMU for the
  same steps (CS, its CSV out), when ../shared/tools/fmi-tools is there; per step = its
  whole process over the steps;
- **fmpy, plant alone**: `fmpy.simulate_fmu` with constant input;
- **compiled loop, EJ**: the master's loop in C (cosim/loop/compiled_loop.py) with the extended
  Jacobian: plant + controller + watch, the rows kept in memory;
- **compiled loop, EJ, results.csv**: the same writing results.csv (the writer thread,
  cosim/output/csv_sink.py);
- **Python loop, EJ**: the master's loop in Python on the same buffers (`compiled=False`),
  what every run used before the compiled loop, rows in memory and writing results.csv;
- **QP**: the QP controller (a Python law with OSQP: the Python loop), over --qp-duration s;
- with `--against REV` (e.g. the commit before the compiled loop), the same extended
  Jacobian and QP runs, rows in memory, and the extended Jacobian writing results.csv (the
  compiled and the Python loop, where REV has both) by the master of that commit (a git
  worktree of it in a temporary folder, its own process), in the same rounds: with a REV
  whose results.csv writer differs (85c26aa, the last with the writer process), the two
  writers side by side.

Prints the medians per step and the ratios (against REV, each round's too). `--memory` also
runs --duration s with the extended Jacobian writing results.csv and prints the resident
memory at 10 %, 50 % and 100 % of the run. `--fmu` is the plant FMU to use instead of the
examples' fmu.path. Writes only into temporary folders (and builds the FMU where fmu.path
says if it is missing).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from selfmotion.cosim.config import load_config
from selfmotion.cosim.loop.recorder import MemorySink
from selfmotion.cosim.output.csv_sink import CsvSink
from selfmotion.cosim.run.master import LoopOutcome, Setup, _simulate, loop, prepare, recorder_of
from selfmotion.fmu import contract

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
FMUSIM = ROOT.parent / "shared" / "tools" / "fmi-tools" / "bin" / "fmusim"
H = 1e-3


def overrides_of(duration: float, fmu: Path | None) -> list[str]:
    """The config overrides of every run: `duration` s (the half-circle as long, at least
    the paper's 2 s), no plots, no stability check, and fmu.path = `fmu` if given."""
    out = [f"cosim.duration={duration}", f"trajectory.duration={max(2.0, duration)}",
           "output.plots=false", "stability.check=false"]
    if fmu is not None:
        out.append(f"fmu.path={json.dumps(str(fmu.resolve()), ensure_ascii=False)}")
    return out


def fmusim(setup: Setup, duration: float, folder: Path) -> float:
    start = time.perf_counter()
    subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", str(duration),
                    "--output-interval", str(H), "--output-file", str(folder / "fmusim.csv"),
                    str(setup.fmu_path)], check=True, capture_output=True)
    return time.perf_counter() - start


def fmpy_floor(setup: Setup, duration: float) -> float:
    start_values = dict(zip(contract.starts(len(setup.q0)), setup.q0, strict=False))  # q0
    start = time.perf_counter()
    simulate_fmu(str(setup.fmu_path), stop_time=duration, step_size=H, output_interval=H,
                 start_values=start_values)
    return time.perf_counter() - start


def in_memory(setup: Setup, compiled: bool = True
              ) -> tuple[float, LoopOutcome, np.ndarray, list[str]]:
    """The loop with its rows kept in memory (FMU instantiation and the steps, timed): the
    wall time, the outcome, the rows and their header."""
    memory = MemorySink()
    recorder = recorder_of(setup, lambda header: memory)
    start = time.perf_counter()
    outcome = loop(setup, recorder, setup.cfg.cosim.coupling, False, lambda m: None,
                   compiled=compiled)
    wall = time.perf_counter() - start
    return wall, outcome, memory.rows(len(recorder.header)), recorder.header


def completed(setup: Setup, compiled: bool) -> float:
    """`in_memory`'s wall time of a run that must complete."""
    wall, outcome, _, _ = in_memory(setup, compiled)
    if outcome.status != "completed":
        raise SystemExit(f"{setup.cfg.name}: {outcome.status}: {outcome.reason}")
    return wall


def to_csv(setup: Setup, folder: Path, compiled: bool = True) -> float:
    """The loop writing results.csv (its sink made beforehand, as `run` makes it before the
    stability check), to the last row on disk: the wall time of a run that must complete."""
    recorder = recorder_of(setup, lambda header: CsvSink(folder / "results.csv", header))
    time.sleep(0.1)
    start = time.perf_counter()
    outcome = loop(setup, recorder, setup.cfg.cosim.coupling, False, lambda m: None,
                   compiled=compiled)
    wall = time.perf_counter() - start
    if outcome.status != "completed":
        raise SystemExit(f"{setup.cfg.name}: {outcome.status}: {outcome.reason}")
    return wall


EARLIER = """
import inspect, json, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])  # the folder whose selfmotion is the worktree
from selfmotion.cosim.config import load_config
from selfmotion.cosim.run.master import loop, prepare, recorder_of
from selfmotion.cosim.loop.recorder import MemorySink
try:
    from selfmotion.cosim.output.csv_sink import CsvSink
except ImportError:
    CsvSink = None
both_loops = "compiled" in inspect.signature(loop).parameters
per_step = {}
with tempfile.TemporaryDirectory() as tmp:
    for name, (overrides, csv, compiled) in json.loads(sys.argv[2]).items():
        if (csv and CsvSink is None) or (compiled is not None and not both_loops):
            continue
        setup = prepare(load_config(overrides.pop(0), overrides), log=lambda m: None)
        memory = MemorySink()
        recorder = recorder_of(setup, lambda header: CsvSink(Path(tmp) / "results.csv", header)
                               if csv else memory)
        time.sleep(0.1 if csv else 0.0)
        start = time.perf_counter()
        outcome = loop(setup, recorder, setup.cfg.cosim.coupling, False, lambda m: None,
                       **({} if compiled is None else {"compiled": compiled}))
        per_step[name] = (time.perf_counter() - start) / setup.cfg.steps
        assert outcome.status == "completed", outcome.reason
print(json.dumps(per_step))
"""
"""The runs of `in_memory` and `to_csv` by an earlier master, in its own process: each as
[config file, overrides...], results.csv or not, the compiled loop or not (None: its
default loop); a results.csv run where it has no `cosim.output.csv_sink`, and a run of
either loop where it has one loop only, are left out."""


class Earlier:
    """A git worktree of the commit `rev` in `folder`, importable as selfmotion."""

    def __init__(self, rev: str, folder: Path) -> None:
        self.tree, self.path = folder / "tree", folder / "path"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet",
                        str(self.tree), rev], check=True)
        self.path.mkdir()
        (self.path / "selfmotion").symlink_to(self.tree)

    def per_step(self, runs: dict[str, tuple[list[str], bool, bool | None]]
                 ) -> dict[str, float]:
        """s per step of each run (as EARLIER takes them)."""
        done = subprocess.run([sys.executable, "-c", EARLIER, str(self.path), json.dumps(runs)],
                              check=True, capture_output=True, text=True)
        return json.loads(done.stdout)

    def close(self) -> None:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                        str(self.tree)], check=True)


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def memory(setup: Setup) -> list[tuple[float, float]]:
    samples: list[tuple[float, float]] = []
    done = threading.Event()

    def watch() -> None:
        start = time.perf_counter()
        while not done.is_set():
            samples.append((time.perf_counter() - start, rss_mb()))
            time.sleep(0.02)

    thread = threading.Thread(target=watch)
    with tempfile.TemporaryDirectory() as tmp:
        recorder = recorder_of(setup, lambda header: CsvSink(Path(tmp) / "results.csv",
                                                              header))
        thread.start()
        _simulate(setup, recorder, False, lambda m: None)
        done.set()
        thread.join()
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a few steps, for the tests")
    parser.add_argument("--duration", type=float, default=200.0)
    parser.add_argument("--qp-duration", type=float, default=20.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--memory", action="store_true", help="also the memory run")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the examples' "
                                                 "fmu.path)")
    parser.add_argument("--against", metavar="REV", help="also an earlier commit's master")
    args = parser.parse_args()
    duration, qp_duration = (0.05, 0.05) if args.smoke else (args.duration, args.qp_duration)
    rounds = 1 if args.smoke else args.rounds
    ej = prepare(load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml",
                             overrides_of(duration, args.fmu)), log=lambda m: None)
    qp = prepare(load_config(EXAMPLES / "qp_osqp.toml", overrides_of(qp_duration, args.fmu)),
                 log=lambda m: None)
    steps, qp_steps = ej.cfg.steps, qp.cfg.steps
    times: dict[str, list[float]] = {}
    ej_run = [str(EXAMPLES / "paper_fig5_extended_jacobian.toml"),
              *overrides_of(duration, args.fmu or ej.fmu_path)]
    earlier_runs = {
        f"{args.against}, EJ": (ej_run, False, None),
        f"{args.against}, QP": ([str(EXAMPLES / "qp_osqp.toml"),
                                 *overrides_of(qp_duration, args.fmu or qp.fmu_path)],
                                False, None),
        **{f"{args.against}, {which} loop, EJ, results.csv": (ej_run, True, compiled)
           for compiled, which in ((True, "compiled"), (False, "Python"))}}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        earlier = Earlier(args.against, folder / "earlier") if args.against else None
        for _ in range(rounds):
            if earlier is not None:
                for name, value in earlier.per_step(earlier_runs).items():
                    times.setdefault(name, []).append(value)
            if FMUSIM.exists():
                times.setdefault("fmusim, plant alone", []).append(
                    fmusim(ej, duration, folder) / steps)
            times.setdefault("fmpy, plant alone", []).append(fmpy_floor(ej, duration) / steps)
            times.setdefault("compiled loop, EJ", []).append(completed(ej, True) / steps)
            times.setdefault("compiled loop, EJ, results.csv", []).append(
                to_csv(ej, folder) / steps)
            times.setdefault("Python loop, EJ", []).append(completed(ej, False) / steps)
            times.setdefault("Python loop, EJ, results.csv", []).append(
                to_csv(ej, folder, False) / steps)
            times.setdefault("QP (Python loop)", []).append(completed(qp, True) / qp_steps)
        if earlier is not None:
            earlier.close()
    us = {name: statistics.median(v) * 1e6 for name, v in times.items()}
    print(f"{steps} steps of {H * 1e3:g} ms (QP: {qp_steps}), median of {rounds} rounds, "
          f"load average {os.getloadavg()[0]:.2f}")
    for name, value in us.items():
        print(f"  {name:<34} {value:7.2f} us/step")
    compiled = us["compiled loop, EJ"]
    print(f"Python loop / compiled loop (EJ): {us['Python loop, EJ'] / compiled:.2f}x")
    if "fmusim, plant alone" in us:
        print(f"compiled loop (EJ) / fmusim plant alone: "
              f"{compiled / us['fmusim, plant alone']:.2f}x")
    print(f"QP / compiled loop (EJ): {us['QP (Python loop)'] / compiled:.2f}x")
    print(f"results.csv's cost: {us['compiled loop, EJ, results.csv'] - compiled:.2f} us/step "
          f"in the compiled loop, {us['Python loop, EJ, results.csv'] - us['Python loop, EJ']:.2f}"
          f" in the Python loop (EJ)")
    if args.against:
        print(f"{args.against}'s loop / compiled loop (EJ): "
              f"{us[f'{args.against}, EJ'] / compiled:.2f}x; QP now / {args.against}'s QP: "
              f"{us['QP (Python loop)'] / us[f'{args.against}, QP']:.2f}x")
        for which in ("compiled", "Python"):
            then = times.get(f"{args.against}, {which} loop, EJ, results.csv")
            if then:
                ratios = [now / before for now, before in zip(
                    times[f"{which} loop, EJ, results.csv"], then, strict=True)]
                print(f"{which} loop (EJ) writing results.csv, now / {args.against}: "
                      f"{statistics.median(ratios):.3f}x (rounds: "
                      f"{', '.join(f'{r:.3f}' for r in ratios)})")
    if args.memory:
        samples = memory(ej)
        if samples:
            at = [samples[min(int(f * len(samples)), len(samples) - 1)][1]
                  for f in (0.1, 0.5, 1.0)]
            print(f"resident memory over a {duration:g} s run writing results.csv: "
                  f"{at[0]:.1f} MB at 10 %, {at[1]:.1f} MB at 50 %, {at[2]:.1f} MB at the end")


if __name__ == "__main__":
    main()
