"""The run's task as the controller FMU's parameters, named by the config's keys.

A compiled law reads its task from p (controllers/tunable.py): `zone[k].radius` is a
protected radius, r_b + d_s of an obstacle or R − d_s2 of the virtual zone. The FMU's
parameters are the config's own numbers instead, in FMI's structured naming (arrays and
obstacles from 1): `controller.kp`, `controller.kv`, `trajectory.radius`,
`trajectory.center[i]`, `trajectory.duration` (and a spatial arm's `trajectory.normal[i]`,
`trajectory.start[i]`), `obstacles[j].center[i]`,
`obstacles[j].radius`, `obstacles[j].safety_distance`, `obstacles[j].rho[i]`,
`virtual_obstacle.safety_distance`, `virtual_obstacle.rho[i]`, and every number of the
controller's own section (`extended_jacobian.null_gain`, `qp.k0`, …). `task_parameters`
gives them with what each element of p is in them, so that the FMU computes p from its
parameters (fmu/controller.py `TaskParameters.of`) and a tool that sets one (an obstacle's
centre) gets the law the master builds for the same config. The QP's planned self-motion
is not a parameter: it is planned from the exported task.

`config_assignments` turns such names and values back into the config's keys and values.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import casadi as ca

from selfmotion.controllers.registry import controller_type
from selfmotion.controllers.settings import Bound, bound_of
from selfmotion.cosim.config import RunConfig
from selfmotion.cosim.run.task import own_settings, protected_circles
from selfmotion.fmu.controller import Parameter, TaskParameters

FMU_UNITS = {"1/s²": "1/s2", "rad/s²": "rad/s2", "N·m": "N.m", "m²/s²": ""}
"""The config's units as the FMU's (fmu/model_description.py UNITS)."""
NOT_TUNABLE = {"qp": ("torque_limits",)}
"""Numbers of a controller's section that stay compiled in: the QP's FMU clips to its
torque limits in its own C."""


class _Declared:
    """The parameters in order, with their symbols."""

    def __init__(self) -> None:
        self.parameters: list[Parameter] = []
        self.symbols: dict[str, ca.SX] = {}

    def add(self, name: str, value: float, bound: Bound | None, description: str) -> ca.SX:
        """The parameter `name`'s symbol (declared at its first call)."""
        if name in self.symbols:
            return self.symbols[name]
        unit = "" if bound is None else FMU_UNITS.get(bound.unit, bound.unit)
        low = None if bound is None else bound.low
        high = None if bound is None else bound.high
        self.parameters.append(Parameter(name, float(value), unit, description, low, high))
        self.symbols[name] = symbol = ca.SX.sym(name)
        return symbol

    def field(self, prefix: str, section: Any, name: str, what: str  # noqa: ANN401
              ) -> ca.SX | tuple[ca.SX, ...]:
        """The number `name` of a config section (`prefix` its key), an array by entry."""
        value, bound, key = getattr(section, name), bound_of(type(section), name), \
            f"{prefix}.{name}"
        if isinstance(value, tuple):
            return tuple(self.add(f"{key}[{i + 1}]", v, bound, f"{what} {name}[{i + 1}]")
                         for i, v in enumerate(value))
        return self.add(key, value, bound, f"{what} {name}")

    def section(self, prefix: str, section: Any, fields: tuple[str, ...],  # noqa: ANN401
                what: str) -> dict[str, ca.SX]:
        """The numbers `fields` of a config section by name, arrays by entry."""
        found: dict[str, ca.SX] = {}
        for name in fields:
            symbols = self.field(prefix, section, name, what)
            key = f"{prefix}.{name}"
            if isinstance(symbols, tuple):
                found |= {f"{key}[{i + 1}]": s for i, s in enumerate(symbols)}
            else:
                found[key] = symbols
        return found

    def zone_number(self, prefix: str, section: Any, name: str  # noqa: ANN401
                    ) -> ca.SX | tuple[ca.SX, ...]:
        """`protected_circles`' numbers as parameters."""
        what = {"trajectory": "the half-circle's", "virtual_obstacle":
                "the virtual obstacle's"}.get(prefix) or f"obstacle {section.name}'s"
        return self.field(prefix, section, name, what)


