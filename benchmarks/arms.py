"""The controllers on random tasks of the planar 4R and 7R arms, which nobody tuned them for.

    python benchmarks/arms.py [--tasks 8] [--seed 2026] [--controllers A,B,...] [--out DIR]
                              [--fmu-dir DIR] [--smoke]

For each arm (planar-4r, planar-7r; docs/robots.md) draws K random tasks from numpy's
PCG64 seeded with (seed, arm index, candidate): a half-circle of radius 0.10–0.25 m and
duration 1.5–3 s whose every point lies 0.25–0.85 × reach from the shoulder, the virtual
obstacle with d_s2 in 15–40 mm, and one real obstacle (r_b 20–50 mm, d_s 20–30 mm) placed
60–120 mm from a random path point on the side toward the shoulder; a candidate whose
protected zone comes within 10 mm of the path, covers the shoulder or overlaps the virtual
zone, or where the virtual zone lies between the shoulder and the path (a straight line from
the shoulder to a path point crosses it: the arm would have to wrap around it, as on none
of the paper's tasks), is drawn again: these are necessary conditions, not the certificate
of the 3-joint suite (docs/method.md), so a task kept may still be infeasible. Each
task is a set of `--set` overrides of examples/planar4r_extended_jacobian.toml or
examples/planar7r_qp.toml, and every controller (pseudo-inverse, gradient-projection,
extended-jacobian, qp) runs on it through the normal master (`selfmotion.cosim.run.master.run`:
start configuration, stability check, run), one run at a time.

Measures, per arm and controller: the success rate (completed, every min clearance ≥ 0 and
max tracking error ≤ 10 µm; the torque limits are not part of it, `verdict` in the CSV
has them), how many runs completed, were refused by the stability check, diverged or were
infeasible (no start configuration), the median and worst tracking error and the worst min
clearance over the completed runs, and the median wall time per run. Then every run that
did not succeed, with its task, status and reason, and the overrides that reproduce it.

`--fmu-dir` holds Planar4R.fmu and Planar7R.fmu (default: both are built once into a
temporary folder, about 30 s). `--out` keeps every run folder and writes arms.csv (one
row per run); without it everything goes to a temporary folder. `--smoke`: one task per
arm, pseudo-inverse and qp only, 0.2 s simulated (cosim.duration), for the tests.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import shlex
import statistics
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.cosim.config import LAWS, ConfigError, load_config
from selfmotion.cosim.run.master import run
from selfmotion.robot import PRESETS

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
ARMS: tuple[tuple[str, Path], ...] = (
    ("planar-4r", EXAMPLES / "planar4r_extended_jacobian.toml"),
    ("planar-7r", EXAMPLES / "planar7r_qp.toml"),
)
"""Each arm and the example whose settings its tasks start from."""
CONTROLLERS = LAWS
"""Every law of the registry (the fmu controller runs an exported one)."""
SMOKE_CONTROLLERS = ("pseudo-inverse", "qp")
RADIUS = (0.10, 0.25)
"""Half-circle radius R, m."""
DURATION = (1.5, 3.0)
"""T, s."""
PATH_BAND = (0.25, 0.85)
"""Every path point lies this many reaches from the shoulder."""
VIRTUAL_SAFETY_DISTANCE = (0.015, 0.040)
"""d_s2, m (below R)."""
OBSTACLE_RADIUS = (0.02, 0.05)
"""r_b, m."""
SAFETY_DISTANCE = (0.02, 0.03)
"""d_s of the real obstacle, m."""
OBSTACLE_DISTANCE = (0.06, 0.12)
"""m: the obstacle's centre from a random path point..."""
OBSTACLE_SPREAD = math.radians(45.0)
"""...in a direction within this of the one toward the shoulder."""
ZONE_MARGIN = 0.010
"""m: the obstacle's protected zone stays this far from every path point and the shoulder."""
PATH_POINTS = 181
"""Path points (alpha 90°…270°) the checks of a candidate look at."""
MAX_CANDIDATES = 10_000
"""Candidates per arm before giving up."""
MAX_ERROR = 10e-6
"""m: the largest tracking error of a successful run."""


