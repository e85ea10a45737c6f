"""The stability check's verdict against the forced nonlinear run, on tasks nobody tuned for.

    python benchmarks/verdicts.py [--seed S] [--tasks N] [--smoke] [--fmu PATH]

Draws N random feasible tasks (half-circle radius and centre, duration, one or two obstacles,
d_s2, a controller-model mismatch or not; seeded), and for each task and controller
(pseudo-inverse, gradient projection, extended Jacobian) and coupling finds h_max with the
check at a small step, then runs the check and the forced run (`--force`) at steps spread
over 0.5–1.5 × h_max. A case agrees when the check's "stable" run completes, and its refusal
at h ≥ 1.05 h_max diverges; refusals below 1.05 h_max whose forced run completes are
counted apart (the margin the issue allows). Prints every case, the agreement, every
disagreement, and the check's time per run (median and worst) against the run's own. `--fmu`
is the plant FMU to use instead of the example's fmu.path. Writes only into a temporary
folder (and builds the FMU where fmu.path says if it is missing).
"""

from __future__ import annotations

import argparse
import json
import random
import tempfile
import time
from pathlib import Path

import numpy as np

from selfmotion.cosim.config import ConfigError, load_config
from selfmotion.cosim.run.master import run
from selfmotion.cosim.run.task import InfeasibleTask

CONFIG = Path(__file__).parent.parent / "examples" / "paper_fig5_extended_jacobian.toml"
CONTROLLERS = ("pseudo-inverse", "gradient-projection", "extended-jacobian")
FACTORS = (0.5, 0.8, 0.95, 1.05, 1.2, 1.5)
MIN_STEP = 2e-4
"""s: a task and law whose h_max is below this is skipped (a run of 10⁴+ steps a case)."""


def draw_task(rng: random.Random) -> list[str]:
    """Overrides for one random task: the default task's shape, moved and resized."""
    radius = rng.uniform(0.12, 0.25)
    center = [rng.uniform(0.45, 0.75), rng.uniform(-0.2, 0.25)]
    task = [f"trajectory.radius={radius:.4f}", f"trajectory.center=[{center[0]:.4f},"
            f"{center[1]:.4f}]", f"trajectory.duration={rng.choice([1.5, 2.0, 3.0])}",
            f"virtual_obstacle.safety_distance={rng.uniform(0.02, 0.06):.4f}",
            f"obstacles.0.center=[{rng.uniform(0.1, 0.35):.4f},{rng.uniform(-0.1, 0.3):.4f}]",
            f"obstacles.0.radius={rng.uniform(0.02, 0.06):.4f}"]
    if rng.random() < 0.4:
        task += ["obstacles.1.name=second",
                 f"obstacles.1.center=[{rng.uniform(0.0, 0.4):.4f},"
                 f"{rng.uniform(0.3, 0.6):.4f}]",
                 f"obstacles.1.radius={rng.uniform(0.02, 0.04):.4f}"]
    mismatch = rng.choice([None, None, "controller.model.rotor_inertia=false",
                           f"plant.payload_mass={rng.uniform(0.5, 2.0):.3f}"])
    return task + ([mismatch] if mismatch else [])


def steps_for(h_max: float, duration: float, factors: tuple[float, ...]) -> list[float]:
    """Steps near factor·h_max that divide the duration."""
    out = []
    for f in factors:
        n = max(1, round(duration / (f * h_max)))
        out.append(duration / n)
    return out


