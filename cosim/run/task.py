"""The task of a run, built once from its config: `Task.of(cfg)`.

A `Task` is the configured arm's model, the half-circle (cosim/run/trajectory.py), the real
obstacles and the virtual one as protected circles with their weights ρ
(`protected_circles`), the controller with its own typed settings, and whether the run
keeps the joint ranges. From it come the self-motion grid of 3-joint arms and the plan a
controller may follow (`self_motion_grid`, `planned_self_motion`), the start q0
(`initial_configuration`) and the checks before a run (`feasibility`); the master hands
the task to the controller, the stability check, the recorder, the export and the figures.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from selfmotion.controllers.registry import ControllerType, controller_type
from selfmotion.controllers.self_motion import PlannedSelfMotion
from selfmotion.cosim.config import RunConfig
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.robot import ArmModel
from selfmotion.robot.feasibility import (
    Problem,
    configuration_problems,
    path_problems,
    reachable_within_limits,
)
from selfmotion.robot.initial import constrained_minimum
from selfmotion.robot.obstacles import ProtectedCircle, anti_collision, objective, self_collision
from selfmotion.robot.planner import SAMPLES, PlannedPath, plan_self_motion
from selfmotion.robot.self_motion import Chain, SelfMotionGrid, completable, plan

START_CLEARANCE = 1e-3
"""m: the initial configuration keeps at least this from every protected zone."""
START_JOINT_MARGIN = 0.05
"""rad: a start kept within the joint ranges keeps this far from their bounds."""
START_GUESSES = 8
"""Configurations of the self-motion at x_d(0) that IPOPT starts from when robot.initial's
guesses give no acceptable start."""
GRID_PATH_SAMPLES, GRID_ANGLES = 201, 360
"""The self-motion grid that the start is checked on and the QP's plan made on
(robot/self_motion.py)."""

def link_weights(rho: tuple[float, ...] | None, paper: tuple[float, float, float],
                 links: int) -> tuple[float, ...]:
    """ρ of the link segments: as configured, or the paper's three spread over them (its
    first, its middle one links − 2 times, its last)."""
    if rho is not None:
        return rho
    return (paper[0], *([paper[1]] * (links - 2)), paper[2])


OBSTACLE_RHO, VIRTUAL_RHO = (0.02, 0.07, 0.001), (0.2, 0.1, 0.01)
"""The paper's ρ1 and ρ2 (§IV) for the upper arm, forearm and hand."""


Number = Callable[[str, Any, str], Any]
"""(the section's key in FMI's structured naming, the section, a field) → its number, or
a tuple of them for an array: the value, or the FMU parameter's symbol."""


def _value(prefix: str, section: Any, name: str) -> Any:  # noqa: ANN401
    return getattr(section, name)


def protected_circles(cfg: RunConfig, number: Number = _value) -> list[ProtectedCircle]:
    """The real obstacles (r_b + d_s) and the virtual one (R − d_s2), in config order; of
    the config's numbers, or of what `number` makes of them (the controller FMU's
    parameters: cosim/run/parameters.py)."""
    n = cfg.plant_parameters.segments
    circles = []
    for j, o in enumerate(cfg.obstacles, start=1):
        o = dataclasses.replace(o, rho=link_weights(o.rho, OBSTACLE_RHO, n))
        at = f"obstacles[{j}]"
        circles.append(ProtectedCircle(
            o.name, tuple(number(at, o, "center")),
            number(at, o, "radius") + number(at, o, "safety_distance"),
            tuple(number(at, o, "rho"))))
    v, t = cfg.virtual_obstacle, cfg.trajectory
    if v.enabled:
        v = dataclasses.replace(v, rho=link_weights(v.rho, VIRTUAL_RHO, n))
        circles.append(ProtectedCircle(
            "virtual", tuple(number("trajectory", t, "center")),
            number("trajectory", t, "radius") - number("virtual_obstacle", v,
                                                       "safety_distance"),
            tuple(number("virtual_obstacle", v, "rho"))))
    return circles


