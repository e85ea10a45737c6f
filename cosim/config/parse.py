"""Raw TOML data → a `RunConfig`: keys of an earlier layout moved, every section decoded,
the checks across sections made."""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

from selfmotion.controllers.registry import controllers
from selfmotion.controllers.settings import show
from selfmotion.cosim.config.checks import check_arm, check_controllers, check_reach, check_sizes
from selfmotion.cosim.config.decode import ConfigError, decode
from selfmotion.cosim.config.sections import ControllerConfig, RunConfig
from selfmotion.robot.presets import PRESETS

MAX_OBSTACLES = 64
"""[[obstacles]] at most: each adds n clearances (one per link) to every step's generated
code."""


class ConfigDeprecation(UserWarning):
    """A key of an earlier layout, read as its new one."""


def moved_keys(data: dict[str, Any]) -> list[str]:
    """Moves the keys of [controller] that are now a controller's own
    (`ControllerType.formerly`) into its section, in place; one message per key moved.
    ConfigError when a key is set under both names."""
    table = data.get("controller")
    if not isinstance(table, dict):
        return []
    data["controller"] = table = dict(table)
    shared = {f.name for f in dataclasses.fields(ControllerConfig)}
    messages = []
    for old in [key for key in table if key not in shared]:
        targets = [(c.section, c.formerly[old]) for c in controllers().values()
                   if old in c.formerly and c.section is not None]
        if not targets:
            continue  # an unknown key: the decoder names it
        value = table.pop(old)
        for section, key in targets:
            own = data.setdefault(section, {})
            if not isinstance(own, dict):
                raise ConfigError(f"{section}: expected a table, got {show(own)}")
            if key in own:
                raise ConfigError(f"controller.{old}: also set as {section}.{key}; set only "
                                  f"{section}.{key} (controller.{old} is its old name)")
            data[section] = {**own, key: value}
        new = " and ".join(f"{section}.{key}" for section, key in targets)
        messages.append(f"controller.{old} is now {new} (docs/config.md); read as such")
    return messages


def parse_config(data: dict[str, Any]) -> RunConfig:
    """The `RunConfig` of raw TOML data (a file's, with --set applied); ConfigError naming
    the key otherwise."""
    data = dict(data)
    for message in moved_keys(data):
        warnings.warn(message, ConfigDeprecation, stacklevel=2)
    if "obstacles" in data and not isinstance(data["obstacles"], list):
        raise ConfigError("obstacles: expected an array of tables ([[obstacles]])")
    if len(data.get("obstacles", ())) > MAX_OBSTACLES:
        raise ConfigError(f"obstacles: {len(data['obstacles'])} obstacles, more than the "
                          f"maximum {MAX_OBSTACLES}")
    robot = data.get("robot")
    name = robot.get("preset") if isinstance(robot, dict) else None
    preset = PRESETS.get(name) if isinstance(name, str) else None
    if "obstacles" not in data and preset is not None and preset.spatial:
        data["obstacles"] = []  # the default obstacle is the paper's, in its plane
    cfg = decode(RunConfig, data, "")
    if cfg.qp.joint_position_limits is None:  # the QP keeps the ranges a run must keep
        cfg = dataclasses.replace(cfg, qp=dataclasses.replace(
            cfg.qp, joint_position_limits=cfg.requirements.joint_range))
    names = [o.name for o in cfg.obstacles]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ConfigError(f"obstacles[{i}].name: {name!r} is also the name of "
                              f"obstacles[{names.index(name)}]; names must be unique")
    zones = [*names, *(["virtual"] if cfg.virtual_obstacle.enabled else [])]
    for i, z in enumerate(cfg.requirements.zones):
        if z.name not in zones:
            raise ConfigError(f"requirements.zones[{i}].name: no protected zone {show(z.name)} "
                              f"(zones: {', '.join(zones) or 'none'})")
    if cfg.virtual_obstacle.enabled and cfg.virtual_obstacle.safety_distance >= \
            cfg.trajectory.radius:
        raise ConfigError("virtual_obstacle.safety_distance: must be < trajectory.radius")
    over = "cosim.duration" if cfg.cosim.duration is not None else "trajectory.duration"
    if cfg.cosim.step > cfg.duration:
        raise ConfigError(f"cosim.step: {cfg.cosim.step} s is longer than the run "
                          f"({cfg.duration} s, {over})")
    check_sizes(cfg, over)
    ratio = cfg.duration / cfg.cosim.step
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ConfigError(f"cosim.step: {cfg.cosim.step:g} s does not divide the run's "
                          f"duration {cfg.duration:g} s ({over}; {ratio:.6g} steps); choose a "
                          "step that does, or set cosim.duration")
    check_arm(cfg)
    check_reach(cfg)
    check_controllers(cfg)
    return cfg