def case(overrides: list[str], folder: Path) -> dict:
    cfg = load_config(CONFIG, [*overrides, "output.plots=false"])
    summary = run(cfg, folder, force=True, progress=False, log=lambda m: None)
    stability = summary.get("stability") or {}
    return {"status": summary["status"], "stable": stability.get("stable"),
            "refused_by": stability.get("refused_by"), "h_max": stability.get(
                "max_stable_step_s"), "check_s": stability.get("wall_time_s"),
            "run_s": summary["wall_time_s"] - (stability.get("wall_time_s") or 0.0),
            "gain": stability.get("finite_horizon_gain"),
            "rho": stability.get("spectral_radius"), "reason": summary.get("reason")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--tasks", type=int, default=4)
    parser.add_argument("--smoke", action="store_true", help="one task, one case, for tests")
    parser.add_argument("--fmu", type=Path, help="the plant FMU (default: the example's "
                                                 "fmu.path)")
    args = parser.parse_args()
    fmu = [] if args.fmu is None else \
        [f"fmu.path={json.dumps(str(args.fmu.resolve()), ensure_ascii=False)}"]
    rng = random.Random(args.seed)
    controllers = CONTROLLERS[2:] if args.smoke else CONTROLLERS
    factors = (1.5,) if args.smoke else FACTORS
    couplings = ("gauss-seidel",) if args.smoke else ("gauss-seidel", "jacobi")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tasks = 0
        while tasks < (1 if args.smoke else args.tasks):
            task = draw_task(rng)
            try:
                probe = load_config(CONFIG, task)
            except ConfigError:
                continue
            duration = probe.duration
            feasible = True
            for controller in controllers:
                for coupling in couplings:
                    base = [*task, *fmu, f"controller.type={controller}",
                            f"cosim.coupling={coupling}"]
                    try:
                        ref = case([*base, "cosim.step=0.0005"], Path(tmp) / "ref")
                    except (InfeasibleTask, ValueError) as e:
                        print(f"task skipped: {e}")
                        feasible = False
                        break
                    if not ref["h_max"] or ref["h_max"] < MIN_STEP:
                        print(f"task {tasks} {controller}/{coupling}: h_max "
                              f"{(ref['h_max'] or 0) * 1e3:.3g} ms, below "
                              f"{MIN_STEP * 1e3:g} ms: skipped")
                        continue
                    for h in steps_for(ref["h_max"], duration, factors):
                        result = case([*base, f"cosim.step={h!r}"], Path(tmp) / "case")
                        result.update(task=tasks, controller=controller, coupling=coupling,
                                      h=h, ratio=h / ref["h_max"], overrides=base)
                        rows.append(result)
                        print(f"task {tasks} {controller:<20}{coupling:<13} h = "
                              f"{h * 1e3:7.3f} ms "
                              f"({h / ref['h_max']:.2f} h_max): check "
                              f"{'stable' if result['stable'] else 'REFUSED'} "
                              f"{result['refused_by'] or ''}, forced run {result['status']}, "
                              f"gain {result['gain']:.3g}, check {result['check_s']:.2f} s",
                              flush=True)
                if not feasible:
                    break
            if feasible:
                tasks += 1
    report(rows)


def agrees(row: dict) -> bool | None:
    """True/False; None for a refusal below 1.05 h_max that completes (allowed margin)."""
    if row["stable"]:
        return row["status"] == "completed"
    if row["status"] == "diverged":
        return True
    return None if row["ratio"] < 1.05 else False


def report(rows: list[dict]) -> None:
    verdicts = [agrees(r) for r in rows]
    counted = [v for v in verdicts if v is not None]
    print(f"\n{len(rows)} cases: {sum(counted)} agree of {len(counted)} judged "
          f"({100 * sum(counted) / max(1, len(counted)):.1f} %), "
          f"{verdicts.count(None)} refusals below 1.05 h_max that complete when forced")
    for r, v in zip(rows, verdicts, strict=True):
        if v is False:
            print(f"  DISAGREE task {r['task']} {r['controller']} {r['coupling']} h = "
                  f"{r['h'] * 1e3:.3f} ms ({r['ratio']:.2f} h_max): check "
                  f"{'stable' if r['stable'] else 'refused'}, run {r['status']}, gain "
                  f"{r['gain']:.3g}, rho {r['rho']:.4f}; {' '.join(r['overrides'])}")
    check, loop = np.array([r["check_s"] for r in rows]), np.array([r["run_s"] for r in rows])
    print(f"check time per run: median {np.median(check):.2f} s, worst {check.max():.2f} s; "
          f"the rest of the run (set-up, loop, files): median {np.median(loop):.2f} s; "
          f"ratio of medians {np.median(check) / np.median(loop):.2f}")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - start:.0f} s")
