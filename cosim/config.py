"""Run configuration: TOML files, validated before anything runs (docs/config.md).

`load_config(path, overrides)` returns a `RunConfig` or raises `ConfigError`, whose
message names the dotted key and what is wrong with it. Overrides are `KEY=VALUE` strings
with a dotted key (`cosim.step=0.002`) and a TOML value (bare words are strings).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from selfmotion.controllers.extended_jacobian import JACOBIAN_A
from selfmotion.controllers.qp import QPSettings
from selfmotion.controllers.registry import SettingError, controllers
from selfmotion.controllers.self_motion import SCALINGS
from selfmotion.cosim.output.results import RESULTS_FILES
from selfmotion.fmu.variables import (
    DEFAULT_INTERNAL_STEP,
    MAX_INTERNAL_STEP,
    MAX_SUBSTEPS,
    MIN_INTERNAL_STEP,
)
from selfmotion.robot.obstacles import DISTANCES
from selfmotion.robot.parameters import MIN_SEGMENT, RUNTIME_PARAMETERS, ArmParameters
from selfmotion.robot.presets import PRESETS

COUPLINGS = ("gauss-seidel", "jacobi")
CONTROLLERS = tuple(controllers())
LAWS = tuple(name for name, c in controllers().items() if not c.external)
"""The package's own control laws (what `selfmotion suite` runs by default)."""
"""Every controller.type (controllers/registry.py)."""
INITIAL = ("min-h", "least-norm")

MAX_CONFIG_BYTES = 16 * 2**20
"""A config file's size at most."""
MAX_STEPS = 1_000_000
"""Communication steps of a run at most: 1000 s at the default 1 ms. The stability check's
nominal run keeps every row in memory (23 to 45 doubles a step for the PUMA, more for longer
arms: up to 0.4 GB here)."""
MAX_RUN_SUBSTEPS = 100_000_000
"""RK4 sub-steps inside the FMU over a run at most (about 0.7 µs each: a minute or so)."""
MAX_STABILITY_POINTS = 2000
"""`stability.points` at most: cosim.stability.MAX_POINTS, the points the check linearises
at (not imported: the config does not need the check's module; tests/test_config.py checks
it)."""
NAME = re.compile(r"[A-Za-z0-9._-]{1,100}")
"""A run's name: a folder name in `compare` and a plot title."""
OBSTACLE_NAME = re.compile(r"[A-Za-z0-9_-]{1,100}")
"""An obstacle's name: in the clearance columns and plot legends."""
PATH_MAX, NAME_MAX = 4095, 255
"""Bytes of a path and of each of its parts at most (Linux)."""


class ConfigError(ValueError):
    """A configuration that cannot run; the message names the key."""


_Invalid = SettingError
"""Raised inside a section's checks: (key relative to the section, message)."""


