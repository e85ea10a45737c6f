"""Run configuration: TOML files, validated before anything runs (docs/config.md).

`load_config(path, overrides)` returns a `RunConfig` or raises `ConfigError`, whose
message names the dotted key and what is wrong with it. Overrides are `KEY=VALUE` strings
with a dotted key (`cosim.step=0.002`) and a TOML value (bare words are strings).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controllers.qp import QPSettings
from robot.obstacles import DISTANCES
from robot.parameters import ArmParameters

COUPLINGS = ("gauss-seidel", "jacobi")
CONTROLLERS = ("pseudo-inverse", "gradient-projection", "extended-jacobian", "qp")
JACOBIAN_A = ("exact", "paper")
INITIAL = ("min-h", "least-norm")


class ConfigError(ValueError):
    """A configuration that cannot run; the message names the key."""


class _Invalid(ValueError):
    """Raised inside a section's checks: (key relative to the section, message)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


def _require(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise _Invalid(key, message)


def _positive(obj: object, *names: str) -> None:
    for name in names:
        _require(getattr(obj, name) > 0, name, f"must be > 0, got {getattr(obj, name)}")


@dataclass(frozen=True)
class FmuConfig:
    path: str = "build/Puma560Planar.fmu"
    """The plant FMU; built on demand if the file does not exist."""


@dataclass(frozen=True)
class ModelConfig:
    """Parameters of an arm model (the plant's, or the controller's own)."""

    tool_length: float | None = None
    gravity: float | None = None
    payload_mass: float | None = None
    rotor_inertia: bool | None = None

    def __post_init__(self) -> None:
        if self.tool_length is not None:
            _require(self.tool_length > 0, "tool_length", "must be > 0 m")
        if self.payload_mass is not None:
            _require(self.payload_mass >= 0, "payload_mass", "must be >= 0 kg")

    def apply(self, base: ArmParameters) -> ArmParameters:
        model_fields = [f.name for f in dataclasses.fields(ModelConfig)]
        changes = {k: getattr(self, k) for k in model_fields if getattr(self, k) is not None}
        return base.with_(**changes)


@dataclass(frozen=True)
class PlantConfig(ModelConfig):
    tool_length: float | None = 0.20
    gravity: float | None = 9.81
    payload_mass: float | None = 0.0
    rotor_inertia: bool | None = True
    internal_step: float = 1e-3
    """Largest RK4 sub-step inside the FMU, s."""
    initial: str = "min-h"
    """How q0 is chosen with the tool point at x_d(0): ``min-h`` minimises h(q) (eq. 20),
    ``least-norm`` minimises ½qᵀq; both keep every link outside every protected zone."""
    q0: tuple[float, float, float] | None = None
    """Explicit initial joint angles, rad (overrides `initial`)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive(self, "internal_step")
        _require(self.initial in INITIAL, "initial",
                 f"must be one of {', '.join(INITIAL)}, got {self.initial!r}")


@dataclass(frozen=True)
class TrajectoryConfig:
    radius: float = 0.23
    center: tuple[float, float] = (0.72, 0.14)
    duration: float = 2.0

    def __post_init__(self) -> None:
        _positive(self, "radius", "duration")


@dataclass(frozen=True)
class ObstacleConfig:
    name: str = "obstacle"
    center: tuple[float, float] = (0.22, 0.12)
    radius: float = 0.05
    safety_distance: float = 0.03
    rho: tuple[float, float, float] = (0.02, 0.07, 0.001)
    """ρ1 of h(q) for the three links (paper §IV)."""

    def __post_init__(self) -> None:
        _require(all(r >= 0 for r in self.rho), "rho", "must be >= 0")
        _require(self.name.replace("_", "").replace("-", "").isalnum(), "name",
                 f"must be letters, digits, '-' or '_', got {self.name!r}")
        _require(self.name != "virtual", "name", "'virtual' is the virtual obstacle's name")
        _positive(self, "radius")
        _require(self.safety_distance >= 0, "safety_distance", "must be >= 0 m")


@dataclass(frozen=True)
class VirtualObstacleConfig:
    """A circle on the half-circle's centre with protected radius R − d_s2 (paper §IV)."""

    enabled: bool = True
    safety_distance: float = 0.03
    rho: tuple[float, float, float] = (0.2, 0.1, 0.01)
    """ρ2 of h(q) for the three links (paper §IV)."""

    def __post_init__(self) -> None:
        _require(all(r >= 0 for r in self.rho), "rho", "must be >= 0")
        _require(self.safety_distance >= 0, "safety_distance", "must be >= 0 m")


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
    null_gain: float = 400.0
    """Gradient projection: k_h of the null-space descent of h, 1/s²."""
    null_damping: float = 40.0
    """Gradient projection: k_d of the self-motion damping, 1/s."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """The controller's own model; unset entries are the plant's."""

    def __post_init__(self) -> None:
        _require(self.distance in DISTANCES, "distance",
                 f"must be one of {', '.join(DISTANCES)}, got {self.distance!r}")
        _require(self.jacobian_a in JACOBIAN_A, "jacobian_a",
                 f"must be one of {', '.join(JACOBIAN_A)}, got {self.jacobian_a!r}")
        _positive(self, "singularity_threshold")
        _require(self.null_gain >= 0, "null_gain", "must be >= 0")
        _require(self.null_damping >= 0, "null_damping", "must be >= 0")
        _require(self.type in CONTROLLERS, "type",
                 f"unknown controller {self.type!r}; one of {', '.join(CONTROLLERS)}")
        _positive(self, "kp")
        if self.kv is not None:
            _require(self.kv >= 0, "kv", "must be >= 0")

    @property
    def damping(self) -> float:
        return math.sqrt(self.kp) if self.kv is None else self.kv


@dataclass(frozen=True)
class QPConfig(QPSettings):
    """The QP controller (controllers/qp.py, where each setting is documented); used when
    controller.type = "qp"."""

    torque_limits: tuple[float, float, float] | None = None
    """|τ| bounds, N·m; default the PUMA 560's 186.4, 89.4, 20.1 (Armstrong et al. 1986)."""

    def __post_init__(self) -> None:
        import qpsolvers

        _require(self.solver == "osqp" or self.solver in qpsolvers.available_solvers, "solver",
                 f"unknown or uninstalled solver {self.solver!r}; installed: osqp (persistent)"
                 f", {', '.join(qpsolvers.available_solvers)} (qpsolvers)")
        _require(self.distance in DISTANCES, "distance",
                 f"must be one of {', '.join(DISTANCES)}, got {self.distance!r}")
        _positive(self, "k0", "k1", "slack_linear", "slack_quadratic", "max_joint_rate",
                  "joint_barrier_gain", "eps", "max_iter", "check_termination")
        for name in ("self_motion_weight", "self_motion_damping", "self_motion_stiffness",
                     "clearance_margin"):
            _require(getattr(self, name) >= 0, name, "must be >= 0")
        if self.torque_limits is not None:
            _require(all(t > 0 for t in self.torque_limits), "torque_limits", "must be > 0")


@dataclass(frozen=True)
class CosimConfig:
    step: float = 1e-3
    """Communication step h, s."""
    coupling: str = "gauss-seidel"
    duration: float | None = None
    """Simulated time, s; default: the trajectory's duration."""

    def __post_init__(self) -> None:
        _positive(self, "step")
        _require(self.coupling in COUPLINGS, "coupling",
                 f"must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")
        if self.duration is not None:
            _positive(self, "duration")


@dataclass(frozen=True)
class WatchConfig:
    """Limits that stop a run as `diverged`."""

    max_tracking_error_m: float = 0.05
    max_torque_Nm: float = 2000.0
    max_error_energy: float = 100.0
    """V = ½|ė|² + ½ Kp |e|², m²/s²."""

    def __post_init__(self) -> None:
        _positive(self, "max_tracking_error_m", "max_torque_Nm", "max_error_energy")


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
    """|τ_i| within the PUMA 560's limits (186.4, 89.4, 20.1 N·m)."""
    joint_range: bool = False
    """q within the PUMA 560's joint ranges (the paper's task leaves them out)."""
    max_abs_y: float | None = None
    """Extended Jacobian: |y| = |Vᵀ∇h| at most this (off unless set)."""

    def __post_init__(self) -> None:
        _positive(self, "max_tracking_error_m")
        if self.max_abs_y is not None:
            _positive(self, "max_abs_y")


@dataclass(frozen=True)
class StabilityConfig:
    check: bool = True
    points: int = 9
    """Linearisation points along the nominal trajectory."""

    def __post_init__(self) -> None:
        _require(self.points >= 1, "points", "must be >= 1")


@dataclass(frozen=True)
class OutputConfig:
    folder: str = "runs/run"
    arm_every_s: float = 0.1
    """Draw the arm every this many seconds in the trajectory plot."""
    plots: bool = True

    def __post_init__(self) -> None:
        _positive(self, "arm_every_s")


@dataclass(frozen=True)
class RunConfig:
    name: str = "run"
    fmu: FmuConfig = field(default_factory=FmuConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    obstacles: tuple[ObstacleConfig, ...] = (ObstacleConfig(),)
    virtual_obstacle: VirtualObstacleConfig = field(default_factory=VirtualObstacleConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    qp: QPConfig = field(default_factory=QPConfig)
    cosim: CosimConfig = field(default_factory=CosimConfig)
    watch: WatchConfig = field(default_factory=WatchConfig)
    stability: StabilityConfig = field(default_factory=StabilityConfig)
    requirements: RequirementsConfig = field(default_factory=RequirementsConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    @property
    def duration(self) -> float:
        return self.cosim.duration or self.trajectory.duration

    @property
    def steps(self) -> int:
        """Communication steps of the run (h divides the duration: `parse_config`)."""
        return int(round(self.duration / self.cosim.step))

    @property
    def plant_parameters(self) -> ArmParameters:
        return self.plant.apply(ArmParameters())

    @property
    def controller_parameters(self) -> ArmParameters:
        return self.controller.model.apply(self.plant_parameters)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------- generic parsing


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}"
        return f"array of {len(args)} numbers"
    if dataclasses.is_dataclass(tp):
        return "table"
    return {float: "number", bool: "boolean", str: "string", int: "integer"}.get(tp, str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        (inner,) = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(value, inner, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {type(value).__name__}")
        return _build(tp, value, key)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {len(value)} values")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args,
                                                                                  strict=True)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: must be finite, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp}")


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in names:
            where = f"{prefix}.{key}" if prefix else key
            raise ConfigError(f"{where}: unknown key (known: {', '.join(names)})")
    kwargs = {k: _convert(v, hints[k], f"{prefix}.{k}" if prefix else k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except _Invalid as e:
        where = f"{prefix}.{e.key}" if prefix else e.key
        raise ConfigError(f"{where}: {e}") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Sets one dotted key of the raw config from `KEY=VALUE`."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {assignment!r}: expected KEY=VALUE, e.g. cosim.step=0.002")
    node: Any = data
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) > len(node):
                raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is not an index "
                                  f"of a list of {len(node)} (or {len(node)}, to add one)")
            if int(part) == len(node):  # one past the end: a new entry, defaults unless set
                node.append({})
            node = node[int(part)]
        elif part not in node and parts[i + 1].isdigit() and node is data \
                and isinstance(getattr(RunConfig(), part, None), tuple):
            # The config leaves a list at its default: index into that default.
            node = node.setdefault(part, [{} for _ in getattr(RunConfig(), part)])
        else:
            node = node.setdefault(part, {})
        if not isinstance(node, dict | list):
            raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is not a table")
    if isinstance(node, list):
        raise ConfigError(f"--set {key}: the last part must name a key, not a list index")
    node[parts[-1]] = _parse_value(text.strip())


def _check_reach(cfg: RunConfig) -> None:
    P = cfg.plant_parameters
    lengths = [P.a[1], math.hypot(P.a[2], P.d[3]), P.tool_length]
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
                f"{r:.3f} m from the shoulder, the arm reaches {inner:.3f}..{reach:.3f} m")


def parse_config(data: dict[str, Any]) -> RunConfig:
    data = dict(data)
    if "obstacles" in data and not isinstance(data["obstacles"], list):
        raise ConfigError("obstacles: expected an array of tables ([[obstacles]])")
    cfg = _build(RunConfig, data, "")
    names = [o.name for o in cfg.obstacles]
    if len(set(names)) != len(names):
        raise ConfigError(f"obstacles: names must be unique, got {names}")
    zones = [*names, *(["virtual"] if cfg.virtual_obstacle.enabled else [])]
    for i, z in enumerate(cfg.requirements.zones):
        if z.name not in zones:
            raise ConfigError(f"requirements.zones[{i}].name: no protected zone {z.name!r} "
                              f"(zones: {', '.join(zones) or 'none'})")
    if cfg.virtual_obstacle.enabled and cfg.virtual_obstacle.safety_distance >= \
            cfg.trajectory.radius:
        raise ConfigError("virtual_obstacle.safety_distance: must be < trajectory.radius")
    if cfg.cosim.step > cfg.duration:
        raise ConfigError(f"cosim.step: {cfg.cosim.step} s is longer than the run "
                          f"({cfg.duration} s)")
    ratio = cfg.duration / cfg.cosim.step
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ConfigError(f"cosim.step: {cfg.cosim.step:g} s does not divide the run's "
                          f"duration {cfg.duration:g} s ({ratio:.6g} steps); choose a step "
                          "that does, or set cosim.duration")
    _check_reach(cfg)
    return cfg


def load_config(path: Path | str, overrides: list[str] | None = None) -> RunConfig:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    data.setdefault("name", path.stem)
    for assignment in overrides or []:
        apply_override(data, assignment)
    return parse_config(data)