@dataclass(frozen=True)
class Task:
    arm: str
    index: int
    """Its number among the arm's accepted tasks."""
    candidate: int
    """`draw(seed, arm_index, candidate, reach)` draws it again."""
    radius: float
    center: tuple[float, float]
    duration: float
    virtual_safety_distance: float
    obstacle_center: tuple[float, float]
    obstacle_radius: float
    obstacle_safety_distance: float

    def overrides(self) -> list[str]:
        """The task as `--set` overrides of its arm's example."""
        (cx, cy), (ox, oy) = self.center, self.obstacle_center
        return [f"robot.preset={self.arm}",
                f"trajectory.radius={self.radius!r}",
                f"trajectory.center=[{cx!r}, {cy!r}]",
                f"trajectory.duration={self.duration!r}",
                "virtual_obstacle.enabled=true",
                f"virtual_obstacle.safety_distance={self.virtual_safety_distance!r}",
                f'obstacles=[{{name = "obstacle", center = [{ox!r}, {oy!r}], radius = '
                f"{self.obstacle_radius!r}, safety_distance = "
                f"{self.obstacle_safety_distance!r}}}]"]

    def describe(self) -> str:
        (cx, cy), (ox, oy) = self.center, self.obstacle_center
        return (f"R {self.radius * 1e3:.1f} mm, c [{cx:.4f}, {cy:.4f}], T {self.duration:g} s, "
                f"d_s2 {self.virtual_safety_distance * 1e3:.1f} mm, obstacle [{ox:.4f}, "
                f"{oy:.4f}] r_b {self.obstacle_radius * 1e3:.1f} mm d_s "
                f"{self.obstacle_safety_distance * 1e3:.1f} mm")

    def cells(self) -> dict[str, Any]:
        return {"arm": self.arm, "task": self.index, "candidate": self.candidate,
                "radius_m": self.radius, "center_x1_m": self.center[0],
                "center_x2_m": self.center[1], "duration_s": self.duration,
                "virtual_safety_distance_m": self.virtual_safety_distance,
                "obstacle_x1_m": self.obstacle_center[0],
                "obstacle_x2_m": self.obstacle_center[1],
                "obstacle_radius_m": self.obstacle_radius,
                "obstacle_safety_distance_m": self.obstacle_safety_distance}


def _mm(value: float) -> float:
    """A length rounded to 0.1 mm, m (the overrides stay readable)."""
    return round(float(value), 4)


def path_points(radius: float, center: tuple[float, float]) -> np.ndarray:
    """The half-circle x = c + R(cos a, sin a), a from 90° to 270°, (PATH_POINTS, 2), m."""
    alpha = np.linspace(math.pi / 2, 1.5 * math.pi, PATH_POINTS)
    return np.column_stack([center[0] + radius * np.cos(alpha),
                            center[1] + radius * np.sin(alpha)])


