"""Exported loops on random tasks: does every tool run what the master runs?

For each of --tasks random tasks certified feasible (the suite's draw, --seed) and each
controller, the loop is run natively, exported (`selfmotion export`, FMI --fmi), run back
through its SSP (`selfmotion run X.ssp`) and, when ../shared/tools/fmi-tools is there, in
OMSimulator; printed per run: the native outcome, max |q_SSP − q_native| and
max |q_OMSimulator − q_native| over the run (rad), the controller's median time per step
natively and as an FMU in the master (µs), and the walls, side by side in one run.

    python benchmarks/export.py [--tasks 3] [--seed 2026] [--fmi 2] [--controllers LIST]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.io

from selfmotion.cosim.cli import main as selfmotion
from selfmotion.cosim.config import LAWS, load_config
from selfmotion.cosim.exchange.export import export
from selfmotion.cosim.run.master import run
from selfmotion.cosim.studies.suite import Arm, draw_tasks

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "examples" / "paper_fig5_extended_jacobian.toml"
OMSIMULATOR = ROOT.parent / "shared" / "tools" / "fmi-tools" / "bin" / "OMSimulator"


def _q(rows_or_mat: Path, times: np.ndarray) -> np.ndarray:
    """q (N×3) at `times` from a results.csv or an OMSimulator .mat."""
    if rows_or_mat.suffix == ".csv":
        rows = np.genfromtxt(rows_or_mat, delimiter=",", names=True)
        return np.column_stack([rows[f"q{i}"] for i in (1, 2, 3)])
    m = scipy.io.loadmat(str(rows_or_mat), chars_as_strings=False)
    names = ["".join(m["name"][:, k]).rstrip() for k in range(m["name"].shape[1])]
    data, info = m["data_2"], m["dataInfo"]
    t = data[0]
    last = np.sort(len(t) - 1 - np.unique(t[::-1], return_index=True)[1])
    q = []
    for i in (1, 2, 3):
        k = next(j for j, name in enumerate(names) if name.endswith(f"plant.q[{i}]"))
        q.append(np.interp(times, t[last], np.sign(info[1, k]) * data[abs(info[1, k]) - 1][last]))
    return np.column_stack(q)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=3)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=2)
    parser.add_argument("--controllers", default=",".join(LAWS))
    args = parser.parse_args()
    base = load_config(BASE, ["output.plots=false"])
    tasks, _ = draw_tasks(args.tasks, args.seed, Arm(base), lambda m: None)
    print(f"{'task':<6}{'controller':<22}{'native':<11}{'|dq| SSP':>10}{'|dq| OMS':>10}"
          f"{'ctrl us':>9}{'FMU us':>8}{'export s':>10}{'native s':>10}{'SSP s':>8}"
          f"{'OMS s':>8}", flush=True)
    worst = {"ssp": 0.0, "oms": 0.0}
    with tempfile.TemporaryDirectory(prefix="selfmotion-export-") as tmp:
        for k, task in enumerate(tasks):
            for controller in args.controllers.split(","):
                folder = Path(tmp) / f"t{k}-{controller}"
                cfg = load_config(BASE, [f"controller.type={controller}", "output.plots=false",
                                         "name=task", *task.overrides()])
                start = time.perf_counter()
                summary = run(cfg, folder / "native", force=True, log=lambda m: None)
                native_s = time.perf_counter() - start
                start = time.perf_counter()
                written = export(cfg, folder / "loop", args.fmi, log=lambda m: None)
                export_s = time.perf_counter() - start
                times = np.genfromtxt(folder / "native" / "results.csv", delimiter=",",
                                      names=True)["time"]
                q = _q(folder / "native" / "results.csv", times)
                start = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()), \
                        contextlib.redirect_stderr(io.StringIO()):
                    selfmotion(["run", str(written["ssp"]), "--out", str(folder / "ssp"),
                                "--quiet", "--force"])
                ssp_s = time.perf_counter() - start
                dq_ssp = float(np.max(np.abs(_q(folder / "ssp" / "results.csv", times) - q)))
                dq_oms, oms_s = float("nan"), float("nan")
                if OMSIMULATOR.is_file():
                    start = time.perf_counter()
                    subprocess.run([str(OMSIMULATOR), str(written["ssp"]), "--mode=cs",
                                    f"--stopTime={cfg.duration}", f"--tempDir={folder}",
                                    f"--resultFile={folder / 'oms.mat'}"],
                                   capture_output=True, cwd=folder, check=False)
                    oms_s = time.perf_counter() - start
                    dq_oms = float(np.max(np.abs(_q(folder / "oms.mat", times) - q)))
                worst["ssp"] = max(worst["ssp"], dq_ssp)
                worst["oms"] = np.nanmax([worst["oms"], dq_oms])
                fmu = json.loads((folder / "ssp" / "summary.json").read_text())
                print(f"t{k:<5}{controller:<22}{summary['status']:<11}{dq_ssp:>10.1e}"
                      f"{dq_oms:>10.1e}{summary['controller_median_us']:>9.1f}"
                      f"{fmu['controller_median_us']:>8.1f}{export_s:>10.1f}{native_s:>10.2f}"
                      f"{ssp_s:>8.2f}{oms_s:>8.2f}", flush=True)
    print(f"worst |dq|: SSP {worst['ssp']:.1e} rad, OMSimulator {worst['oms']:.1e} rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