def own_settings(cfg: RunConfig, kind: str | None = None) -> Any:  # noqa: ANN401
    """The configured controller's own section (e.g. cfg.qp; that of the controller `kind`
    if given), or None: a controller's settings dataclass."""
    section = controller_type(kind or cfg.controller.type).section
    return getattr(cfg, section) if section else None


@dataclass(frozen=True)
class Task:
    """What a run is asked to do, built once from its config (`Task.of`)."""

    cfg: RunConfig
    model: ArmModel
    """The configured arm's model (the plant's parameters): the start, the checks before
    the run and the results' task velocity; the simulation itself is the FMU's."""
    trajectory: HalfCircle
    circles: list[ProtectedCircle]
    controller: ControllerType
    settings: Any
    """The controller's own section (its settings dataclass), or None."""
    keeps_ranges: bool
    """Whether the controller keeps q within the arm's joint ranges."""
    joint_limits: bool
    """Whether the run must keep q within the ranges (a requirement or the law's)."""
    plans: bool
    """Whether the controller follows a planned self-motion."""

    @classmethod
    def of(cls, cfg: RunConfig) -> Task:
        kind = controller_type(cfg.controller.type)
        settings = own_settings(cfg)
        keeps = kind.keeps_joint_ranges(settings)
        return cls(cfg, ArmModel(cfg.plant_parameters),
                   HalfCircle.of(cfg.trajectory, cfg.plant_parameters.spatial),
                   protected_circles(cfg), kind, settings, keeps,
                   cfg.requirements.joint_range or keeps,
                   kind.plans(settings, cfg.controller_parameters))


PLAN_MARGINS = (10e-3, 5e-3, 2e-3)
"""m: a planned self-motion keeps every link the first of these that it can outside every
zone (the QP's barriers hold the rest: the smoothed plan may cut a corner)."""


def self_motion_grid(task: Task, model: ArmModel, joint_limits: bool) -> SelfMotionGrid:
    """The task's self-motion grid for `model` (the plant's or the controller's), within
    its joint ranges if `joint_limits`, over the path: to the run's end or the half-circle's
    (x_d is held after it, and so is a plan), whichever comes first."""
    limits = model.params.free_joint_limits if joint_limits else None
    path = min(task.cfg.duration, task.trajectory.duration)
    return SelfMotionGrid.sample(model, task.trajectory, task.circles, path, limits,
                                 samples=GRID_PATH_SAMPLES, angles=GRID_ANGLES)


def planning_limits(model: ArmModel, joint_limits: bool) -> np.ndarray | None:
    """The ranges a run's plan keeps (START_JOINT_MARGIN inside the arm's), if any."""
    return model.params.free_joint_limits + np.array([START_JOINT_MARGIN, -START_JOINT_MARGIN]) \
        if joint_limits else None


def plan_duration(task: Task) -> float:
    """What a plan covers, s: to the run's end or the half-circle's (x_d is held after it)."""
    return min(task.cfg.duration, task.trajectory.duration)


def planned_path(task: Task, model: ArmModel, joint_limits: bool, start: np.ndarray | None,
                 pinned: bool = False, guess: PlannedPath | None = None) -> PlannedPath:
    """The planner's self-motion for `model` over the path (robot/planner.py) with the
    first of PLAN_MARGINS that it certifies, within `planning_limits`; from near `start`
    (rad), or from it exactly if `pinned`. With `guess` (a plan from near `start`), only
    that plan's margin and `guess` itself at its samples are tried (a quick try). Not certified
    (`PlannedPath.certified`, its reason) when it finds none."""
    return plan_self_motion(model, task.trajectory, task.circles, plan_duration(task),
                            planning_limits(model, joint_limits),
                            PLAN_MARGINS if guess is None else guess.margin_m, start,
                            task.cfg.controller.distance, pinned=pinned, guess=guess,
                            **({} if guess is None else {"starts": 1, "max_samples": SAMPLES}))