def draw(arm: str, seed: int, arm_index: int, candidate: int, reach: float
         ) -> tuple[Task | None, str]:
    """Candidate number `candidate`: the task, or None and why it is rejected.

    The shoulder is at the origin of the arm's plane (the planar presets)."""
    rng = np.random.default_rng([seed, arm_index, candidate])
    radius = _mm(rng.uniform(*RADIUS))
    duration = round(float(rng.uniform(*DURATION)), 3)
    outer = PATH_BAND[1] * reach
    center = (_mm(rng.uniform(-outer, outer)), _mm(rng.uniform(-outer, outer)))
    virtual = _mm(rng.uniform(*VIRTUAL_SAFETY_DISTANCE))
    r_b = _mm(rng.uniform(*OBSTACLE_RADIUS))
    d_s = _mm(rng.uniform(*SAFETY_DISTANCE))
    k = int(rng.integers(PATH_POINTS))
    distance = float(rng.uniform(*OBSTACLE_DISTANCE))
    turn = float(rng.uniform(-OBSTACLE_SPREAD, OBSTACLE_SPREAD))
    points = path_points(radius, center)
    r = np.linalg.norm(points, axis=1)
    if not (PATH_BAND[0] * reach <= r.min() and r.max() <= outer):
        return None, "path out of 0.25-0.85 reach"
    if not virtual < radius:
        return None, "d_s2 >= R"
    inner = radius - virtual  # the virtual zone's protected radius
    t = np.clip(points @ np.asarray(center) / np.sum(points * points, axis=1), 0.0, 1.0)
    if np.min(np.linalg.norm(np.asarray(center) - t[:, None] * points, axis=1)) < inner:
        return None, "virtual zone between the shoulder and the path"
    p = points[k]
    toward = -p / np.linalg.norm(p)
    c, s = math.cos(turn), math.sin(turn)
    direction = np.array([c * toward[0] - s * toward[1], s * toward[0] + c * toward[1]])
    o = p + distance * direction
    obstacle = (_mm(o[0]), _mm(o[1]))
    keep_out = r_b + d_s + ZONE_MARGIN
    if np.linalg.norm(points - np.array(obstacle), axis=1).min() <= keep_out:
        return None, "zone over the path"
    if math.hypot(*obstacle) <= keep_out:
        return None, "zone over the shoulder"
    if math.dist(obstacle, center) < inner + r_b + d_s:
        return None, "zone overlaps the virtual one"
    return Task(arm, -1, candidate, radius, center, duration, virtual, obstacle, r_b, d_s), \
        "kept"


def draw_tasks(arm: str, arm_index: int, config: Path, n: int, seed: int
               ) -> tuple[list[Task], Counter[str]]:
    """The arm's first n accepted candidates, and the candidates drawn by outcome."""
    params = PRESETS[arm]
    reach = float(np.sum(params.segment_lengths()))
    tasks: list[Task] = []
    outcomes: Counter[str] = Counter()
    candidate = 0
    while len(tasks) < n:
        if candidate >= MAX_CANDIDATES:
            raise SystemExit(f"{arm}: only {len(tasks)} tasks accepted of {candidate} "
                             f"candidates ({dict(outcomes)})")
        task, outcome = draw(arm, seed, arm_index, candidate, reach)
        candidate += 1
        if task is not None:
            try:
                load_config(config, task.overrides())
            except ConfigError as e:
                task, outcome = None, f"config: {e}"
        outcomes[outcome] += 1
        if task is not None:
            tasks.append(dataclasses.replace(task, index=len(tasks)))
    return tasks, outcomes


def ensure_fmus(fmu_dir: Path | None, tmp: Path) -> dict[str, Path]:
    """Each arm's FMU: in `fmu_dir`, or built once into `tmp`."""
    paths = {}
    for arm, _ in ARMS:
        name = f"{PRESETS[arm].model_identifier}.fmu"
        if fmu_dir is not None:
            path = fmu_dir.resolve() / name
            if not path.is_file():
                raise SystemExit(f"--fmu-dir: {path}: no such file")
        else:
            from selfmotion.fmu import build_fmu

            path = tmp / name
            started = time.perf_counter()
            build_fmu(path, PRESETS[arm])
            print(f"built {path.name} in {time.perf_counter() - started:.0f} s", flush=True)
        paths[arm] = path
    return paths


