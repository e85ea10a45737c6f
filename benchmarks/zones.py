"""What a law compiled for more zones than its task has would cost per step: a zone count as
a maximum, the extra zones masked.

    python benchmarks/zones.py [--extra 2] [--rounds 5] [--fmu PATH] [--smoke]

The paper's task (examples/paper_fig5_extended_jacobian.toml: one obstacle and the
virtual zone) with each law, and the same with `--extra` more obstacles far from the arm
(5 m away: their rows and penalties are computed every step but never matter, as masked
zones' would be): the law's time per step (`torque`, after a reset, over the states of the
task's own nominal run), median of --rounds alternating rounds, and the ratio. A library
compiled for the largest zone count would make every task with fewer zones pay that ratio.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from selfmotion.cosim.config import load_config
from selfmotion.cosim.run.master import nominal_run, one_blas_thread, prepare
from selfmotion.fmu import contract

CONFIG = Path(__file__).parent.parent / "examples" / "paper_fig5_extended_jacobian.toml"
LAWS = {"extended-jacobian": ["controller.type=extended-jacobian"],
        "gradient-projection": ["controller.type=gradient-projection"],
        "qp": ["controller.type=qp"]}


def far_obstacles(extra: int) -> list[str]:
    return [item for k in range(extra) for item in (
        f'obstacles.{k + 1}.name="far{k + 1}"', f"obstacles.{k + 1}.center=[{5.0 + k}, 5.0]",
        f"obstacles.{k + 1}.radius=0.05")]


def per_step(setup, rows) -> float:  # noqa: ANN001
    """The law's seconds per call over the rows' states (t, q, q̇)."""
    law = setup.controller
    law.reset()
    start = time.perf_counter()
    for t, q, qd in rows:
        law.torque(t, q, qd)
    elapsed = time.perf_counter() - start
    law.reset()
    return elapsed / len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--extra", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the example's "
                                                 "fmu.path)")
    parser.add_argument("--smoke", action="store_true", help="one round, 0.1 s (tests)")
    args = parser.parse_args()
    fmu = [f"fmu.path={json.dumps(str(args.fmu.resolve()))}"] if args.fmu else []
    base = [*fmu, "output.plots=false", "stability.check=false"] + (
        ["cosim.duration=0.1"] if args.smoke else [])
    rounds = 1 if args.smoke else args.rounds
    print(f"{'law':20s} {'zones':>5s} {'µs/step':>8s} {'zones':>5s} {'µs/step':>8s}  ratio")
    with one_blas_thread():
        for name, law in LAWS.items():
            setups = [prepare(load_config(CONFIG, [*base, *law, *more]), log=lambda m: None)
                      for more in ([], far_obstacles(args.extra))]
            _, rows, header = nominal_run(setups[0], "gauss-seidel")
            n = setups[0].model.n
            col = {c: i for i, c in enumerate(header)}
            states = [(float(r[col["time"]]), r[[col[c] for c in contract.q(n)]],
                       r[[col[c] for c in contract.qd(n)]]) for r in rows[:-1]]
            times: list[list[float]] = [[], []]
            for _ in range(rounds):
                for k, setup in enumerate(setups):
                    times[k].append(per_step(setup, states))
            few, many = (statistics.median(t) * 1e6 for t in times)
            zones = [len(s.task.circles) for s in setups]
            print(f"{name:20s} {zones[0]:5d} {few:8.2f} {zones[1]:5d} {many:8.2f}  "
                  f"{many / few:.2f}x", flush=True)


if __name__ == "__main__":
    main()
