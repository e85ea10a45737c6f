"""How the per-step cost of the co-simulation loop grows with obstacles, run length and joints.

    python benchmarks/scaling.py [--smoke] [--rounds 5] [--fmu PATH] [--fmu-dir DIR]

Per step is the master's loop (`master.loop(..., compiled=True)`: in C for a compiled law,
in Python for the QP, whose law calls OSQP) with its rows kept in memory (a `MemorySink`,
as benchmarks/loop.py `in_memory`): FMU instantiation and the steps, timed, divided by the
steps; the set-up (`prepare`: start, generating and compiling the laws, extracting the FMU)
done beforehand and not timed. Every run: h = 1 ms, stability check off, plots off. The
in-process cells of all three tables are timed in alternating rounds (each round runs every
cell once) and the medians printed, with the machine's load average before and after. Each
table gives every row's µs per step (`us/step`), of which the plant FMU's instantiation
and freeing (`inst.`: timed alone just before each loop, divided by the steps; the part
that does not grow with the steps), the median of the law's own call (`law us`, the loop's
`controller_time`), and the ratio of `us/step` to the table's first row (per controller):

1. **Obstacles** 1, 2, 4, 8 for pseudo-inverse, gradient-projection, extended-jacobian
   (examples/paper_fig5_extended_jacobian.toml with `controller.type=...`) and qp
   (examples/qp_osqp.toml, for its [qp] section): the paper's task over its 2 s, the whole
   `obstacles` array given as one `--set`-style override (TOML inline tables). Obstacle 1
   is the paper's ((0.22, 0.12) m, r_b 0.05 m, d_s 0.03 m); obstacles 2..8 are small
   (r_b 0.03 m, d_s 0.02 m), at the fixed centres `EXTRA_CENTERS`, picked by hand at least
   0.23 m (protected radius included) from every link of the four controllers' 1-obstacle
   runs, off the shoulder, the path and the virtual zone: the task stays feasible (the
   feasibility check of `prepare` passes, or the row says `forced`) and the arm's path
   barely changes, so a row costs more only through the zones it computes. The virtual
   obstacle is on: a row of k obstacles has k + 1 protected zones (`zones`). Also the
   added cost per added obstacle, (us(k) - us(1)) / (k - 1), and the run's smallest
   clearance to any zone (the pseudo-inverse does not avoid: it enters the paper's
   obstacle and the virtual zone, as in the paper's Fig. 2).
2. **Run length** 2, 20, 200 s with the extended Jacobian (the paper's task,
   `cosim.duration` = d, `trajectory.duration` = max(2, d)): per step in process as above;
   then each length once as a real run writing results.csv in its own process,
   `python -m selfmotion run ... --quiet --set stability.check=false --set
   output.plots=false --out TMP`, started by a fresh `python -c` wrapper that prints
   `ru_maxrss` of RUSAGE_CHILDREN after it: the peak resident memory of the run's largest
   process (the run or its CSV writer); and the run's `wall_time_s / steps` from its
   summary.json (set-up included: start, laws loaded from the cache, FMU extracted).
3. **Joints** 3 (puma560), 4 (planar-4r), 7 (planar-7r) with the extended Jacobian
   (examples/planar4r_extended_jacobian.toml) and the QP (examples/planar7r_qp.toml), the
   planar examples' task (2 s) for every arm, `robot.preset=...` overriding the example's
   arm (also the PUMA's, with its own tool length 0.2 m).

`--fmu` is the PUMA's plant FMU (default: the examples' fmu.path). The planar arms' FMUs
are `--fmu-dir`/<identifier>.fmu (Planar4R.fmu, Planar7R.fmu), built there if missing;
default a temporary folder, where `prepare` builds them (a few seconds each). `--smoke`
(for the tests): 0.05 s runs, one round, obstacles 1 and 2 with the extended Jacobian and
the QP, run lengths 0.05 and 0.1 s, joints 3 and 4: every code path once. Writes only into
temporary folders (and builds the PUMA's FMU where fmu.path says if it is missing).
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from loop import in_memory  # benchmarks/loop.py, beside this script

from selfmotion.cosim.config import LAWS, load_config
from selfmotion.cosim.loop.compiled_loop import compilable
from selfmotion.cosim.loop.components import ControllerComponent, PlantFMU
from selfmotion.cosim.run.master import Setup, prepare
from selfmotion.cosim.run.task import InfeasibleTask
from selfmotion.robot import PRESETS

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
PAPER_EJ = EXAMPLES / "paper_fig5_extended_jacobian.toml"
PAPER_QP = EXAMPLES / "qp_osqp.toml"
PLANAR_EJ = EXAMPLES / "planar4r_extended_jacobian.toml"
PLANAR_QP = EXAMPLES / "planar7r_qp.toml"
CONTROLLERS = LAWS
"""Every law of the registry (the fmu controller runs an exported one)."""
OBSTACLES = (1, 2, 4, 8)
LENGTHS = (2.0, 20.0, 200.0)
ARMS = ("puma560", "planar-4r", "planar-7r")
PAPER_OBSTACLE = ('{name = "obstacle", center = [0.22, 0.12], radius = 0.05, '
                  'safety_distance = 0.03, rho = [0.02, 0.07, 0.001]}')
"""The paper's obstacle (docs/task.md), as the example gives it."""
EXTRA_CENTERS = ((0.0, 0.55), (-0.35, 0.0), (0.6, 0.65), (1.05, -0.25), (0.3, -0.65),
                 (-0.3, 0.45), (1.05, 0.55))