def _show(value: Any) -> str:
    """`value` for a message: huge integers by their size, long text cut short."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**21:
        sign = "a negative" if value < 0 else "an"
        try:
            return f"{sign} integer of {len(str(abs(value)))} digits"
        except ValueError:  # past sys.get_int_max_str_digits()
            return f"{sign} integer of thousands of digits"
    try:
        text = repr(value)
    except (ValueError, RecursionError):  # an int past sys.get_int_max_str_digits() inside
        return f"a {type(value).__name__}"
    return text if len(text) <= 80 else f"{text[:60]}... ({len(text)} characters)"


def _require(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise _Invalid(key, message)


def _check_path(value: str, key: str) -> None:
    """A path the system can take: not empty, no NUL, within PATH_MAX and NAME_MAX."""
    _require(value != "", key, "must not be empty")
    _require("\0" not in value, key, f"must not contain a NUL character, got {_show(value)}")
    try:
        encoded = os.fsencode(value)
    except UnicodeError:
        raise _Invalid(key, f"cannot be encoded as a file name, got {_show(value)}") from None
    _require(len(encoded) <= PATH_MAX, key,
             f"{len(encoded)} bytes long, more than the maximum {PATH_MAX}")
    longest = max(len(part) for part in encoded.split(b"/"))
    _require(longest <= NAME_MAX, key,
             f"has a part of {longest} bytes, more than the maximum {NAME_MAX}")


@dataclass(frozen=True)
class RobotConfig:
    preset: str = "puma560"
    """The arm (robot/presets.py): puma560, planar-4r, planar-7r."""

    def __post_init__(self) -> None:
        _require(self.preset in PRESETS, "preset",
                 f"unknown robot {self.preset!r}; one of {', '.join(PRESETS)}")


@dataclass(frozen=True)
class FmuConfig:
    path: str | None = None
    """The plant FMU; default build/<the arm's model identifier>.fmu. Built on demand if the
    file does not exist."""

    def __post_init__(self) -> None:
        if self.path is None:
            return
        _check_path(self.path, "path")
        try:
            folder = Path(self.path).is_dir()
        except OSError:  # e.g. a parent without search permission: the run says so
            folder = False
        _require(not folder, "path", f"{self.path!r} is a folder, not an FMU file")


@dataclass(frozen=True)
class ModelConfig:
    """The runtime parameters of an arm model (the plant's, or the controller's own): the
    fields of robot/parameters.py RUNTIME_PARAMETERS; unset ones are the preset's (the
    plant's) or the plant's (the controller's)."""

    tool_length: float | None = None
    gravity: float | None = None
    payload_mass: float | None = None
    rotor_inertia: bool | None = None

    def apply(self, base: ArmParameters) -> ArmParameters:
        model_fields = [f.name for f in dataclasses.fields(ModelConfig)]
        changes = {k: getattr(self, k) for k in model_fields if getattr(self, k) is not None}
        return base.with_(**changes)


@dataclass(frozen=True)
class PlantConfig(ModelConfig):
    internal_step: float = DEFAULT_INTERNAL_STEP
    """Largest RK4 sub-step inside the FMU, s."""
    initial: str = "min-h"
    """How q0 is chosen with the tool point at x_d(0): ``min-h`` minimises h(q) (eq. 20),
    ``least-norm`` minimises ½qᵀq; both keep every link outside every protected zone."""
    q0: tuple[float, ...] | None = None
    """Explicit initial joint angles, one per joint, rad (overrides `initial`)."""

    def __post_init__(self) -> None:
        _require(self.initial in INITIAL, "initial",
                 f"must be one of {', '.join(INITIAL)}, got {self.initial!r}")


@dataclass(frozen=True)
class TrajectoryConfig:
    radius: float = 0.23
    center: tuple[float, float] = (0.72, 0.14)
    duration: float = 2.0


@dataclass(frozen=True)
class ObstacleConfig:
    name: str = "obstacle"
    center: tuple[float, float] = (0.22, 0.12)
    radius: float = 0.05
    safety_distance: float = 0.03
    rho: tuple[float, ...] | None = None
    """ρ1 of h(q), one per link; default the paper's (0.02, 0.07, 0.001) (§IV) for three
    links, and for n links its first, its middle one n − 2 times and its last."""

    def __post_init__(self) -> None:
        _require(OBSTACLE_NAME.fullmatch(self.name) is not None, "name",
                 f"must be 1 to 100 ASCII letters, digits, '-' or '_', got {_show(self.name)}")
        _require(self.name != "virtual", "name", "'virtual' is the virtual obstacle's name")


@dataclass(frozen=True)
class VirtualObstacleConfig:
    """A circle on the half-circle's centre with protected radius R − d_s2 (paper §IV)."""

    enabled: bool = True
    safety_distance: float = 0.03
    rho: tuple[float, ...] | None = None
    """ρ2 of h(q), one per link; default the paper's (0.2, 0.1, 0.01) (§IV), spread over n
    links as ObstacleConfig.rho's."""


@dataclass(frozen=True)
class ControllerConfig:
    type: str = "pseudo-inverse"
    kp: float = 12500.0
    """Task-space stiffness Kp (eq. 7), 1/s²."""
    kv: float | None = None
    """Task-space damping Kv, 1/s; default √Kp."""
    distance: str = "smooth-segment"
    """Distance used in h(q): smooth-segment, segment or line (robot/obstacles.py)."""
    jacobian_a: str = "exact"
    """Extended Jacobian: J_a = ∂(Vᵀ∇h)/∂q by AD (``exact``) or eqs. (16)–(17) (``paper``)."""
    singularity_threshold: float = 0.02
    """Extended Jacobian: below this sine margin the extended task fades out (fallback)."""
    max_self_motion_acceleration: float = 50.0
    """Extended Jacobian: beyond this |nᵀq̈|, rad/s², the self-motion is handed over to the
    descent of h (`null_gain`, `null_damping`) until the law asks for less (a fold of h:
    docs/method.md); the runs that work ask for at most 18."""
    null_gain: float = 400.0
    """Gradient projection (and the extended Jacobian's hand-over): k_h of the null-space
    descent of h, 1/s²."""
    null_damping: float = 40.0
    """Gradient projection: k_d of the self-motion damping, 1/s."""
    null_gain_scaling: str = "curvature"
    """Gradient projection: ``curvature`` divides k_h∇h by the curvature of h along the
    self-motion (at least 1), ``none`` is eq. (10) as printed (controllers/
    gradient_projection.py)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """The controller's own model; unset entries are the plant's."""
    fmu: str | None = None
    """With type = "fmu": the controller FMU (FMI 2.0 Co-Simulation; docs/fmu.md)."""

    def __post_init__(self) -> None:
        _require(self.distance in DISTANCES, "distance",
                 f"must be one of {', '.join(DISTANCES)}, got {self.distance!r}")
        _require(self.jacobian_a in JACOBIAN_A, "jacobian_a",
                 f"must be one of {', '.join(JACOBIAN_A)}, got {self.jacobian_a!r}")
        _require(self.null_gain_scaling in SCALINGS, "null_gain_scaling",
                 f"must be one of {', '.join(SCALINGS)}, got {self.null_gain_scaling!r}")
        _require(self.type in CONTROLLERS, "type",
                 f"unknown controller {self.type!r}; one of {', '.join(CONTROLLERS)}")
        _require(self.type != "fmu" or self.fmu is not None, "fmu",
                 'the controller FMU\'s path is needed with type = "fmu"')
        _require(self.type == "fmu" or self.fmu is None, "fmu",
                 f'is set, but type is {self.type!r}: set type = "fmu" to use the FMU')
        if self.fmu is not None:
            _check_path(self.fmu, "fmu")

    @property
    def damping(self) -> float:
        return math.sqrt(self.kp) if self.kv is None else self.kv


@dataclass(frozen=True)
class CosimConfig:
    step: float = 1e-3
    """Communication step h, s."""
    coupling: str = "gauss-seidel"
    duration: float | None = None
    """Simulated time, s; default: the trajectory's duration."""

    def __post_init__(self) -> None:
        _require(self.coupling in COUPLINGS, "coupling",
                 f"must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")


@dataclass(frozen=True)
class WatchConfig:
    """Limits that stop a run as `diverged`."""

    max_tracking_error_m: float = 0.05
    max_torque_Nm: float = 2000.0
    max_error_energy: float = 100.0
    """V = ½|ė|² + ½ Kp |e|², m²/s²."""


@dataclass(frozen=True)
class ZoneRequirement:
    name: str
    """A protected zone: an obstacle's name or `virtual`."""
    min_clearance_m: float
    """m; negative allows that much intrusion."""


@dataclass(frozen=True)
class RequirementsConfig:
    """What a completed run must meet to pass (exit 0; else exit 5)."""

    enabled: bool = True
    max_tracking_error_m: float = 0.5e-3
    min_clearance_m: float = 0.0
    """Every protected zone; `zones` overrides it per zone."""
    zones: tuple[ZoneRequirement, ...] = ()
    torque_limits: bool = True
    """|τ_i| within the arm's limits (the PUMA 560's 186.4, 89.4, 20.1 N·m)."""
    joint_range: bool = False
    """q within the arm's joint ranges (the paper's task leaves them out)."""
    max_abs_y: float | None = None
    """Extended Jacobian: |y| = |Vᵀ∇h| at most this (off unless set)."""


@dataclass(frozen=True)
class StabilityConfig:
    check: bool = True
    points: int = 9
    """Seed points of the h_max search (docs/stability.md)."""


@dataclass(frozen=True)
class OutputConfig:
    folder: str = "runs/run"
    arm_every_s: float = 0.1
    """Draw the arm every this many seconds in the trajectory plot."""
    plots: bool = True
    results: tuple[str, ...] = ("csv",)
    """The files of the run's rows: "csv" (results.csv), "arrow" (results.arrow), or both."""

    def __post_init__(self) -> None:
        _check_path(self.folder, "folder")
        formats = ", ".join(f'"{name}"' for name in RESULTS_FILES)
        _require(len(self.results) > 0, "results", f"must not be empty: one or more of {formats}")
        for i, name in enumerate(self.results):
            _require(name in RESULTS_FILES, f"results[{i}]",
                     f"must be one of {formats}, got {_show(name)}")
            _require(name not in self.results[:i], f"results[{i}]",
                     f"{_show(name)} is also results[{self.results.index(name)}]; each format "
                     "once")


@dataclass(frozen=True)
class _RunConfig:
    """A run's configuration; `RunConfig` adds each controller's own section."""

    name: str = "run"
    robot: RobotConfig = field(default_factory=RobotConfig)
    fmu: FmuConfig = field(default_factory=FmuConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    obstacles: tuple[ObstacleConfig, ...] = (ObstacleConfig(),)
    virtual_obstacle: VirtualObstacleConfig = field(default_factory=VirtualObstacleConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    cosim: CosimConfig = field(default_factory=CosimConfig)
    watch: WatchConfig = field(default_factory=WatchConfig)
    stability: StabilityConfig = field(default_factory=StabilityConfig)
    requirements: RequirementsConfig = field(default_factory=RequirementsConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def __post_init__(self) -> None:
        _require(NAME.fullmatch(self.name) is not None and self.name not in (".", ".."),
                 "name", "must be 1 to 100 ASCII letters, digits, '-', '_' or '.' (a folder "
                 f"name, not '.' or '..'), got {_show(self.name)}")

    @property
    def duration(self) -> float:
        return self.cosim.duration or self.trajectory.duration

    @property
    def steps(self) -> int:
        """Communication steps of the run (h divides the duration: `parse_config`)."""
        return int(round(self.duration / self.cosim.step))

    @property
    def plant_parameters(self) -> ArmParameters:
        return self.plant.apply(PRESETS[self.robot.preset])

    @property
    def fmu_path(self) -> Path:
        """fmu.path, or build/<model identifier>.fmu."""
        identifier = PRESETS[self.robot.preset].model_identifier
        return Path(self.fmu.path or f"build/{identifier}.fmu")

    @property
    def controller_parameters(self) -> ArmParameters:
        return self.controller.model.apply(self.plant_parameters)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


RunConfig = dataclasses.make_dataclass(
    "RunConfig", [(c.section, c.settings, field(default_factory=c.settings))
                  for c in controllers().values() if c.section],
    bases=(_RunConfig,), frozen=True)
RunConfig.__module__ = __name__  # (pickling: Dask sends configs to its workers)
RunConfig.__doc__ = """A run's configuration: the sections above and, for each controller with
settings of its own (controllers/registry.py), its section, e.g. `qp`."""


# ---------------------------------------------------------------- ranges of numeric keys


@dataclass(frozen=True)
class Bound:
    """The range of a numeric key, of every entry of an array key (None: open that side)."""

    low: float | None
    high: float | None
    unit: str = ""
    above: bool = False
    """`low` itself is out: value > low."""
    fmu_low: bool = False
    """`low` is the FMU's declared minimum (fmu/variables.py)."""
    fmu_high: bool = False

    def check(self, value: float, key: str) -> None:
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and (value <= self.low if self.above else value < self.low):
            if self.low == 0:
                raise ConfigError(f"{key}: must be {'>' if self.above else '>='} 0{unit}, "
                                  f"got {_show(value)}")
            whose = "the FMU's" if self.fmu_low else "the"
            raise ConfigError(f"{key}: {_show(value)}{unit} is less than {whose} minimum "
                              f"{self.low:g}{unit}")
        if self.high is not None and value > self.high:
            whose = "the FMU's" if self.fmu_high else "the"
            raise ConfigError(f"{key}: {_show(value)}{unit} is more than {whose} maximum "
                              f"{self.high:g}{unit}")

    def describe(self) -> tuple[str, str]:
        """(minimum, maximum) for the docs' table."""
        if self.low is None:
            low = "—"
        elif self.low == 0:
            low = "> 0" if self.above else "≥ 0"
        else:
            low = f"{self.low:g}"
        low += " (FMU)" if self.fmu_low and not self.above else ""  # > is stricter
        high = "—" if self.high is None else f"{self.high:g}"
        return low, high + (" (FMU)" if self.fmu_high else "")


FMU_PARAMETERS = {**{p.field: p.name for p in RUNTIME_PARAMETERS},
                  "internal_step": "internal_step"}
"""Config key (plant.KEY) → the FMU's parameter of the same meaning."""


def _fmu_bound(key: str) -> Bound:
    """The range the FMU declares for the parameter of this key (robot/parameters.py)."""
    if key == "internal_step":
        return Bound(MIN_INTERNAL_STEP, MAX_INTERNAL_STEP, "s", fmu_low=True, fmu_high=True)
    (p,) = [p for p in RUNTIME_PARAMETERS if p.field == key]
    return Bound(p.low, p.high, p.unit, fmu_low=True, fmu_high=True)


def _positive(high: float, unit: str = "") -> Bound:
    return Bound(0.0, high, unit, above=True)


def _nonnegative(high: float, unit: str = "") -> Bound:
    return Bound(0.0, high, unit)


LENGTH = 10.0
"""m: lengths and coordinates of the task at most (the arms reach about 1 m)."""
MAX_OBSTACLES = 64
"""[[obstacles]] at most: each adds n clearances (one per link) to every step's generated
code."""
STIFFNESS = 1e9
"""1/s²: gains k of q̈ = −k e at most: the sampled loop is then stable only for h below
about 2/√k = 63 µs. At this bound (and DAMPING's), with the watch at its own bounds, the
check refuses every controller cleanly; far beyond, its arithmetic overflows."""
DAMPING = 1e5
"""1/s: gains of q̈ = −k ė at most: above 2√STIFFNESS = 6.3e4, the critical damping of the
stiffest loop; the loop is then stable only for h below about 2/k = 20 µs."""
QP_ITERATIONS = 100_000
"""OSQP iterations a solve at most: about 20 ms here (0.2 µs each), 40 s over the default
run when every solve takes them all (check_termination = max_iter)."""
WATCH_TORQUE = 1e5
"""N·m: watch.max_torque_Nm at most, 537 times the PUMA 560's largest joint torque. A
diverging loop must be stopped while its linearisation is finite: with 1e6 and the gains
at their bounds the stability check's eigenvalues met infinities."""
BOUNDS: dict[tuple[type, str], Bound] = {
    (ModelConfig, "tool_length"): _fmu_bound("tool_length"),
    (ModelConfig, "gravity"): _fmu_bound("gravity"),
    (ModelConfig, "payload_mass"): _fmu_bound("payload_mass"),
    (PlantConfig, "internal_step"): _fmu_bound("internal_step"),
    (PlantConfig, "q0"): Bound(-100.0, 100.0, "rad"),
    (TrajectoryConfig, "radius"): _positive(LENGTH, "m"),
    (TrajectoryConfig, "center"): Bound(-LENGTH, LENGTH, "m"),
    (TrajectoryConfig, "duration"): Bound(1e-3, 1e6, "s"),
    (ObstacleConfig, "center"): Bound(-LENGTH, LENGTH, "m"),
    (ObstacleConfig, "radius"): _positive(LENGTH, "m"),
    (ObstacleConfig, "safety_distance"): _nonnegative(LENGTH, "m"),
    (ObstacleConfig, "rho"): _nonnegative(1e6),
    (VirtualObstacleConfig, "safety_distance"): _nonnegative(LENGTH, "m"),
    (VirtualObstacleConfig, "rho"): _nonnegative(1e6),
    (ControllerConfig, "kp"): _positive(STIFFNESS, "1/s²"),
    (ControllerConfig, "kv"): _nonnegative(DAMPING, "1/s"),
    (ControllerConfig, "singularity_threshold"): _positive(1.0),
    (ControllerConfig, "max_self_motion_acceleration"): _positive(1e9, "rad/s²"),
    (ControllerConfig, "null_gain"): _nonnegative(STIFFNESS, "1/s²"),
    (ControllerConfig, "null_damping"): _nonnegative(DAMPING, "1/s"),
    (QPSettings, "k0"): _positive(STIFFNESS, "1/s²"),
    (QPSettings, "k1"): _positive(DAMPING, "1/s"),
    (QPSettings, "clearance_margin"): _nonnegative(1.0, "m"),
    (QPSettings, "self_motion_weight"): _nonnegative(1e6),
    (QPSettings, "objective_weight"): _nonnegative(1e6),
    (QPSettings, "objective_gain"): _nonnegative(STIFFNESS, "1/s²"),
    (QPSettings, "objective_damping"): _nonnegative(DAMPING, "1/s"),
    (QPSettings, "self_motion_damping"): _nonnegative(DAMPING, "1/s"),
    (QPSettings, "self_motion_stiffness"): _nonnegative(STIFFNESS, "1/s²"),
    (QPSettings, "slack_linear"): _positive(1e12),
    (QPSettings, "slack_quadratic"): _positive(1e12),
    (QPSettings, "max_joint_rate"): _positive(1e3, "rad/s"),
    (QPSettings, "joint_barrier_gain"): _positive(DAMPING, "1/s"),
    (QPSettings, "eps"): _positive(1.0),
    (QPSettings, "max_iter"): _positive(QP_ITERATIONS),
    (QPSettings, "check_termination"): _positive(QP_ITERATIONS),
    (QPSettings, "torque_limits"): _positive(1e6, "N·m"),
    (CosimConfig, "step"): _positive(1e6, "s"),
    (CosimConfig, "duration"): Bound(1e-6, 1e6, "s"),
    (WatchConfig, "max_tracking_error_m"): _positive(LENGTH, "m"),
    (WatchConfig, "max_torque_Nm"): _positive(WATCH_TORQUE, "N·m"),
    (WatchConfig, "max_error_energy"): _positive(1e12, "m²/s²"),
    (RequirementsConfig, "max_tracking_error_m"): _positive(LENGTH, "m"),
    (RequirementsConfig, "min_clearance_m"): Bound(-LENGTH, LENGTH, "m"),
    (RequirementsConfig, "max_abs_y"): _positive(1e9),
    (ZoneRequirement, "min_clearance_m"): Bound(-LENGTH, LENGTH, "m"),
    (StabilityConfig, "points"): Bound(1, MAX_STABILITY_POINTS),
    (OutputConfig, "arm_every_s"): _positive(1e6, "s"),
}
"""The range of every numeric key (docs/config.md lists them: `bounds_table`)."""


def bound_of(cls: type, name: str) -> Bound | None:
    for base in cls.__mro__:
        if (base, name) in BOUNDS:
            return BOUNDS[base, name]
    return None


def _check_bounds(obj: Any, prefix: str) -> None:
    for f in dataclasses.fields(obj):
        bound, value = bound_of(type(obj), f.name), getattr(obj, f.name)
        if bound is None or value is None:
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        if isinstance(value, tuple):
            for i, v in enumerate(value):
                bound.check(v, f"{key}[{i}]")
        else:
            bound.check(value, key)


def bounds_table() -> str:
    """The Markdown table of docs/config.md's "Bounds" (a test keeps the two the same)."""
    rows = ["| key | minimum | maximum | unit |", "|---|---|---|---|"]
    for section, cls in _sections(RunConfig, ""):
        for f in dataclasses.fields(cls):
            b = bound_of(cls, f.name)
            if b is None:
                continue
            low, high = b.describe()
            key = f"{section}.{f.name}" if section else f.name
            rows.append(f"| `{key}` | {low} | {high} | {b.unit} |")
    return "\n".join(rows)


def _sections(cls: type, prefix: str) -> list[tuple[str, type]]:
    """(dotted key, class) of `cls` and every table below it, in field order."""
    out = [(prefix, cls)]
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        tp = _inner(hints[f.name])
        if typing.get_origin(tp) is tuple and typing.get_args(tp)[1:] == (Ellipsis,):
            tp = typing.get_args(tp)[0]
        if dataclasses.is_dataclass(tp):
            out += _sections(tp, f"{prefix}.{f.name}" if prefix else f.name)
    return out


def _inner(tp: Any) -> Any:
    """`X` of `X | None`."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
    return tp


# ---------------------------------------------------------------- generic parsing


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}s"
        return f"array of {len(args)} numbers"
    if dataclasses.is_dataclass(tp):
        return "table"
    return {float: "number", bool: "boolean", str: "string", int: "integer"}.get(tp, str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _convert(value, _inner(tp), key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {_show(value)}")
        return _build(tp, value, key)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {_show(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {len(value)} values")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args,
                                                                                  strict=True)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {_show(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the doubles
            raise ConfigError(f"{key}: {_show(value)} is too large for a number") from None
        if not math.isfinite(number):
            raise ConfigError(f"{key}: must be finite, got {_show(value)}")
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {_show(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {_show(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {_show(value)}")
        return value
    raise TypeError(f"unsupported config type {tp}")


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    def where(key: str) -> str:
        return f"{prefix}.{key}" if prefix else key

    hints = _hints(cls)
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    for key in data:
        if key not in names:
            raise ConfigError(f"{where(key)}: unknown key (known: {', '.join(names)})")
    for f in fields:
        if f.name not in data and f.default is dataclasses.MISSING \
                and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where(f.name)}: required (expected {_type_name(hints[f.name])})")
    kwargs = {k: _convert(v, hints[k], where(k)) for k, v in data.items()}
    try:
        obj = cls(**kwargs)
    except _Invalid as e:
        raise ConfigError(f"{where(e.key)}: {e}") from None
    _check_bounds(obj, prefix)
    return obj


def _parse_value(text: str, key: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except (ValueError, RecursionError) as e:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"--set {key}: not a value: {_reason(e)}") from None


def _reason(e: BaseException) -> str:
    if isinstance(e, RecursionError):
        return "nested too deeply"
    if "int_max_str_digits" in str(e):
        return "an integer of more than 4300 digits"
    return str(e)


def _default_raw(value: Any) -> Any:
    """A default as it would be written in TOML (tables as dicts, arrays as lists)."""
    if dataclasses.is_dataclass(value):
        return {f.name: _default_raw(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, tuple):
        return [_default_raw(v) for v in value]
    return value


def _table_array(cls: Any, name: str) -> tuple[type, tuple[Any, ...]] | None:
    """(entry class, default entries) if `name` of the table `cls` is an array of tables."""
    fields = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) \
        else {}
    if name not in fields:
        return None
    tp = _inner(_hints(cls)[name])
    args = typing.get_args(tp)
    if typing.get_origin(tp) is not tuple or len(args) != 2 or args[1] is not Ellipsis \
            or not dataclasses.is_dataclass(args[0]):
        return None
    f = fields[name]
    default = f.default if f.default is not dataclasses.MISSING else (
        f.default_factory() if f.default_factory is not dataclasses.MISSING else ())
    return args[0], default


def _table_of(cls: Any, name: str) -> Any:
    """The class of the table `name` in the table `cls` (None if not a table)."""
    if not dataclasses.is_dataclass(cls):
        return None
    hints = _hints(cls)
    tp = _inner(hints[name]) if name in hints else None
    return tp if dataclasses.is_dataclass(tp) else None


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Sets one dotted key of the raw config from `KEY=VALUE`."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {_show(assignment)}: expected KEY=VALUE, e.g. "
                          "cosim.step=0.002")
    parts = key.split(".")
    if any(not p.strip() for p in parts):
        raise ConfigError(f"--set {key}: a part of the dotted key is empty")
    node: Any = data
    cls: Any = RunConfig  # the table class of `node`, as far as known
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) > len(node):
                raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is not an index "
                                  f"of a list of {len(node)} (or {len(node)}, to add one)")
            if int(part) == len(node):  # one past the end: a new entry, defaults unless set
                node.append({})
            node = node[int(part)]
            cls = cls if dataclasses.is_dataclass(cls) else None
        else:
            array = _table_array(cls, part)
            if part not in node and array is not None:
                # The config leaves a list at its default: index into that default.
                node = node.setdefault(part, [_default_raw(e) for e in array[1]])
                cls = array[0]
            else:
                node = node.setdefault(part, {})
                cls = array[0] if array is not None else _table_of(cls, part)
        if not isinstance(node, dict | list):
            raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is not a table")
    if isinstance(node, list):
        raise ConfigError(f"--set {key}: the last part must name a key, not a list index")
    node[parts[-1]] = _parse_value(text.strip(), key)


def _check_arm(cfg: RunConfig) -> None:
    """Every per-joint and per-link array has one entry per joint (link), and each model's
    last link segment is at least MIN_SEGMENT long (its direction must be defined)."""
    arm = cfg.plant_parameters
    n = arm.n
    for key, value in (("plant.q0", cfg.plant.q0), ("qp.torque_limits", cfg.qp.torque_limits),
                       *((f"obstacles[{i}].rho", o.rho) for i, o in enumerate(cfg.obstacles)),
                       ("virtual_obstacle.rho", cfg.virtual_obstacle.rho)):
        if value is not None and len(value) != n:
            raise ConfigError(f"{key}: needs {n} entries, one per joint of {arm.name} "
                              f"(robot.preset), got {len(value)}")
    for where, params in (("plant", arm), ("controller.model", cfg.controller_parameters)):
        last = float(params.segment_lengths()[-1])
        if last < MIN_SEGMENT:
            raise ConfigError(
                f"{where}.tool_length: {params.tool_length!r} m leaves {arm.name}'s last link "
                f"segment {last * 1e3:.3g} mm long; it must be at least {MIN_SEGMENT * 1e3:g} "
                "mm (a shorter one has no direction)")


def _check_reach(cfg: RunConfig) -> None:
    lengths = list(cfg.plant_parameters.segment_lengths())
    reach = sum(lengths)
    inner = max(0.0, 2 * max(lengths) - reach)
    tr = cfg.trajectory
    cx, cy = tr.center
    for k in range(181):
        al = math.pi / 2 + math.pi * k / 180
        r = math.hypot(cx + tr.radius * math.cos(al), cy + tr.radius * math.sin(al))
        if not inner <= r <= reach:
            raise ConfigError(
                f"trajectory: unreachable: the point at alpha = {math.degrees(al):.0f} deg is "
                f"{r:.3f} m from the shoulder, the arm reaches {inner:.3f}..{reach:.3f} m "
                "(trajectory.center, trajectory.radius, plant.tool_length)")


def _check_sizes(cfg: RunConfig, over: str) -> None:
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


def parse_config(data: dict[str, Any]) -> RunConfig:
    data = dict(data)
    if "obstacles" in data and not isinstance(data["obstacles"], list):
        raise ConfigError("obstacles: expected an array of tables ([[obstacles]])")
    if len(data.get("obstacles", ())) > MAX_OBSTACLES:
        raise ConfigError(f"obstacles: {len(data['obstacles'])} obstacles, more than the "
                          f"maximum {MAX_OBSTACLES}")
    cfg = _build(RunConfig, data, "")
    names = [o.name for o in cfg.obstacles]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ConfigError(f"obstacles[{i}].name: {name!r} is also the name of "
                              f"obstacles[{names.index(name)}]; names must be unique")
    zones = [*names, *(["virtual"] if cfg.virtual_obstacle.enabled else [])]
    for i, z in enumerate(cfg.requirements.zones):
        if z.name not in zones:
            raise ConfigError(f"requirements.zones[{i}].name: no protected zone {_show(z.name)} "
                              f"(zones: {', '.join(zones) or 'none'})")
    if cfg.virtual_obstacle.enabled and cfg.virtual_obstacle.safety_distance >= \
            cfg.trajectory.radius:
        raise ConfigError("virtual_obstacle.safety_distance: must be < trajectory.radius")
    over = "cosim.duration" if cfg.cosim.duration is not None else "trajectory.duration"
    if cfg.cosim.step > cfg.duration:
        raise ConfigError(f"cosim.step: {cfg.cosim.step} s is longer than the run "
                          f"({cfg.duration} s, {over})")
    _check_sizes(cfg, over)
    ratio = cfg.duration / cfg.cosim.step
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ConfigError(f"cosim.step: {cfg.cosim.step:g} s does not divide the run's "
                          f"duration {cfg.duration:g} s ({over}; {ratio:.6g} steps); choose a "
                          "step that does, or set cosim.duration")
    _check_arm(cfg)
    _check_reach(cfg)
    return cfg


FILE_RELATIVE = (("fmu", "path"), ("output", "folder"), ("controller", "fmu"))
"""Paths that a config file gives relative to its own folder."""


def config_data(cfg: RunConfig) -> dict[str, Any]:
    """The resolved config as raw TOML data that `parse_config` reads back to `cfg` (None,
    unset, left out)."""
    def clean(value: Any) -> Any:  # noqa: ANN401 - a table's value
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items() if v is not None}
        if isinstance(value, tuple | list):
            return [clean(v) for v in value]
        return value

    return clean(cfg.to_dict())


def _relative_to_file(data: dict[str, Any], folder: Path) -> None:
    """Makes the file's relative paths relative to where the program runs: lexically, as
    most tools do (`examples/../build/x.fmu` is `build/x.fmu`)."""
    for section, key in FILE_RELATIVE:
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str) and table[key] \
                and "\0" not in table[key] and not os.path.isabs(table[key]):
            table[key] = os.path.normpath(folder / table[key])


def _default_name(path: Path) -> str:
    """The run's name when the file gives none: its stem, made a valid name."""
    name = re.sub(r"[^A-Za-z0-9._-]", "_", path.stem)[:100]
    return name if name.strip(".") else "run"


def _read(path: Path) -> bytes:
    """The file's bytes, at most MAX_CONFIG_BYTES; only a regular file (a FIFO would block,
    a device such as /dev/zero never ends)."""
    if path.exists() and not path.is_dir() and not path.is_file():
        raise ConfigError(f"{path}: not a regular file")
    with path.open("rb") as f:
        data = f.read(MAX_CONFIG_BYTES + 1)
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES // 2**20} MiB; not a config "
                          "file")
    return data


def load_config(path: Path | str, overrides: list[str] | None = None) -> RunConfig:
    path = Path(path)
    try:
        text = _read(path).decode("utf-8")
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a config file") from None
    except PermissionError:
        raise ConfigError(f"{path}: permission denied") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); "
                          "TOML files are UTF-8") from None
    except (OSError, ValueError) as e:  # e.g. a name too long, a NUL in the name
        raise ConfigError(f"{path}: cannot be read: {getattr(e, 'strerror', None) or e}") \
            from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    except (ValueError, RecursionError) as e:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{path}: not valid TOML: {_reason(e)}") from None
    _relative_to_file(data, path.parent)
    data.setdefault("name", _default_name(path))
    for assignment in overrides or []:
        apply_override(data, assignment)
    return parse_config(data)
