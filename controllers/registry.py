"""The controllers by name: each controller module declares one `ControllerType`.

A module of this package that defines `CONTROLLER = ControllerType(...)` is a controller:
its name (the config's `controller.type`), its factory, its own config section (a settings
dataclass whose fields carry their ranges: controllers/settings.py; e.g. `[qp]`), its
checks against the arm, its requirements, how its diagnostics become summary figures,
which diagnostic marks events, and how it is exported as an FMU. Adding a controller is one
such module (and an example config and a test); the master, the config, the docs' table of
keys and the command line find it here.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from selfmotion.controllers.base import Controller
from selfmotion.controllers.law import Reference
from selfmotion.controllers.self_motion import PlannedSelfMotion
from selfmotion.robot import ArmModel
from selfmotion.robot.obstacles import ProtectedCircle
from selfmotion.robot.parameters import ArmParameters


@dataclass(frozen=True)
class Context:
    """What a controller is built from."""

    model: ArmModel
    """The controller's own model of the arm."""
    reference: Reference
    circles: list[ProtectedCircle]
    gains: Any
    """The `[controller]` table (cosim/config.py `ControllerConfig`): what every law shares,
    the task-space gains kp, damping (eq. 7) and the distance in h."""
    settings: Any
    """The controller's own section (its `settings` dataclass), or None."""
    plan: Callable[[], PlannedSelfMotion | None]
    """The self-motion planned over the path from the start (computed when called)."""
    parameters: dict[str, float] = field(default_factory=dict)
    """The task's numbers by the names a controller FMU's parameters have (the config's keys
    in FMI's structured naming: cosim/run/parameters.py)."""
    keep_ranges: bool = False
    """Whether the run must keep q within the arm's joint ranges: h then keeps off them
    (robot/obstacles.py `objective`)."""


@dataclass(frozen=True)
class Statistics:
    """Per diagnostic over a run: its smallest value, largest |value| and the steps it was
    positive; and the controller's time per step."""

    minimum: dict[str, float]
    max_abs: dict[str, float]
    positive_steps: dict[str, int]
    median_us: float | None
    p99_us: float | None


@dataclass(frozen=True)
class Event:
    """A diagnostic whose turning positive (or back to 0) is an event of the run."""

    diagnostic: str
    describe: Callable[[float, bool, dict[str, float], Any], str]
    """(t, entering, the diagnostics by name, the law's settings) → the event's sentence."""


def _no_figures(stats: Statistics, settings: Any) -> dict[str, Any]:  # noqa: ANN401
    return {}


def _never(settings: Any) -> bool:  # noqa: ANN401
    return False


def _plans_never(settings: Any, arm: ArmParameters) -> bool:  # noqa: ANN401
    return False


def _no_hint(gains: Any, settings: Any, step: float) -> str:  # noqa: ANN401
    return ""


def _no_check(settings: Any, arm: ArmParameters, configured: bool) -> None:  # noqa: ANN401
    return None


def _no_failures(requirements: Any, summary: dict[str, Any]) -> list[Failure]:  # noqa: ANN401
    return []


def _no_files(settings: Any) -> tuple[str, ...]:  # noqa: ANN401
    return ()


@dataclass(frozen=True)
class Failure:
    """A requirement a run broke: its key in [requirements], the value the run reached,
    the limit, when (s; None if not one time)."""

    requirement: str
    value: Any
    limit: Any
    time_s: float | None = None


class ExportError(ValueError):
    """The controller cannot be exported as configured; the message names the keys."""


@dataclass(frozen=True)
class Export:
    """What a controller's FMU is made from (`ControllerType.export`)."""

    controller: Controller
    """The law as the run would use it."""
    spec: Any
    """fmu/controller.py `ControllerSpec`: its names and config (its law and parameters
    are the controller's to fill in)."""
    task: Any
    """fmu/controller.py `TaskParameters`: the task's numbers as the FMU's parameters."""
    path: Path
    fmi: int
    q0: Any
    """The run's start, rad (a QP's warm start)."""
    log: Callable[[str], None]


@dataclass(frozen=True)
class ControllerType:
    name: str
    """`controller.type` in a config."""
    summary: str
    """One line for --help and the docs."""
    build: Callable[[Context], Controller]
    order: int = 100
    """Where it is listed (the paper's laws first)."""
    section: str | None = None
    """The config section of its own settings, if any."""
    settings: type | None = None
    """Its settings dataclass (the section's keys, defaults and ranges)."""
    formerly: dict[str, str] = field(default_factory=dict)
    """Keys of its section that were once keys of [controller]: old name → its name in the
    section. The old key is still read, with a deprecation message."""
    check: Callable[[Any, ArmParameters, bool], None] = _no_check
    """(its settings, the arm, whether it is the configured controller) → None, or
    SettingError naming a key of its section (e.g. an array of one entry per joint)."""
    requirements: type | None = None
    """A dataclass of the keys it adds to [requirements] (with their ranges)."""
    judge: Callable[[Any, dict[str, Any]], list[Failure]] = _no_failures
    """([requirements], the run's summary) → the requirements of its own that the run
    broke."""
    export: Callable[[Export], Path] | None = None
    """Writes its controller FMU (`selfmotion export`); None if it has none."""
    files: Callable[[Any], tuple[str, ...]] = _no_files
    """The files its law is read from (their contents, not their paths, are part of the
    run's identity)."""
    figures: Callable[[Statistics, Any], dict[str, Any]] = _no_figures
    """Summary figures from its diagnostics."""
    event: Event | None = None
    plans: Callable[[Any, ArmParameters], bool] = _plans_never
    """Whether, with these settings and on this arm (the controller's), it follows a
    planned self-motion (`Context.plan`)."""
    keeps_joint_ranges: Callable[[Any], bool] = _never
    """Whether, with these settings, it keeps q within the arm's joint ranges."""
    hint: Callable[[Any, Any, float], str] = _no_hint
    """(the [controller] gains, its settings, the step h) → what to add to a refusal by
    the stability check ("; ..." naming gains that would be stable), or ""."""
    external: bool = False
    """The law is not this package's but read from a file (a controller FMU): the suite
    and the docs' list of laws leave it out."""


@cache
def controllers() -> dict[str, ControllerType]:
    """Every controller of this package, by name, in their order."""
    import selfmotion.controllers as package

    found = []
    for module in pkgutil.iter_modules(package.__path__):
        declared = getattr(importlib.import_module(f"{package.__name__}.{module.name}"),
                           "CONTROLLER", None)
        if isinstance(declared, ControllerType):
            found.append(declared)
    return {c.name: c for c in sorted(found, key=lambda c: (c.order, c.name))}


def controller_type(name: str) -> ControllerType:
    """The controller called `name`; ValueError naming the known ones otherwise."""
    known = controllers()
    if name not in known:
        raise ValueError(f"unknown controller {name!r}; one of {', '.join(known)}")
    return known[name]