"""m: obstacles 2..8, in this order; 0.28 to 0.54 m from every link of the 1-obstacle runs
of the four controllers on the paper's task, 0.35 m or more from the shoulder, 0.5 m or
more from the virtual zone's centre."""
EXTRA_RADIUS, EXTRA_SAFETY = 0.03, 0.02
"""r_b and d_s of obstacles 2..8, m (protected radius 0.05 m; ρ the paper's default)."""
WRAPPER = ("import resource, subprocess, sys; "
           "code = subprocess.run(sys.argv[1:]).returncode; "
           "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr); "
           "sys.exit(code)")
"""Runs its arguments as one child and prints the child's peak RSS (KiB) last on stderr."""


def obstacles_override(k: int) -> str:
    """`obstacles=[...]`: the paper's obstacle and the first k - 1 of EXTRA_CENTERS."""
    extra = [f'{{name = "extra{i + 1}", center = [{x}, {y}], radius = {EXTRA_RADIUS}, '
             f'safety_distance = {EXTRA_SAFETY}}}' for i, (x, y) in enumerate(EXTRA_CENTERS)]
    return "obstacles=[" + ", ".join([PAPER_OBSTACLE, *extra[:k - 1]]) + "]"


def duration_overrides(duration: float) -> list[str]:
    return [f"cosim.duration={duration}", f"trajectory.duration={max(2.0, duration)}"]


def path_override(path: Path) -> str:
    return f"fmu.path={json.dumps(str(path.resolve()), ensure_ascii=False)}"


@dataclass
class Cell:
    """One row of a table: its config, its set-up, and what its rounds measured."""

    table: str
    label: tuple[str, ...]
    config: Path
    overrides: list[str]
    setup: Setup | None = None
    forced: bool = False
    compiled: bool = False
    per_step: list[float] = field(default_factory=list)
    law: list[float] = field(default_factory=list)
    instantiation: list[float] = field(default_factory=list)
    clearance_mm: float = float("nan")
    setup_s: float = 0.0

    def prepare(self) -> None:
        start = time.perf_counter()
        cfg = load_config(self.config, [*self.overrides, "output.plots=false",
                                        "stability.check=false"])
        try:
            self.setup = prepare(cfg, log=lambda m: None)
        except InfeasibleTask:
            self.setup, self.forced = prepare(cfg, log=lambda m: None, force=True), True
        self.compiled = compilable(ControllerComponent(self.setup.controller,
                                                       self.setup.model.n))
        self.setup_s = time.perf_counter() - start

    @property
    def zones(self) -> int:
        assert self.setup is not None
        return len(self.setup.circles)

    @property
    def us(self) -> float:
        return statistics.median(self.per_step) * 1e6

    @property
    def inst_us(self) -> float:
        """The plant FMU's instantiation and freeing, µs per step of the run."""
        assert self.setup is not None
        return statistics.median(self.instantiation) / self.setup.cfg.steps * 1e6

    def measure(self) -> None:
        assert self.setup is not None
        start = time.perf_counter()
        PlantFMU(self.setup.fmu_files, self.setup.fmu_parameters, self.setup.q0).close()
        self.instantiation.append(time.perf_counter() - start)
        wall, outcome, rows, header = in_memory(self.setup)
        if outcome.status != "completed":
            raise SystemExit(f"{self.table} {self.label}: {outcome.status}: {outcome.reason}")
        self.per_step.append(wall / self.setup.cfg.steps)
        law = outcome.controller_time[np.isfinite(outcome.controller_time)]
        self.law.append(float(np.median(law)))
        columns = [i for i, name in enumerate(header) if name.startswith("clearance.")]
        self.clearance_mm = float(rows[:, columns].min()) * 1e3


