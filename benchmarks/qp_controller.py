"""Median controller time per step of the QP controller: persistent OSQP against
`qpsolvers.solve_qp` afresh every step, side by side on one recorded run.

    python benchmarks/qp_controller.py [--steps N] [--smoke] [--fmu PATH]

Records the states of a run of examples/qp_osqp.toml through the real FMU, then replays
them through both controllers, in alternating rounds of the whole sequence (so that one
controller does not evict the other's caches every step), and prints the medians, the p99
and their ratio, and the largest difference between the two controllers' torques. `--fmu` is
the plant FMU to use instead of the config's fmu.path. Writes only into a temporary folder
(and builds the FMU where fmu.path says if it is missing).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from selfmotion.cosim.config import load_config
from selfmotion.cosim.output.results import read_results
from selfmotion.cosim.run.master import make_controller, run
from selfmotion.cosim.run.task import Task

EXAMPLE = Path(__file__).parent.parent / "examples" / "qp_osqp.toml"


def fmu_override(fmu: Path | None) -> list[str]:
    """fmu.path = `fmu` (as a TOML string) if given."""
    if fmu is None:
        return []
    return [f"fmu.path={json.dumps(str(fmu.resolve()), ensure_ascii=False)}"]


def recorded_states(config: Path, steps: int, fmu: Path | None = None
                    ) -> list[tuple[float, np.ndarray, np.ndarray]]:
    cfg = load_config(config, [f"cosim.duration={steps * 1e-3}", "output.plots=false",
                               "stability.check=false", *fmu_override(fmu)])
    with tempfile.TemporaryDirectory() as tmp:
        run(cfg, Path(tmp), progress=False, log=lambda m: None)
        data = read_results(Path(tmp) / "results.csv")
    joints = range(1, cfg.plant_parameters.n + 1)
    q = np.stack([data[f"q[{i}]"] for i in joints], axis=1)
    qd = np.stack([data[f"qd[{i}]"] for i in joints], axis=1)
    return list(zip(data["time"], q, qd, strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--smoke", action="store_true", help="a few steps, for the tests")
    parser.add_argument("--config", type=Path, default=EXAMPLE)
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the config's "
                                                 "fmu.path)")
    args = parser.parse_args()
    steps = 20 if args.smoke else args.steps
    states = recorded_states(args.config, steps, args.fmu)
    cfg = load_config(args.config, fmu_override(args.fmu))
    fresh_cfg = dataclasses.replace(cfg, qp=dataclasses.replace(cfg.qp, persistent=False))
    controllers = {"osqp persistent": make_controller(Task.of(cfg)),
                   "qpsolvers.solve_qp(osqp)": make_controller(Task.of(fresh_cfg))}
    times: dict[str, list[float]] = {name: [] for name in controllers}
    torques: dict[str, list[np.ndarray]] = {name: [] for name in controllers}
    for _ in range(1 if args.smoke else args.rounds):
        for name, controller in controllers.items():
            torques[name] = []
            for t, q, qd in states:
                start = time.perf_counter()
                torques[name].append(controller.torque(t, q, qd))
                times[name].append(time.perf_counter() - start)
    a, b = (np.array(v) for v in torques.values())
    worst = float(np.max(np.abs(a - b)))
    medians = {name: float(np.median(v)) * 1e6 for name, v in times.items()}
    for name, value in medians.items():
        p99 = np.percentile(times[name], 99) * 1e6
        print(f"{name:<28} median {value:8.1f} us   p99 {p99:8.1f} us")
    ratio = medians["qpsolvers.solve_qp(osqp)"] / medians["osqp persistent"]
    print(f"ratio fresh/persistent: {ratio:.1f}x over {len(states)} steps; "
          f"largest torque difference {worst:.2e} N.m")


if __name__ == "__main__":
    main()
