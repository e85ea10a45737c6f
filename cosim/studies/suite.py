"""A suite of random tasks that are certified feasible, every controller run on each.

`suite(n, seed, controllers, out)` draws candidate tasks from the seed (`draw_task`: a
half-circle, 1 to 3 obstacles near the arm, the virtual obstacle), keeps the first n that
`robot.self_motion.certify` certifies (a collision-free self-motion joins up along the
whole path, with every link at least `CERTIFIED_MARGIN` outside every zone, and within the
joint ranges when `requirements.joint_range` asks for them), writes each as
``out/tasks/tNNN.toml`` (a config that `selfmotion run` takes as it is) and runs every
controller on every task through the normal master, as the jobs of a sweep
(cosim/studies/sweep.py: Dask, resume, Ctrl-C). Results: ``suite.csv``, one row per
task and controller, and ``suite.md``, per controller the success rate and the failures by
class (docs/compare.md, "Suites").
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import re
import statistics
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.cosim.config import (
    LAWS,
    ConfigError,
    RunConfig,
    apply_override,
    config_data,
    parse_config,
)
from selfmotion.cosim.config.sections import NAME
from selfmotion.cosim.output.results import SELF
from selfmotion.cosim.output.run_folder import RunFolder, remove_stale
from selfmotion.cosim.studies.report import study_page
from selfmotion.cosim.studies.sweep import Job, check_workers, point_identity, run_jobs, write_rows
from selfmotion.cosim.studies.workers import Workers

CERTIFIED_MARGIN = 5e-3
"""m: a task is kept when some continuous self-motion keeps every link this far outside
every protected zone along the whole path (the grid's resolution is well below it)."""
MAX_TASKS = 10_000
MAX_CANDIDATES_PER_TASK = 50
"""Candidates drawn per task asked for at most before the suite gives up."""
CERTIFY_AHEAD = 4
"""Candidates being certified per worker ahead of the one whose outcome is next."""
RADIUS = (0.08, 0.25)
"""Half-circle radius R, m."""
DURATION = (1.5, 3.0)
"""T, s."""
OBSTACLE_RADIUS = (0.02, 0.06)
"""r_b, m."""
SAFETY_DISTANCE = (0.01, 0.03)
"""d_s of a real obstacle, m."""
VIRTUAL_SAFETY_DISTANCE = (0.015, 0.05)
"""d_s2, m."""
GAP = (0.005, 0.08)
"""m: an obstacle's zone is placed this far from a link of a collision-free configuration."""
TASK_KEYS = ("name", "trajectory", "obstacles", "virtual_obstacle", "output.folder")
"""What the suite draws or sets itself (keys and tables of keys): not for --set."""
FAILURE_CLASSES = ("refused", "diverged", "intrusion", "self-collision", "tracking", "torque",
                   "joint range", "other")


def _numbers(values: tuple[float, ...]) -> str:
    """A point as a TOML array."""
    return "[" + ", ".join(repr(v) for v in values) + "]"


@dataclass(frozen=True)
class Obstacle:
    center: tuple[float, ...]
    """m (2 or 3 coordinates: the arm's)."""
    radius: float
    """r_b, m."""
    safety_distance: float
    """d_s, m."""


@dataclass(frozen=True)
class Task:
    candidate: int
    """Its candidate number: `draw_task(seed, candidate)` draws it again."""
    radius: float
    center: tuple[float, ...]
    duration: float
    obstacles: tuple[Obstacle, ...]
    virtual_safety_distance: float
    certified_clearance_m: float = math.nan
    normal: tuple[float, ...] = ()
    """A spatial task's plane (trajectory.normal; none on a planar arm)."""
    start: tuple[float, ...] = ()
    """A spatial task's start direction (trajectory.start)."""

    @property
    def path(self) -> Any:  # noqa: ANN401 - a HalfCircle (imported where it is used)
        """The task's half-circle."""
        from selfmotion.cosim.run.trajectory import HalfCircle

        return HalfCircle(self.radius, self.center, self.duration, self.normal, self.start)

    def overrides(self) -> list[str]:
        """The task as config keys."""
        obstacles = ", ".join(
            f'{{name = "o{i + 1}", center = {_numbers(o.center)}, radius = '
            f"{o.radius!r}, safety_distance = {o.safety_distance!r}}}"
            for i, o in enumerate(self.obstacles))
        plane = [f"trajectory.normal={_numbers(self.normal)}",
                 f"trajectory.start={_numbers(self.start)}"] if self.normal else []
        return [f"trajectory.radius={self.radius!r}",
                f"trajectory.center={_numbers(self.center)}", *plane,
                f"trajectory.duration={self.duration!r}", f"obstacles=[{obstacles}]",
                f"virtual_obstacle.safety_distance={self.virtual_safety_distance!r}"]

    def toml(self, name: str, seed: int, fmu_path: str) -> str:
        """The task as a config file, with the fmu path and no folder of its own."""
        lines = [f"# selfmotion suite --seed {seed}: candidate {self.candidate}, certified "
                 f"clearance {self.certified_clearance_m * 1e3:.2f} mm",
                 f'name = "{name}"', "", "[fmu]", f"path = {_toml_string(fmu_path)}", "",
                 "[trajectory]", f"radius = {self.radius!r}",
                 f"center = {_numbers(self.center)}",
                 *([f"normal = {_numbers(self.normal)}", f"start = {_numbers(self.start)}"]
                   if self.normal else []),
                 f"duration = {self.duration!r}", ""]
        for i, o in enumerate(self.obstacles):
            lines += ["[[obstacles]]", f'name = "o{i + 1}"',
                      f"center = {_numbers(o.center)}", f"radius = {o.radius!r}",
                      f"safety_distance = {o.safety_distance!r}", ""]
        lines += ["[virtual_obstacle]",
                  f"safety_distance = {self.virtual_safety_distance!r}", ""]
        return "\n".join(lines)

    def cells(self) -> dict[str, Any]:
        """The task's columns of suite.csv."""
        plane = {"normal": " ".join(f"{v:.4f}" for v in self.normal),
                 "start": " ".join(f"{v:.4f}" for v in self.start)} if self.normal else {}
        return {"candidate": self.candidate, "radius_m": self.radius,
                **{f"center_x{k + 1}_m": c for k, c in enumerate(self.center)}, **plane,
                "duration_s": self.duration, "obstacles": len(self.obstacles),
                "obstacle_zones": "; ".join(
                    f"o{i + 1} [{', '.join(f'{c:.4f}' for c in o.center)}] r {o.radius:.4f} "
                    f"ds {o.safety_distance:.4f}" for i, o in enumerate(self.obstacles)),
                "virtual_safety_distance_m": self.virtual_safety_distance,
                "certified_clearance_m": self.certified_clearance_m}


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _mm(value: float) -> float:
    """A length rounded to 0.1 mm, m (task files stay readable)."""
    return round(float(value), 4)


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


REFERENCE_ARM = "puma560"
"""The arm the task sizes (RADIUS, GAP, …) are given for; another arm's are scaled by its
reach over this one's."""


class Arm:
    """What drawing and certifying tasks need of the base config: its arm."""

    def __init__(self, cfg: RunConfig) -> None:
        from selfmotion.robot import ArmModel, preset

        self.cfg = cfg
        self.model = ArmModel(cfg.plant_parameters)
        joints = self.model.joint_points(np.zeros(self.model.n), self.model.p0).full()
        self.shoulder = joints[:, 0]
        self.lengths = np.hypot.reduce(np.diff(joints, axis=1), axis=0)
        self.reach = float(np.sum(self.lengths))
        reference = ArmModel(preset(REFERENCE_ARM))
        self.scale = self.reach / float(np.sum(np.linalg.norm(np.diff(
            reference.joint_points(np.zeros(reference.n), reference.p0).full(), axis=1),
            axis=0)))
        """The task sizes' factor: 1 for the reference arm."""
        self.joint_limits = self.model.params.free_joint_limits \
            if cfg.requirements.joint_range else None
        """The ranges a certified self-motion keeps, if the runs must keep them."""


SAMPLE_POSTURES = 32
"""Random postures projected onto the self-motion where an obstacle is placed (arms of more
than three joints)."""


def draw_task(seed: int, candidate: int, arm: Arm) -> Task | None:
    """Candidate task number `candidate` of `seed` (None: its path leaves the arm's reach).

    The draws come from numpy's PCG64 seeded with (seed, candidate), so they are the same on
    any machine; sizes are scaled to the arm's reach (`Arm.scale`). Obstacles are placed
    beside a link of a collision-free configuration of the self-motion at a random path
    point (of the self-motion grid for three joints, of random postures projected onto it
    for more: robot/planner.py `configurations_at`), so that they matter.
    """
    from selfmotion.cosim.run.task import protected_circles
    from selfmotion.cosim.run.trajectory import HalfCircle
    from selfmotion.robot.planner import configurations_at
    from selfmotion.robot.self_motion import SelfMotionGrid

    rng = np.random.default_rng([seed, candidate])
    if arm.model.params.spatial:
        return _draw_spatial(rng, candidate, arm)
    model, reach, scale, shoulder = arm.model, arm.reach, arm.scale, arm.shoulder
    radius = _mm(scale * _uniform(rng, RADIUS))
    duration = round(_uniform(rng, DURATION), 3)
    distance = _uniform(rng, (0.3 * scale, reach - radius - 0.05 * scale))
    angle = _uniform(rng, (-math.radians(120), math.radians(90)))
    center = (_mm(shoulder[0] + distance * math.cos(angle)),
              _mm(shoulder[1] + distance * math.sin(angle)))
    virtual = _mm(scale * _uniform(rng, VIRTUAL_SAFETY_DISTANCE))
    path = HalfCircle(radius, center, duration)
    alpha = np.linspace(math.pi / 2, 1.5 * math.pi, 181)
    points = np.column_stack([center[0] + radius * np.cos(alpha),
                              center[1] + radius * np.sin(alpha)]) - shoulder
    if not 0.15 * scale <= np.linalg.norm(points, axis=1).min() <= \
            np.linalg.norm(points, axis=1).max() <= reach - 0.03 * scale:
        return None
    task = Task(candidate, radius, center, duration, (), virtual)
    circles = protected_circles(_task_config(arm.cfg, task))
    times = np.linspace(0.0, duration, 41)
    grid = SelfMotionGrid.sample(model, path, circles, duration, arm.joint_limits,
                                 samples=41, angles=180) if model.params.gridded else None
    limits = arm.joint_limits if arm.joint_limits is not None else \
        np.array([[-math.pi, math.pi]] * model.n)
    obstacles = []
    for _ in range(int(rng.integers(1, 4))):
        k = int(rng.integers(len(times)))
        if grid is not None:  # the grid's free cells [side, j]
            cells = np.argwhere(grid.clearance[k] >= 0.01 * scale)
            configurations = grid.q[k][tuple(cells.T)]
        else:
            configurations, clearance = configurations_at(
                model, circles, path.positions(times[k:k + 1])[0], arm.joint_limits,
                rng.uniform(limits[:, 0], limits[:, 1], (SAMPLE_POSTURES, model.n)))
            configurations = configurations[clearance >= 0.01 * scale]
        if not len(configurations):
            return None
        q = configurations[int(rng.integers(len(configurations)))]
        joints = model.joint_points(q, model.p0).full()
        link = int(rng.choice(model.params.segments, p=arm.lengths / reach))
        a, b = joints[:, link], joints[:, link + 1]
        along = a + _uniform(rng, (0.3, 1.0)) * (b - a)
        normal = np.array([a[1] - b[1], b[0] - a[0]]) / np.linalg.norm(b - a)
        r_b = _mm(scale * _uniform(rng, OBSTACLE_RADIUS))
        d_s = _mm(scale * _uniform(rng, SAFETY_DISTANCE))
        gap = scale * _uniform(rng, GAP)
        c = along + float(rng.choice([-1.0, 1.0])) * (r_b + d_s + gap) * normal
        obstacles.append(Obstacle((_mm(c[0]), _mm(c[1])), r_b, d_s))
    return Task(candidate, radius, center, duration, tuple(obstacles), virtual)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


LOWEST = 0.05
"""m: a spatial task's path and obstacles stay this high above the base's plane (z = 0,
the table the arm stands on)."""


def _draw_spatial(rng: np.random.Generator, candidate: int, arm: Arm) -> Task | None:
    """`draw_task` for a spatial arm: the half-circle's centre in a random direction from
    the shoulder, its plane and start direction random, every path point within reach,
    LOWEST above the base's plane and 0.15 (scaled) m off the base's axis; obstacles
    (spheres) beside a link segment of a collision-free configuration within the joint
    ranges (random postures projected onto the self-motion), in a random direction across
    the link, the capsule's radius added to the gap; the virtual zone's safety distance
    beyond the hand's capsule radius (or the tool point could not reach the path)."""
    from selfmotion.cosim.run.task import protected_circles
    from selfmotion.robot.planner import configurations_at

    model, reach, scale, shoulder = arm.model, arm.reach, arm.scale, arm.shoulder
    params = model.params
    radius = _mm(scale * _uniform(rng, RADIUS))
    duration = round(_uniform(rng, DURATION), 3)
    distance = _uniform(rng, (0.3 * scale, reach - radius - 0.05 * scale))
    center = tuple(_mm(c) for c in shoulder + distance * _unit(rng.normal(size=3)))
    normal = _unit(rng.normal(size=3))
    start = rng.normal(size=3)
    start = _unit(start - np.dot(start, normal) * normal)
    radii = params.radii
    virtual = _mm(min(radii[-1] + scale * _uniform(rng, VIRTUAL_SAFETY_DISTANCE),
                      (radii[-1] + radius) / 2))  # d_s2 < R, or the zone would not exist
    task = Task(candidate, radius, center, duration, (), virtual,
                normal=tuple(round(float(v), 4) for v in normal),
                start=tuple(round(float(v), 4) for v in start))
    path = task.path
    points = np.array([path.point(a) for a in np.linspace(math.pi / 2, 1.5 * math.pi, 181)])
    away = np.linalg.norm(points - shoulder, axis=1)
    if not (0.15 * scale <= away.min() and away.max() <= reach - 0.03 * scale
            and points[:, 2].min() >= LOWEST
            and np.hypot(points[:, 0], points[:, 1]).min() >= 0.15 * scale):
        return None
    circles = protected_circles(_task_config(arm.cfg, task))
    times = np.linspace(0.0, duration, 41)
    ranges = params.free_joint_limits  # postures are sampled within them in any case
    obstacles = []
    for _ in range(int(rng.integers(1, 4))):
        k = int(rng.integers(len(times)))
        configurations, clearance = configurations_at(
            model, circles, path.positions(times[k:k + 1])[0], ranges,
            rng.uniform(ranges[:, 0], ranges[:, 1], (SAMPLE_POSTURES, model.n)))
        configurations = configurations[clearance >= 0.01 * scale]
        if not len(configurations):
            return None
        q = configurations[int(rng.integers(len(configurations)))]
        joints = model.joint_points(q, model.p0).full()
        link = int(rng.choice(params.segments, p=arm.lengths / reach))
        a, b = joints[:, link], joints[:, link + 1]
        along = a + _uniform(rng, (0.3, 1.0)) * (b - a)
        across = rng.normal(size=3)
        axis = _unit(b - a)
        across = _unit(across - np.dot(across, axis) * axis)
        r_b = _mm(scale * _uniform(rng, OBSTACLE_RADIUS))
        d_s = _mm(scale * _uniform(rng, SAFETY_DISTANCE))
        gap = scale * _uniform(rng, GAP)
        c = along + (r_b + d_s + gap + radii[link]) * across
        if c[2] - r_b < LOWEST:
            return None
        obstacles.append(Obstacle(tuple(_mm(v) for v in c), r_b, d_s))
    return dataclasses.replace(task, obstacles=tuple(obstacles))


def _task_config(base: RunConfig, task: Task) -> RunConfig:
    data = config_data(base)
    for assignment in task.overrides():
        apply_override(data, assignment)
    return parse_config(data)


def _with_placeholder_path(data: dict[str, Any]) -> dict[str, Any]:
    """`data`, for a spatial arm with a path in its coordinates: the default path is planar,
    and the suite draws every task's own (TASK_KEYS), so the base's only has to parse: a
    small circle half the arm's reach in front of its shoulder, and a virtual safety
    distance beyond the hand's capsule (the default 0.03 m is not, on the Panda)."""
    from selfmotion.robot.presets import PRESETS

    robot = data.get("robot")
    name = robot.get("preset") if isinstance(robot, dict) else None
    params = PRESETS.get(name) if isinstance(name, str) else None
    if params is None or not params.spatial:
        return data
    shoulder = params.transforms(np.zeros(len(params.d)))[params.point_frames[0]][:3, 3]
    reach = float(params.segment_lengths().sum())
    center = [round(float(shoulder[0]) + reach / 2, 4), round(float(shoulder[1]), 4),
              round(float(shoulder[2]), 4)]
    virtual = {**data.get("virtual_obstacle", {}),
               "safety_distance": float(params.radii[-1]) + 0.03}
    return {**data, "trajectory": {"center": center, "radius": 0.1}, "virtual_obstacle": virtual}


def certified(task: Task, arm: Arm) -> tuple[Task | None, str]:
    """The task with its certified clearance, or None and why it is not kept (a draw that
    the config's checks refuse, e.g. beside the --set overrides, is one: "invalid config")."""

    from selfmotion.cosim.run.task import planning_limits, protected_circles
    from selfmotion.robot.feasibility import path_problems
    from selfmotion.robot.planner import plan_self_motion
    from selfmotion.robot.self_motion import certify

    try:
        cfg = _task_config(arm.cfg, task)
    except ConfigError:
        return None, "invalid config"
    model = arm.model
    path = task.path
    circles = protected_circles(cfg)
    problems = path_problems(model, path, circles, task.duration, samples=401)
    if problems:
        return None, problems[0].kind
    if model.params.gridded:  # the exact grid
        certificate = certify(model, path, circles, task.duration, arm.joint_limits,
                              CERTIFIED_MARGIN)
        clearance = certificate.clearance_m
        if not certificate.feasible:
            return None, "no collision-free self-motion" if "no configuration" in \
                (certificate.reason or "") else "self-motions do not join up"
    else:  # the planner's, re-checked densely, within the ranges a run's plan keeps
        limits = planning_limits(model, arm.joint_limits is not None)
        planned = plan_self_motion(model, path, circles, task.duration, limits,
                                   CERTIFIED_MARGIN, distance=cfg.controller.distance)
        clearance = planned.clearance_m
        if not planned.certified:
            return None, "not certified"
    return dataclasses.replace(task, certified_clearance_m=round(clearance, 6)), "kept"


def candidate_outcome(candidate: int, seed: int, arm: Arm | str) -> tuple[Task | None, str]:
    """Candidate `candidate` of `seed`: the task certified (`certified`), or None and why
    not. `arm` is the arm, or its config as JSON (in a worker: the arm is built once)."""
    arm = _arm(arm) if isinstance(arm, str) else arm
    task = draw_task(seed, candidate, arm)
    return (None, "out of reach") if task is None else certified(task, arm)


@functools.cache
def _arm(config: str) -> Arm:
    return Arm(parse_config(json.loads(config)))


def draw_tasks(n: int, seed: int, arm: Arm, log, pool: Workers | None = None  # noqa: ANN001
               ) -> tuple[list[Task], Counter]:
    """The first n certified tasks of the seed, and the candidates drawn by outcome: the
    candidates certified on `pool` (a window of them at a time, ahead of the one whose
    outcome is next), or here."""
    tasks: list[Task] = []
    outcomes: Counter = Counter()
    submit = pool.submit if pool is not None and not pool.here else None
    ahead = CERTIFY_AHEAD * max(1, pool.workers) if pool is not None and submit else 1
    description = json.dumps(config_data(arm.cfg))
    futures: deque = deque()
    candidate = 0
    while len(tasks) < n:
        if candidate >= MAX_CANDIDATES_PER_TASK * n:
            raise ConfigError(f"suite: only {len(tasks)} of {candidate} candidate tasks could "
                              f"be certified feasible ({dict(outcomes)}); the arm's settings "
                              "(--set plant.*) leave too little room")
        while len(futures) < ahead and candidate + len(futures) < MAX_CANDIDATES_PER_TASK * n:
            number = candidate + len(futures)
            futures.append(submit(candidate_outcome, number, seed, description) if submit
                           else candidate_outcome(number, seed, arm))
        future = futures.popleft()
        kept, outcome = future.result() if submit else future
        candidate += 1
        outcomes[outcome] += 1
        if kept is not None:
            tasks.append(kept)
            log(f"task t{len(tasks) - 1:03d}: candidate {kept.candidate}, "
                f"{len(kept.obstacles)} obstacles, certified clearance "
                f"{kept.certified_clearance_m * 1e3:.1f} mm")
    return tasks, outcomes


@dataclass(frozen=True)
class Variant:
    """A controller of the suite: a label, its type and settings."""

    label: str
    type: str
    settings: tuple[str, ...]

    def overrides(self) -> list[str]:
        return [f"controller.type={self.type}", *self.settings]


def parse_controllers(text: str) -> list[Variant]:
    """'pseudo-inverse,qp,barrier:qp+qp.null_space_objective=false' → variants: each
    TYPE, or LABEL:TYPE+KEY=VALUE+… for a type with settings."""
    variants: list[Variant] = []
    for item in (part.strip() for part in text.split(",")):
        label, _, spec = item.rpartition(":")
        kind, *settings = spec.split("+")
        label = label or kind
        if kind not in LAWS:
            raise ConfigError(f"--controllers {item!r}: unknown controller {kind!r}; one of "
                              f"{', '.join(LAWS)} (LABEL:TYPE+KEY=VALUE for settings)")
        if settings and not item.count(":"):
            raise ConfigError(f"--controllers {item!r}: a type with settings needs a label, "
                              f"e.g. my-{kind}:{item}")
        if NAME.fullmatch(label) is None or label in (".", ".."):
            raise ConfigError(f"--controllers {item!r}: the label {label!r} must be 1 to 100 "
                              "letters, digits, '-', '_' or '.'")
        if any("=" not in s for s in settings):
            raise ConfigError(f"--controllers {item!r}: settings are KEY=VALUE")
        if label in {v.label for v in variants}:
            raise ConfigError(f"--controllers: {label!r} given twice")
        variants.append(Variant(label, kind, tuple(settings)))
    return variants


def failure_class(row: dict[str, Any]) -> str | None:
    """None for a success (completed, every requirement met); else its class: refused,
    diverged, intrusion (a zone entered), self-collision (two of the arm's links closer than
    their gap), tracking, torque, joint range (`requirements.joint_range`), or other
    (infeasible, invalid, error, another requirement)."""
    status = row.get("status")
    if status == "completed" and row.get("pass"):
        return None
    if status in ("refused", "diverged"):
        return status
    if status != "completed":
        return "other"
    failed = (row.get("failed") or "").split()
    for prefix, kind in (("min_clearance_m.self", "self-collision"),
                         ("min_clearance", "intrusion"), ("max_tracking_error", "tracking"),
                         ("torque_limits", "torque"), ("joint_range", "joint range")):
        if any(f.startswith(prefix) for f in failed):
            return kind
    return "other"


def _check_overrides(overrides: list[str], where: str) -> None:
    for assignment in overrides:
        key = assignment.partition("=")[0].strip()
        if any(key == k or key.startswith(f"{k}.") for k in (*TASK_KEYS, "controller.type")):
            raise ConfigError(f"{where} {key}: the suite draws the task, names and places "
                              "each run and gives each controller its type; set the arm, the "
                              "controllers' settings or the run")


def suite(n: int, seed: int, controllers: list[Variant], out: Path, overrides: list[str],
          workers: int = 2, scheduler: str | None = None, force: bool = False,
          progress: bool | None = None, log=print) -> list[dict[str, Any]]:  # noqa: ANN001
    """Draws n certified tasks, runs every controller on each; returns suite.csv's rows.
    Raises ConfigError before any run for bad arguments; Ctrl-C or SIGTERM stop it after
    suite.csv and suite.md are written (`Interrupted`)."""
    from selfmotion.cosim.run.master import ensure_fmu

    if not 1 <= n <= MAX_TASKS:
        raise ConfigError(f"--tasks: must be 1 to {MAX_TASKS}, got {n}")
    if seed < 0:
        raise ConfigError(f"--seed: must be >= 0, got {seed}")
    check_workers(workers, scheduler)
    _check_overrides(overrides, "--set")
    data: dict[str, Any] = {}
    for assignment in overrides:
        apply_override(data, assignment)
    base = parse_config(_with_placeholder_path(data))
    for variant in controllers:  # a bad setting fails here, before any run
        _check_overrides(list(variant.settings), f"--controllers {variant.label}:")
        extra: dict[str, Any] = {}
        for assignment in [*overrides, *variant.overrides()]:
            apply_override(extra, assignment)
        parse_config(_with_placeholder_path(extra))
    with contextlib.ExitStack() as stack:
        stack.enter_context(RunFolder(out, "suite folder", "suite",
                                      ("suite.csv", "suite.md", "report.html", "tasks",
                                       "*.partial")))
        fmu_path = str(ensure_fmu(base, log).resolve())
        pool = stack.enter_context(Workers(workers, scheduler))
        tasks, outcomes = draw_tasks(n, seed, Arm(base), log, pool)
        (out / "tasks").mkdir()
        jobs: list[Job] = []
        info: dict[str, Any] = {}
        shas: dict[str, str] = {}
        for i, task in enumerate(tasks):
            name = f"t{i:03d}"
            config = out / "tasks" / f"{name}.toml"
            config.write_text(task.toml(name, seed, fmu_path))
            for variant in controllers:
                folder = (out / f"{name}-{variant.label}").resolve()
                settings = [*overrides, *variant.overrides(), f"name={name}-{variant.label}"]
                jobs.append(Job(str(config.resolve()), settings, {}, folder,
                                point_identity(str(config), settings, {}, force, shas)))
                info[folder.name] = {"task": name, "seed": seed, **task.cells(),
                                     "controller": variant.label}
        remove_stale(out, "point", set(info))

        def save(rows: list[dict[str, Any]]) -> None:
            table = sorted((_suite_row(info[r["point"]], r) for r in rows),
                           key=lambda r: (r["task"], r["controller"]))
            write_rows(table, out / "suite.csv")
            (out / "suite.md").write_text(summary_text(table, controllers, n, seed, outcomes))

        rows = run_jobs(jobs, "suite", save, pool, force, progress, log)
        study_page(out, log)
    return [_suite_row(info[r["point"]], r) for r in rows]


ZONE_COLUMNS = (*(f"min_clearance_o{i}_m" for i in (1, 2, 3)), "min_clearance_virtual_m",
                f"min_clearance_{SELF}_m")
"""Every row has these, in this order (None: no such zone in the task, no self-collision
pair on the arm)."""


def _suite_row(task: dict[str, Any], row: dict[str, Any]) -> dict[str, Any]:
    out = {**task, "status": row.get("status"), "pass": row.get("pass"),
           "failure_class": failure_class(row), "failed": row.get("failed"),
           "max_tracking_error_m": row.get("max_tracking_error_m"),
           **{key: row.get(key) for key in ZONE_COLUMNS}}
    for key, value in row.items():
        if key.startswith("peak_torque") or key in (
                "rms_tracking_error_m", "torque_limit_violations", "spectral_radius",
                "max_stable_step_s", "wall_time_s", "reason"):
            out[key] = value
    return out


def min_clearance(row: dict[str, Any]) -> float | None:
    """The smallest clearance of any zone in a row, m (the self-collision pairs' is not a
    zone's: their failures have their own class)."""
    values = [v for k, v in row.items() if re.fullmatch(r"min_clearance_.+_m", k)
              and k != f"min_clearance_{SELF}_m" and v is not None]
    return min(values) if values else None


def _stat(values: list[float], how: str, scale: float) -> str:
    if not values:
        return "–"
    value = statistics.median(values) if how == "median" else (
        max(values) if how == "max" else min(values))
    return f"{value * scale:.4g}"


def summary_text(rows: list[dict[str, Any]], controllers: list[Variant], n: int, seed: int,
                 outcomes: Counter) -> str:
    """suite.md: per controller the success rate, the error and clearance, failures by
    class."""
    done = len({r["task"] for r in rows})
    drawn = sum(outcomes.values())
    rejected = ", ".join(f"{count} {why}" for why, count in sorted(outcomes.items())
                         if why != "kept")
    lines = ["# Suite", "",
             f"Seed {seed}: {n} tasks certified feasible from {drawn} candidates "
             f"(rejected: {rejected or 'none'}); {len(rows)} of {n * len(controllers)} runs "
             f"done, on {done} tasks.",
             "Success: completed and every requirement met. Errors in µm, clearances in mm "
             "(the smallest over the zones of a run).", "",
             "| controller | runs | success | median error | worst error | median clearance "
             "| worst clearance | " + " | ".join(FAILURE_CLASSES) + " |",
             "|---|---|---|---|---|---|---|" + "---|" * len(FAILURE_CLASSES)]
    for variant in controllers:
        mine = [r for r in rows if r["controller"] == variant.label]
        completed = [r for r in mine if r["status"] == "completed"]
        errors = [r["max_tracking_error_m"] for r in completed
                  if r.get("max_tracking_error_m") is not None]
        clearances = [c for c in map(min_clearance, completed) if c is not None]
        classes = Counter(failure_class(r) for r in mine)
        wins = classes.pop(None, 0)
        rate = f"{wins}/{len(mine)} ({100 * wins / len(mine):.0f} %)" if mine else "–"
        lines.append(f"| {variant.label} | {len(mine)} | {rate} | "
                     f"{_stat(errors, 'median', 1e6)} | {_stat(errors, 'max', 1e6)} | "
                     f"{_stat(clearances, 'median', 1e3)} | {_stat(clearances, 'min', 1e3)} | "
                     + " | ".join(str(classes.get(c, 0)) for c in FAILURE_CLASSES) + " |")
    lines += ["", "Errors and clearances are of the completed runs; a failure's class is the "
              "first that applies: refused (stability check), diverged, intrusion (a zone "
              "entered), self-collision (two of the arm's links closer than their gap), "
              "tracking, torque, joint range, other (infeasible, invalid, error).", ""]
    return "\n".join(lines)