def start_on_plan(task: Task, q0: np.ndarray | None, error: str = ""
                  ) -> tuple[np.ndarray, PlannedPath]:
    """For more than three joints: the start and the planned self-motion it is on (not
    certified when the planner found none: its reason says why). With plant.q0, the plan
    from it. Otherwise the plan from near q0 (the min-h start; `error` says why there is
    none if q0 is None), or, failing that, from anywhere (the planner's own starts), and
    the start at the minimum of h (`plant.initial`) nearest to the
    plan's start with the plan solved again from there (warm; or planned anew from there,
    at the same margin, when the minimum lies in another basin), so that a law descending h
    does not start off its minimum; else the plan's start. ValueError when there is no
    start."""
    model, limits = task.model, task.joint_limits
    if task.cfg.plant.q0 is not None:
        given = np.array(task.cfg.plant.q0)
        return given, planned_path(task, model, limits, given, pinned=True)
    path = planned_path(task, model, limits, q0)
    if not path.certified and q0 is not None:
        # The minimum of h may lie on a self-motion cut off from the end (as a 3-joint
        # arm's grid start avoids): plan from anywhere, and start on that plan instead.
        anywhere = planned_path(task, model, limits, None)
        path = anywhere if anywhere.certified else path
    if not path.certified:
        if q0 is None:
            raise ValueError(f"{error}; and the planner {path.reason}")
        return q0, path
    try:
        minimum = initial_configuration(task, near=path.q[0])
    except ValueError:
        return path.q[0], path
    pinned = planned_path(task, model, limits, minimum, pinned=True, guess=path)
    if not pinned.certified:  # a minimum in another basin: a plan of its own from there
        pinned = plan_self_motion(model, task.trajectory, task.circles, plan_duration(task),
                                  planning_limits(model, limits), path.margin_m, minimum,
                                  task.cfg.controller.distance, pinned=True)
    return (minimum, pinned) if pinned.certified else (path.q[0], path)


def planned_self_motion(task: Task, model: ArmModel, q0: np.ndarray | None,
                        grid: SelfMotionGrid | None = None, path: PlannedPath | None = None
                        ) -> PlannedSelfMotion | None:
    """The QP's plan (`qp.plan`): the continuous self-motion over the whole run that keeps
    a margin (PLAN_MARGINS) from every zone at the least Σ h, from q0. For three joints,
    on the self-motion grid (robot/self_motion.py `plan`), from q0's cell, on `grid` (else
    the model's own, within the joint ranges if the QP keeps them); for more, the
    planner's (robot/planner.py), `path` (the start's, when it is for this model and its
    ranges) or one planned from q0. None when there is none or it is not asked for: the
    QP then descends h."""
    if not task.plans:
        return None
    if not model.params.gridded:
        path = path or planned_path(task, model, task.keeps_ranges, q0, pinned=q0 is not None)
        return PlannedSelfMotion.smoothed(path.times, path.q) if path.certified else None
    grid = grid or self_motion_grid(task, model, task.keeps_ranges)
    h = ca.Function("h", [model.q], [objective(model, task.circles, task.cfg.controller.distance)])
    usable = grid.clearance >= min(PLAN_MARGINS)  # h of the cells a plan may use, only
    cells = grid.q[usable]
    cost = np.full(grid.clearance.shape, np.inf)
    if len(cells):
        cost[usable] = h.map(len(cells))(cells.T).full().ravel()
    start = None if q0 is None else grid.cell(q0, Chain.of(model))
    for margin in PLAN_MARGINS:
        planned = plan(grid, cost, margin, start)
        if planned is not None:
            return PlannedSelfMotion.smoothed(grid.times, planned)
    return None


