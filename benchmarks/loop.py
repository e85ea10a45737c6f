"""The per-step cost of the co-simulation loop, as ratios measured side by side in one run.

    python benchmarks/loop.py [--smoke] [--memory] [--fmu PATH]

For the paper's task at h = 1 ms over 2 s it times, alternating rounds:

- the floor: the plant FMU alone, stepped by `fmpy.simulate_fmu` with constant input;
- our master (`selfmotion.cosim.master`) with each controller, the set-up done once
  beforehand and the CSV writer started, as `run` does during the stability check (the
  loop, the FMU's instantiation and the results on disk are timed);
- the same master with the extended Jacobian and its rows kept in memory: what writing
  results.csv costs;
- a naive reference loop: fmpy's `FMU2Slave` calls with Python lists, the extended-Jacobian
  law evaluated as a CasADi SX Function on numpy arrays, rows kept in a list;

and prints the medians and the ratios. `--memory` also runs 60 s of simulated time with the
extended Jacobian and prints the resident memory at 10 %, 50 % and 100 % of the run. `--fmu`
is the plant FMU to use instead of the examples' fmu.path. Writes only into temporary
folders (and builds the FMU where fmu.path says if it is missing).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave

from selfmotion.cosim.config import load_config
from selfmotion.cosim.csv_sink import CsvSink
from selfmotion.cosim.master import Setup, _simulate, prepare, recorder_of
from selfmotion.cosim.recorder import MemorySink, Recorder

EXAMPLES = Path(__file__).parent.parent / "examples"
CONTROLLERS = {
    "pseudo-inverse": "paper_fig2_pinv.toml",
    "gradient-projection": "paper_gradient_projection.toml",
    "extended-jacobian": "paper_fig5_extended_jacobian.toml",
    "qp": "qp_osqp.toml",
}


def overrides_of(duration: float, fmu: Path | None) -> list[str]:
    """The config overrides of every run: `duration` s, no plots, no stability check, and
    fmu.path = `fmu` if given (as a TOML string)."""
    out = [f"cosim.duration={duration}", "output.plots=false", "stability.check=false"]
    if fmu is not None:
        out.append(f"fmu.path={json.dumps(str(fmu.resolve()), ensure_ascii=False)}")
    return out


def floor(setup: Setup, duration: float, h: float) -> float:
    start = {f"q[{i + 1}]": v for i, v in enumerate(setup.q0)}
    t = time.perf_counter()
    simulate_fmu(str(setup.fmu_path), stop_time=duration, step_size=h, output_interval=h,
                 start_values=start)
    return time.perf_counter() - t


def run_recorder(setup: Setup, folder: Path) -> Recorder:
    """The run's recorder writing results.csv, its writer started (in `run`, during the
    stability check)."""
    return recorder_of(setup, lambda header: CsvSink(folder / "results.csv", header))


def master(setup: Setup, folder: Path | None) -> float:
    """The run into results.csv in `folder`, or (None) with its rows kept in memory."""
    if folder is None:
        sink = MemorySink()
        recorder = recorder_of(setup, lambda header: sink)
    else:
        recorder = run_recorder(setup, folder)
        time.sleep(0.1)  # the writer starts (15 ms) while `run`'s stability check runs
    t = time.perf_counter()
    _simulate(setup, recorder, False, lambda m: None)
    return time.perf_counter() - t


def naive(setup: Setup, duration: float, h: float) -> float:
    """The straightforward loop a first script would be."""
    law = setup.controller.law  # the SX Function of (q, qd, xd, xd_dot, xd_ddot)
    md = read_model_description(str(setup.fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    t0 = time.perf_counter()
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=_unzip(setup.fmu_path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="naive")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    n = setup.model.n
    joints = range(1, n + 1)
    fmu.setReal([vr[f"q[{i}]"] for i in joints], list(setup.q0))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outputs = [vr[n] for n in (*(f"q[{i}]" for i in joints), *(f"qd[{i}]" for i in joints),
                               "x[1]", "x[2]")]
    inputs = [vr[f"tau[{i}]"] for i in joints]
    rows = []
    for k in range(int(round(duration / h))):
        t = k * h
        y = np.array(fmu.getReal(outputs))
        xd, xd_dot, xd_ddot = setup.trajectory(t)
        tau = law(y[:n], y[n:2 * n], xd, xd_dot, xd_ddot)
        tau = np.array(tau[0] if isinstance(tau, tuple | list) else tau).ravel()
        rows.append([t, *y, *tau])
        fmu.setReal(inputs, list(tau))
        fmu.doStep(t, h)
    fmu.terminate()
    fmu.freeInstance()
    return time.perf_counter() - t0


def _unzip(path: Path) -> str:
    from fmpy import extract

    return extract(str(path))


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def memory(duration: float, fmu: Path | None) -> list[tuple[float, float]]:
    cfg = load_config(EXAMPLES / CONTROLLERS["extended-jacobian"], overrides_of(duration, fmu))
    setup = prepare(cfg, log=lambda m: None)
    samples: list[tuple[float, float]] = []
    done = threading.Event()

    def watch() -> None:
        start = time.perf_counter()
        while not done.is_set():
            samples.append((time.perf_counter() - start, rss_mb()))
            time.sleep(0.05)

    thread = threading.Thread(target=watch)
    with tempfile.TemporaryDirectory() as tmp:
        thread.start()
        _simulate(setup, run_recorder(setup, Path(tmp)), False, lambda m: None)
        done.set()
        thread.join()
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a few steps, for the tests")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--memory", action="store_true", help="also the 60 s memory run")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the examples' "
                                                 "fmu.path)")
    args = parser.parse_args()
    duration, h = (0.02, 1e-3) if args.smoke else (2.0, 1e-3)
    rounds = 1 if args.smoke else args.rounds
    setups = {}
    for name, file in CONTROLLERS.items():
        cfg = load_config(EXAMPLES / file, overrides_of(duration, args.fmu))
        setups[name] = prepare(cfg, log=lambda m: None)
    times: dict[str, list[float]] = {"floor (fmpy.simulate_fmu)": [], "naive loop (EJ)": []}
    times.update({f"master, {n}": [] for n in CONTROLLERS})
    times["master, EJ, rows in memory"] = []
    ej = setups["extended-jacobian"]
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            times["floor (fmpy.simulate_fmu)"].append(floor(ej, duration, h))
            for name, setup in setups.items():
                times[f"master, {name}"].append(master(setup, Path(tmp)))
            times["master, EJ, rows in memory"].append(master(ej, None))
            times["naive loop (EJ)"].append(naive(ej, duration, h))
    medians = {k: statistics.median(v) for k, v in times.items()}
    base = medians["floor (fmpy.simulate_fmu)"]
    steps = int(round(duration / h))
    print(f"{steps} steps of {h * 1e3:g} ms, median of {rounds} rounds")
    for name, value in medians.items():
        print(f"  {name:<32} {value * 1e3:8.1f} ms  {value / steps * 1e6:7.1f} us/step  "
              f"{value / base:5.2f}x floor")
    print(f"naive / master(extended-jacobian): "
          f"{medians['naive loop (EJ)'] / medians['master, extended-jacobian']:.1f}x")
    if args.memory:
        samples = memory(2.0 if args.smoke else 60.0, args.fmu)
        if samples:
            at = [samples[min(int(f * len(samples)), len(samples) - 1)][1]
                  for f in (0.1, 0.5, 1.0)]
            print(f"resident memory over a {'2' if args.smoke else '60'} s run: "
                  f"{at[0]:.1f} MB at 10 %, {at[1]:.1f} MB at 50 %, {at[2]:.1f} MB at the end")


if __name__ == "__main__":
    main()