def one_run(task: Task, config: Path, controller: str, fmu: Path, folder: Path,
            extra: list[str]) -> dict[str, Any]:
    """Runs `controller` on `task` into `folder`; its row."""
    overrides = [*task.overrides(), f"controller.type={controller}", "output.plots=false",
                 f"fmu.path={json.dumps(str(fmu), ensure_ascii=False)}",
                 f"name={task.arm}-t{task.index:02d}-{controller}", *extra]
    cfg = load_config(config, overrides)
    started = time.perf_counter()
    summary = run(cfg, folder, progress=False, log=lambda m: None)
    wall = time.perf_counter() - started
    clearances = summary.get("min_clearance_m") or {}
    error = summary.get("max_tracking_error_m")
    status = summary["status"]
    shortfalls = []
    if status == "completed":
        if error is None or not error <= MAX_ERROR:
            shortfalls.append(f"max tracking error {_um(error)} um > {MAX_ERROR * 1e6:g} um")
        for zone, value in clearances.items():
            if value is None or not value >= 0.0:
                shortfalls.append(f"min clearance {zone} {_mm_text(value)} mm < 0")
    verdict = summary.get("verdict") or {}
    return {**task.cells(), "controller": controller, "status": status,
            "success": status == "completed" and not shortfalls,
            "shortfalls": "; ".join(shortfalls),
            "verdict_pass": verdict.get("pass"),
            "verdict_failed": "; ".join(f["requirement"] for f in verdict.get("failed", [])),
            "max_tracking_error_m": error,
            "min_clearance_obstacle_m": clearances.get("obstacle"),
            "min_clearance_virtual_m": clearances.get("virtual"),
            "min_clearance_m": min((v for v in clearances.values() if v is not None),
                                   default=None),
            "peak_torque_Nm": json.dumps(summary.get("peak_torque_Nm")),
            "sim_time_s": summary.get("sim_time_s"), "wall_time_s": wall,
            "reason": summary.get("reason") or "", "overrides": json.dumps(task.overrides())}


def _um(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e6:.3g}"


def _mm_text(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e3:.2f}"


def table(rows: list[dict[str, Any]], controllers: tuple[str, ...]) -> str:
    """Per arm and controller: success, outcomes, error, clearance, wall time."""
    head = (f"{'arm':<10} {'controller':<20} {'success':>9} {'compl':>5} {'refus':>5} "
            f"{'diverg':>6} {'infeas':>6} {'other':>5} {'err med':>8} {'err max':>8} "
            f"{'clear min':>9} {'wall med':>8}")
    lines = [head, f"{'':<31} {'':>9} {'':>5} {'':>5} {'':>6} {'':>6} {'':>5} "
             f"{'(um)':>8} {'(um)':>8} {'(mm)':>9} {'(s)':>8}", "-" * len(head)]
    for arm, _ in ARMS:
        for controller in controllers:
            group = [r for r in rows if r["arm"] == arm and r["controller"] == controller]
            if not group:
                continue
            status = Counter(r["status"] for r in group)
            done = [r for r in group if r["status"] == "completed"]
            errors = [r["max_tracking_error_m"] for r in done
                      if r["max_tracking_error_m"] is not None]
            clear = [r["min_clearance_m"] for r in done if r["min_clearance_m"] is not None]
            success = sum(r["success"] for r in group)
            other = len(group) - sum(status[s] for s in
                                     ("completed", "refused", "diverged", "infeasible"))
            lines.append(
                f"{arm:<10} {controller:<20} {success:>3}/{len(group):<2}"
                f"{100 * success / len(group):>3.0f}% {status['completed']:>5} "
                f"{status['refused']:>5} {status['diverged']:>6} {status['infeasible']:>6} "
                f"{other:>5} "
                f"{_um(statistics.median(errors)) if errors else '-':>8} "
                f"{_um(max(errors)) if errors else '-':>8} "
                f"{_mm_text(min(clear)) if clear else '-':>9} "
                f"{statistics.median(r['wall_time_s'] for r in group):>8.1f}")
    return "\n".join(lines)


def failures(rows: list[dict[str, Any]], tasks: dict[tuple[str, int], Task]) -> str:
    """Every run that did not succeed: its task, status and why."""
    lines = []
    for r in rows:
        if r["success"]:
            continue
        task = tasks[(r["arm"], r["task"])]
        why = r["reason"] or r["shortfalls"]
        if r["reason"] and r["shortfalls"]:
            why = f"{r['reason']}; {r['shortfalls']}"
        lines.append(f"- {r['arm']} t{r['task']:02d} (candidate {r['candidate']}) "
                     f"{r['controller']}: {r['status']}"
                     f"{' (verdict: ' + r['verdict_failed'] + ')' if r['verdict_failed'] else ''}"
                     f"\n    task: {task.describe()}\n    why: {why or '-'}"
                     f"\n    err {_um(r['max_tracking_error_m'])} um, clearance obstacle "
                     f"{_mm_text(r['min_clearance_obstacle_m'])} / virtual "
                     f"{_mm_text(r['min_clearance_virtual_m'])} mm")
    return "\n".join(lines) if lines else "(none)"