@dataclass
class RunStats:
    """A real run in its own process: its peak RSS, its summary's wall time and steps."""

    peak_mb: float
    wall_s: float
    steps: int
    status: str


def subprocess_run(duration: float, fmu: Path | None, folder: Path) -> RunStats:
    """`selfmotion run` of the paper's extended-Jacobian task over `duration` s writing
    results.csv into `folder`, under a fresh WRAPPER: its peak resident memory."""
    overrides = [*duration_overrides(duration), "stability.check=false", "output.plots=false"]
    if fmu is not None:
        overrides.append(path_override(fmu))
    out = folder / f"run_{duration:g}s"
    command = [sys.executable, "-c", WRAPPER, sys.executable, "-m", "selfmotion", "run",
               str(PAPER_EJ), "--quiet", "--out", str(out),
               *(arg for o in overrides for arg in ("--set", o))]
    result = subprocess.run(command, cwd=folder, capture_output=True, text=True)
    lines = result.stderr.strip().splitlines()
    summary = json.loads((out / "summary.json").read_text()) \
        if (out / "summary.json").exists() else {}
    if not lines or summary.get("status") != "completed":
        raise SystemExit(f"run of {duration:g} s: exit {result.returncode}, "
                         f"{summary.get('status')}: {summary.get('reason')}\n"
                         f"{result.stderr[-2000:]}")
    return RunStats(int(lines[-1]) / 1024, summary["wall_time_s"], summary["steps"],
                    summary["status"])


def obstacle_cells(controllers: tuple[str, ...], counts: tuple[int, ...], duration: float,
                   fmu: list[str]) -> list[Cell]:
    cells = []
    for controller in controllers:
        config = PAPER_QP if controller == "qp" else PAPER_EJ
        for k in counts:
            cells.append(Cell("obstacles", (controller, str(k)), config,
                              [*fmu, *duration_overrides(duration), f"controller.type={controller}",
                               obstacles_override(k)]))
    return cells


def joint_cells(arms: tuple[str, ...], duration: float, puma: Path | None,
                fmu_dir: Path) -> list[Cell]:
    cells = []
    for controller, config in (("extended-jacobian", PLANAR_EJ), ("qp", PLANAR_QP)):
        for arm in arms:
            if arm == "puma560":
                path = puma if puma is not None else ROOT / "build" / "Puma560Planar.fmu"
            else:
                path = fmu_dir / f"{PRESETS[arm].model_identifier}.fmu"
            cells.append(Cell("joints", (controller, arm), config,
                              [f"robot.preset={arm}", path_override(path),
                               *duration_overrides(duration)]))
    return cells


def ratio(value: float, first: float) -> str:
    return f"{value / first:5.2f}x"


def print_obstacles(cells: list[Cell]) -> None:
    print("\nPer step by obstacles (the paper's task; zones = obstacles + the virtual one)")
    print(f"  {'controller':<20} {'obstacles':>9} {'zones':>5} {'loop':>6} {'us/step':>8} "
          f"{'inst.':>6} {'law us':>7} {'x 1 obst.':>9} {'us/added obst.':>14} "
          f"{'min clearance':>14}")
    first: dict[str, float] = {}
    for c in cells:
        controller, k = c.label[0], int(c.label[1])
        first.setdefault(controller, c.us)
        added = f"{(c.us - first[controller]) / (k - 1):14.2f}" if k > 1 else f"{'-':>14}"
        print(f"  {controller:<20} {k:>9} {c.zones:>5} {'C' if c.compiled else 'Python':>6} "
              f"{c.us:8.2f} {c.inst_us:6.2f} {statistics.median(c.law) * 1e6:7.2f} "
              f"{ratio(c.us, first[controller]):>9} {added} "
              f"{c.clearance_mm:11.1f} mm{' (forced)' if c.forced else ''}")