def task_parameters(cfg: RunConfig) -> TaskParameters:
    """The task of `cfg` as FMU parameters, and the laws' p in them (module docstring)."""
    d = _Declared()
    c, t = cfg.controller, cfg.trajectory
    expressions = {
        "controller.kp": d.add("controller.kp", c.kp, bound_of(type(c), "kp"),
                               "task-space stiffness Kp, eq. (7)"),
        "controller.kv": d.add("controller.kv", c.damping, bound_of(type(c), "kv"),
                               "task-space damping Kv, eq. (7)"),
        **d.section("trajectory", t, ("radius", "center", "duration"), "the half-circle's")}
    if cfg.plant_parameters.spatial:  # the plane, its defaults where unset
        for key, values in zip(("normal", "start"), t.plane, strict=True):
            expressions |= {f"trajectory.{key}[{i + 1}]": d.add(
                f"trajectory.{key}[{i + 1}]", v, bound_of(type(t), key),
                f"the half-circle's {key}[{i + 1}]") for i, v in enumerate(values)}
    for k, zone in enumerate(protected_circles(cfg, d.zone_number), start=1):  # of symbols
        zone_numbers = {**{f"zone[{k}].center[{i + 1}]": c for i, c in enumerate(zone.center)},
                        f"zone[{k}].radius": zone.radius,
                        **{f"zone[{k}].rho[{i + 1}]": r for i, r in enumerate(zone.rho)}}
        expressions |= {name: ca.SX(symbol) for name, symbol in zone_numbers.items()}
    settings, prefix = own_settings(cfg), controller_type(c.type).section
    if settings is not None and prefix is not None:
        kept = NOT_TUNABLE.get(prefix, ())
        numbers = tuple(f.name for f in dataclasses.fields(settings)
                        if f.name not in kept and _number(getattr(settings, f.name)))
        expressions |= d.section(prefix, settings, numbers, f"[{prefix}]")
    return TaskParameters(tuple(d.parameters), tuple(d.symbols.values()), expressions)


def _number(value: Any) -> bool:  # noqa: ANN401
    """A finite float, or a tuple of them (not a flag, a name or an integer count)."""
    if isinstance(value, tuple):
        return bool(value) and all(_number(v) for v in value)
    return isinstance(value, float) and math.isfinite(value)


NAME = re.compile(r"(?P<key>[a-z_]+(?:\[\d+\])?(?:\.[a-z_][a-z0-9_]*)+)(?:\[(?P<index>\d+)\])?")


def config_assignments(values: dict[str, float]) -> dict[str, float | list[float]]:
    """FMU parameter names (module docstring) and values as the config's keys (obstacles
    from 0, as `--set` counts them) and values, an array's entries (all of them, from 1)
    as one list: ``obstacles[1].center[1] = 0.2, obstacles[1].center[2] = 0.1`` →
    ``{"obstacles.0.center": [0.2, 0.1]}``. ValueError for a name that is none."""
    found: dict[str, float | list[float]] = {}
    entries: dict[str, dict[int, float]] = {}
    for name, value in values.items():
        match = NAME.fullmatch(name)
        if match is None:
            raise ValueError(f"{name!r} is not a config key in FMI's structured naming")
        key = re.sub(r"\[(\d+)\]", lambda m: f".{int(m.group(1)) - 1}", match["key"])
        if match["index"] is None:
            found[key] = value
        else:
            entries.setdefault(key, {})[int(match["index"])] = value
    for key, by_index in entries.items():
        if sorted(by_index) != list(range(1, len(by_index) + 1)):
            raise ValueError(f"{key}: entries {sorted(by_index)}, not 1 to {len(by_index)}")
        found[key] = [by_index[i] for i in sorted(by_index)]
    return found