def initial_configuration(task: Task, grid: SelfMotionGrid | None = None,
                          near: np.ndarray | None = None) -> np.ndarray:
    """plant.q0 if given; else argmin h(q) (or ½qᵀq) with x(q) = x_d(0), every link at
    least START_CLEARANCE outside every zone, q at least START_JOINT_MARGIN inside the
    joint ranges when the run keeps them (`Task.joint_limits`), and, where the self-motion
    grid finds one, on a self-motion that stays collision-free to the end of the path
    (robot/self_motion.py `completable`): a start cut off from the end dooms every law.
    IPOPT starts from robot.initial's guesses, then from such configurations. `grid` is the
    run's self-motion grid (`self_motion_grid`, within the ranges if the run keeps them);
    arms of more than three joints have none, and only the guesses are tried. With `near`
    (rad), IPOPT starts from there alone: the minimum nearest to it."""
    cfg, model, circles = task.cfg, task.model, task.circles
    if cfg.plant.q0 is not None:
        return np.array(cfg.plant.q0)
    x0 = task.trajectory(0.0)[0]
    grown = [dataclasses.replace(c, radius=c.radius + START_CLEARANCE) for c in circles]
    limits = model.params.free_joint_limits if task.joint_limits else None
    rows = [anti_collision(model, c, "segment") for c in grown]
    if model.params.self_collision:
        rows.append(self_collision(model, "segment", START_CLEARANCE))
    if limits is not None:
        inner = limits + np.array([START_JOINT_MARGIN, -START_JOINT_MARGIN])
        rows += [ca.DM(inner[:, 0]) - model.q, model.q - ca.DM(inner[:, 1])]
    h = objective(model, circles, cfg.controller.distance, limits) \
        if cfg.plant.initial == "min-h" else None
    g = ca.vertcat(*rows) if rows else None
    attempts: list[dict] = [{}] if near is None else [{"starts": (tuple(near),)}]
    accept = None
    if model.params.gridded and near is None:
        grid = grid or self_motion_grid(task, model, limits is not None)
        good = completable(grid, START_CLEARANCE)
        chain = Chain.of(model)

        def completes(q: np.ndarray) -> bool:
            side, j = grid.cell(q, chain)
            return bool(good[side, [j - 1, j, (j + 1) % GRID_ANGLES]].any())

        accept = completes if good.any() else None
        free = good if good.any() else grid.clearance[0] > START_CLEARANCE
        attempts.append({"starts": tuple(tuple(q) for q in _spread(grid.q[0][free]))})
    error = None
    for attempt in attempts:
        try:
            return constrained_minimum(model, x0, h, g, accept=accept, **attempt)
        except ValueError as e:
            error = e
    within = " within the joint ranges" if limits is not None else ""
    raise ValueError(
        f"plant.initial = {cfg.plant.initial!r}: no start{within} with the tool point at "
        f"x_d(0) = [{', '.join(f'{v:.4g}' for v in x0)}] m keeps every link "
        f"{START_CLEARANCE * 1e3:g} mm outside every protected zone "
        f"({', '.join(c.name for c in circles)}): {error}"
    ) from None


def _spread(q: np.ndarray) -> np.ndarray:
    """START_GUESSES of the configurations q (m×n), evenly spread over them."""
    return q[np.linspace(0, len(q) - 1, min(len(q), START_GUESSES)).astype(int)]


class InfeasibleTask(ValueError):
    """The task cannot be done as configured; `problems` say why (robot/feasibility.py)."""

    def __init__(self, problems: list[Problem]) -> None:
        super().__init__("infeasible task: " + "; ".join(p.message for p in problems))
        self.problems = problems


def feasibility(task: Task, q0: np.ndarray | None) -> list[Problem]:
    """What makes the task impossible before it runs: a zone over the tool's path or the
    shoulder, a start off the path or inside a zone, joints outside their ranges."""
    cfg, model, trajectory, circles = task.cfg, task.model, task.trajectory, task.circles
    limits = model.params.free_joint_limits if task.joint_limits else None
    problems = path_problems(model, trajectory, circles, cfg.duration)
    if q0 is not None:
        problems += configuration_problems(model, q0, circles, limits, trajectory(0.0)[0],
                                           "plant.q0" if cfg.plant.q0 else "q0")
    if limits is not None:
        problems += reachable_within_limits(model, trajectory, cfg.duration, limits)
    return problems