def print_lengths(cells: list[Cell], runs: list[RunStats]) -> None:
    print("\nPer step by run length (extended Jacobian, the paper's task; in process: rows "
          "in memory; own process: `selfmotion run` writing results.csv)")
    print(f"  {'duration':>9} {'steps':>7} {'us/step':>8} {'inst.':>6} {'law us':>7} "
          f"{'x first':>8} "
          f"{'run us/step':>12} {'x first':>8} {'peak RSS':>10} {'x first':>8}")
    for c, r in zip(cells, runs, strict=True):
        per_run = r.wall_s / r.steps * 1e6
        first_run = runs[0].wall_s / runs[0].steps * 1e6
        assert c.setup is not None
        print(f"  {c.setup.cfg.duration:8g}s {c.setup.cfg.steps:>7} {c.us:8.2f} "
              f"{c.inst_us:6.2f} "
              f"{statistics.median(c.law) * 1e6:7.2f} {ratio(c.us, cells[0].us):>8} "
              f"{per_run:12.2f} {ratio(per_run, first_run):>8} {r.peak_mb:7.1f} MB "
              f"{ratio(r.peak_mb, runs[0].peak_mb):>8}")


def print_joints(cells: list[Cell]) -> None:
    print("\nPer step by joints (the planar examples' task; zones = 1 obstacle + the virtual "
          "one)")
    print(f"  {'controller':<20} {'arm':<10} {'joints':>6} {'loop':>6} {'us/step':>8} "
          f"{'inst.':>6} {'law us':>7} {'x 3 joints':>10} {'min clearance':>14}")
    first: dict[str, float] = {}
    for c in cells:
        assert c.setup is not None
        controller, arm = c.label
        first.setdefault(controller, c.us)
        print(f"  {controller:<20} {arm:<10} {c.setup.model.n:>6} "
              f"{'C' if c.compiled else 'Python':>6} {c.us:8.2f} {c.inst_us:6.2f} "
              f"{statistics.median(c.law) * 1e6:7.2f} {ratio(c.us, first[controller]):>10} "
              f"{c.clearance_mm:11.1f} mm{' (forced)' if c.forced else ''}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a few steps, for the tests")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--fmu", type=Path, help="the PUMA's plant FMU (default: the "
                                                 "examples' fmu.path)")
    parser.add_argument("--fmu-dir", type=Path, help="the planar arms' FMUs, "
                                                     "<identifier>.fmu, built there if missing "
                                                     "(default: a temporary folder)")
    args = parser.parse_args()
    if args.smoke:
        controllers, counts, lengths, arms = ("extended-jacobian", "qp"), (1, 2), (0.05, 0.1), \
            ARMS[:2]
        duration, rounds = 0.05, 1
    else:
        controllers, counts, lengths, arms = CONTROLLERS, OBSTACLES, LENGTHS, ARMS
        duration, rounds = 2.0, args.rounds
    puma = [path_override(args.fmu)] if args.fmu is not None else []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        fmu_dir = args.fmu_dir if args.fmu_dir is not None else folder
        obstacles = obstacle_cells(controllers, counts, duration, puma)
        length_cells = [Cell("length", (f"{d:g}",), PAPER_EJ, [*puma, *duration_overrides(d)])
                        for d in lengths]
        joints = joint_cells(arms, duration, args.fmu, fmu_dir)
        cells = [*obstacles, *length_cells, *joints]
        for cell in cells:
            cell.prepare()
        load_before = os.getloadavg()[0]
        for _ in range(rounds):
            for cell in cells:
                cell.measure()
        runs = [subprocess_run(d, args.fmu, folder) for d in lengths]
        load_after = os.getloadavg()[0]
    slowest = max(cells, key=lambda c: c.setup_s)
    print(f"h = 1 ms, median of {rounds} rounds, load average {load_before:.2f} before, "
          f"{load_after:.2f} after; set-up of {len(cells)} cells (untimed) "
          f"{sum(c.setup_s for c in cells):.1f} s, the longest {slowest.setup_s:.1f} s "
          f"({slowest.table}: {', '.join(slowest.label)})")
    print_obstacles(obstacles)
    print_lengths(length_cells, runs)
    print_joints(joints)


if __name__ == "__main__":
    main()