def reproduce(tasks: dict[tuple[str, int], Task], config_of: dict[str, Path]) -> str:
    """The overrides of every task, as a command line."""
    return "\n".join(
        f"{arm} t{index:02d}: selfmotion run {config_of[arm].relative_to(EXAMPLES.parent)} "
        + " ".join(f"--set {shlex.quote(o)}" for o in task.overrides())
        for (arm, index), task in tasks.items())


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=8, help="tasks per arm (default 8)")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--controllers", default=",".join(CONTROLLERS),
                        help="comma-separated (default: all four)")
    parser.add_argument("--out", type=Path, help="keep the run folders and arms.csv here "
                                                 "(default: a temporary folder)")
    parser.add_argument("--fmu-dir", type=Path, help="where Planar4R.fmu and Planar7R.fmu are "
                                                     "(default: build them into a temporary "
                                                     "folder)")
    parser.add_argument("--smoke", action="store_true",
                        help="one task per arm, pseudo-inverse and qp, 0.2 s simulated")
    args = parser.parse_args()
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or not controllers:
        parser.error(f"--controllers: unknown {', '.join(unknown) or '(none)'}; "
                     f"choose from {', '.join(CONTROLLERS)}")
    if args.tasks < 1:
        parser.error("--tasks: at least 1")
    extra: list[str] = []
    if args.smoke:
        args.tasks, controllers, extra = 1, SMOKE_CONTROLLERS, ["cosim.duration=0.2"]
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    tasks: dict[tuple[str, int], Task] = {}
    config_of = dict(ARMS)
    with tempfile.TemporaryDirectory(prefix="selfmotion-arms-") as tmp:
        out = args.out.resolve() if args.out is not None else Path(tmp) / "runs"
        fmus = ensure_fmus(args.fmu_dir, Path(tmp))
        for arm_index, (arm, config) in enumerate(ARMS):
            drawn, outcomes = draw_tasks(arm, arm_index, config, args.tasks, args.seed)
            print(f"{arm}: {len(drawn)} tasks from {sum(outcomes.values())} candidates "
                  f"({', '.join(f'{k}: {v}' for k, v in outcomes.most_common())})", flush=True)
            for task in drawn:
                tasks[(arm, task.index)] = task
                print(f"  t{task.index:02d}: {task.describe()}", flush=True)
                for controller in controllers:
                    folder = out / arm / f"t{task.index:02d}" / controller
                    row = one_run(task, config, controller, fmus[arm], folder, extra)
                    rows.append(row)
                    print(f"    {controller:<20} {row['status']:<10} "
                          f"{'ok  ' if row['success'] else 'FAIL'} err "
                          f"{_um(row['max_tracking_error_m']):>7} um, clearance "
                          f"{_mm_text(row['min_clearance_obstacle_m']):>7} / "
                          f"{_mm_text(row['min_clearance_virtual_m']):>7} mm, "
                          f"{row['wall_time_s']:5.1f} s", flush=True)
        if args.out is not None:
            write_csv(out / "arms.csv", rows)
    wall = time.perf_counter() - started
    print(f"\nseed {args.seed}, {args.tasks} task(s) per arm"
          f"{', smoke (cosim.duration=0.2)' if args.smoke else ''}; success = completed, "
          f"every min clearance >= 0, max tracking error <= {MAX_ERROR * 1e6:g} um\n")
    print(table(rows, controllers))
    print("\nruns that did not succeed:")
    print(failures(rows, tasks))
    print("\ntasks (reproduce: add --set controller.type=... --set fmu.path=...):")
    print(reproduce(tasks, config_of))
    kept = f"; rows in {out / 'arms.csv'}" if args.out is not None else ""
    print(f"\n{len(rows)} runs, total {wall:.0f} s{kept}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
