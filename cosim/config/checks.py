"""The checks across sections, once each section is valid by itself: arrays of one entry
per joint, the path within reach, the run's size, each controller's own checks
against the arm (controllers/registry.py `ControllerType.check`)."""

from __future__ import annotations

import math

import numpy as np

from selfmotion.controllers.registry import controllers
from selfmotion.controllers.settings import SettingError
from selfmotion.cosim.config.decode import ConfigError
from selfmotion.cosim.config.sections import RunConfig
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.fmu.variables import MAX_SUBSTEPS
from selfmotion.robot.parameters import MIN_SEGMENT

MAX_STEPS = 1_000_000
"""Communication steps of a run at most: 1000 s at the default 1 ms. The stability check's
nominal run keeps every row in memory (23 to 45 doubles a step for the PUMA, more for longer
arms: up to 0.4 GB here)."""
MAX_RUN_SUBSTEPS = 100_000_000
"""RK4 sub-steps inside the FMU over a run at most (about 0.7 µs each: a minute or so)."""


def check_arm(cfg: RunConfig) -> None:
    """Every per-joint and per-link array has one entry per joint (link segment), every
    point as many coordinates as the arm's points (2 planar, 3 spatial), a planar arm's path
    no plane of its own, and each model's last link segment is at least MIN_SEGMENT long
    (its direction must be defined)."""
    arm = cfg.plant_parameters
    n, links, k = arm.n, arm.segments, arm.dimension
    for key in ("normal", "start", "orientation"):
        if not arm.spatial and getattr(cfg.trajectory, key) is not None:
            raise ConfigError(f"trajectory.{key}: {arm.name} is a planar arm: its path lies in "
                              "its plane (trajectory.normal, trajectory.start and "
                              "trajectory.orientation are for spatial arms)")
    if arm.spatial:
        check_plane(*cfg.trajectory.plane)
    for key, value, count, what in (
            ("trajectory.center", cfg.trajectory.center, k, "coordinate"),
            *((f"obstacles[{i}].center", o.center, k, "coordinate")
              for i, o in enumerate(cfg.obstacles)),
            ("plant.q0", cfg.plant.q0, n, "joint"),
            *((f"obstacles[{i}].rho", o.rho, links, "link")
              for i, o in enumerate(cfg.obstacles)),
            ("virtual_obstacle.rho", cfg.virtual_obstacle.rho, links, "link")):
        if value is not None and len(value) != count:
            kind = ("planar" if not arm.spatial else "spatial") + " arm"
            raise ConfigError(f"{key}: needs {count} entries, one per {what} of {arm.name} "
                              f"(robot.preset, a {kind}), got {len(value)}")
    if arm.n <= arm.task_dimension:
        raise ConfigError(f"trajectory.orientation: {arm.name} has {arm.n} joints and a task of "
                          f"{arm.task_dimension} coordinates leaves none redundant (hold no "
                          "orientation, or take an arm of more joints)")
    hand = float(arm.radii[-1])
    if cfg.virtual_obstacle.enabled and hand and \
            cfg.virtual_obstacle.safety_distance <= hand:
        raise ConfigError(
            f"virtual_obstacle.safety_distance: {cfg.virtual_obstacle.safety_distance!r} m is "
            f"not more than {arm.name}'s hand capsule radius {hand:g} m: the virtual zone, "
            "grown by it, would hold the tool point on the path (set it above "
            f"{hand:g} m, or virtual_obstacle.enabled = false)")
    for where, params in (("plant", arm), ("controller.model", cfg.controller_parameters)):
        last = float(params.segment_lengths()[-1])
        if last < MIN_SEGMENT:
            raise ConfigError(
                f"{where}.tool_length: {params.tool_length!r} m leaves {arm.name}'s last link "
                f"segment {last * 1e3:.3g} mm long; it must be at least {MIN_SEGMENT * 1e3:g} "
                "mm (a shorter one has no direction)")


def check_plane(normal: tuple[float, ...], start: tuple[float, ...]) -> None:
    """A spatial half-circle's normal is not zero, its start direction neither zero nor
    along the normal (any lengths: scaled first, so that 1e308 does not overflow)."""
    n, v = np.array(normal, dtype=float), np.array(start, dtype=float)
    if not np.any(n):
        raise ConfigError("trajectory.normal: must not be zero")
    n /= np.max(np.abs(n))
    n /= np.linalg.norm(n)
    scale = np.max(np.abs(v))
    across = v / scale - np.dot(v / scale, n) * n if scale else v
    if not float(np.linalg.norm(across)) > 1e-9:
        raise ConfigError(f"trajectory.start: {list(start)} must not be zero or along the "
                          f"normal {list(normal)}")


def check_reach(cfg: RunConfig) -> None:
    """Every point of the path within the annulus (shell) that the link segments reach
    about the shoulder, their first point."""
    params = cfg.plant_parameters
    lengths = list(params.segment_lengths())
    reach = sum(lengths)
    inner = max(0.0, 2 * max(lengths) - reach)
    path = HalfCircle.of(cfg.trajectory, params.spatial)
    frames = params.transforms(np.zeros(len(params.d)))
    shoulder = (frames[params.point_frames[0]][:3, 3] - params.shoulder)[list(params.axes)]
    for k in range(181):
        al = math.pi / 2 + math.pi * k / 180
        r = float(np.linalg.norm(path.point(al) - shoulder))
        if not inner <= r <= reach:
            raise ConfigError(
                f"trajectory: unreachable: the point at alpha = {math.degrees(al):.0f} deg is "
                f"{r:.3f} m from the shoulder, the arm reaches {inner:.3f}..{reach:.3f} m "
                "(trajectory.center, trajectory.radius, plant.tool_length)")


def check_sizes(cfg: RunConfig, over: str) -> None:
    """The run's communication steps and the FMU's RK4 sub-steps within their bounds; `over`
    names the key of the run's duration."""
    h, duration = cfg.cosim.step, cfg.duration
    steps = duration / h
    if steps > MAX_STEPS + 0.5:
        raise ConfigError(f"cosim.step: {h!r} s gives {steps:.3g} communication steps over the "
                          f"run's {duration:g} s ({over}), more than the maximum {MAX_STEPS}")
    per_step = max(1, math.ceil(h / cfg.plant.internal_step * (1 - 1e-12)))
    if per_step > MAX_SUBSTEPS:
        raise ConfigError(
            f"plant.internal_step: {cfg.plant.internal_step!r} s needs {per_step} RK4 sub-steps "
            f"per communication step of {h:g} s (cosim.step), more than the FMU's "
            f"{MAX_SUBSTEPS} (docs/fmu.md)")
    if per_step * steps > MAX_RUN_SUBSTEPS:
        raise ConfigError(
            f"plant.internal_step: {cfg.plant.internal_step!r} s gives {per_step * steps:.3g} "
            f"RK4 sub-steps in the FMU over the run's {duration:g} s ({over}), {per_step} per "
            f"communication step of {h:g} s (cosim.step), more than the maximum {MAX_RUN_SUBSTEPS}")


def check_controllers(cfg: RunConfig) -> None:
    """Each controller's checks of its own section against the arm."""
    for kind in controllers().values():
        if kind.section is None:
            continue
        try:
            kind.check(getattr(cfg, kind.section), cfg.plant_parameters,
                       kind.name == cfg.controller.type)
        except SettingError as e:
            raise ConfigError(f"{kind.section}.{e.key}: {e}") from None


