"""The sections of a run's configuration (docs/config.md): frozen dataclasses whose fields
carry their ranges (controllers/settings.py), and `RunConfig`, which has each controller's
own section besides them (controllers/registry.py).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from selfmotion.controllers.registry import controllers
from selfmotion.controllers.settings import (
    DAMPING,
    STIFFNESS,
    Bound,
    bounded,
    check_path,
    file_path,
    nonnegative,
    one_of,
    positive,
    require,
    show,
)
from selfmotion.cosim.output.results import RESULTS_FILES, SELF
from selfmotion.fmu.variables import DEFAULT_INTERNAL_STEP, MAX_INTERNAL_STEP, MIN_INTERNAL_STEP
from selfmotion.robot.obstacles import DISTANCES
from selfmotion.robot.parameters import RUNTIME_PARAMETERS, ArmParameters
from selfmotion.robot.presets import PRESETS

COUPLINGS = ("gauss-seidel", "jacobi")
"""cosim.coupling: the controller sees the plant's outputs of t_k, or of t_{k−1}."""
CONTROLLERS = tuple(controllers())
"""Every controller.type (controllers/registry.py)."""
LAWS = tuple(name for name, c in controllers().items() if not c.external)
"""The package's own control laws (what `selfmotion suite` runs by default)."""
INITIAL = ("min-h", "least-norm")
MAX_STABILITY_POINTS = 2000
"""`stability.points` at most, and the points the stability check linearises at."""
NAME = re.compile(r"[A-Za-z0-9._-]{1,100}")
"""A run's name: a folder name in `compare` and a plot title."""
OBSTACLE_NAME = re.compile(r"[A-Za-z0-9_-]{1,100}")
"""An obstacle's name: in the clearance columns and plot legends."""
LENGTH = 10.0
"""m: lengths and coordinates of the task at most (the arms reach about 1 m)."""
WATCH_TORQUE = 1e5
"""N·m: watch.max_torque_Nm at most, 537 times the PUMA 560's largest joint torque. A
diverging loop must be stopped while its linearisation is finite: with 1e6 and the gains
at their bounds the stability check's eigenvalues met infinities."""


FMU_PARAMETERS = {**{p.field: p.name for p in RUNTIME_PARAMETERS},
                  "internal_step": "internal_step"}
"""Config key (plant.KEY) → the FMU's parameter of the same meaning."""


def fmu_bounded(key: str) -> Any:  # noqa: ANN401
    """A field (default None: the preset's) in the range the FMU declares for the runtime
    parameter of this key (robot/parameters.py)."""
    (p,) = [p for p in RUNTIME_PARAMETERS if p.field == key]
    return bounded(None, Bound(p.low, p.high, p.unit, fmu_low=True, fmu_high=True))


@dataclass(frozen=True)
class RobotConfig:
    preset: str = "puma560"
    """The arm (robot/presets.py): puma560, planar-4r, planar-7r, puma560-6, panda."""
    self_collision: bool = True
    """Keep the arm's own links apart where they can meet (the preset's self-collision
    pairs: the Panda's; robot/obstacles.py): a constraint of the planner and the QP, a
    term of h, and a clearance the run is judged on. False drops the pairs."""

    def __post_init__(self) -> None:
        require(self.preset in PRESETS, "preset",
                 f"unknown robot {self.preset!r}; one of {', '.join(PRESETS)}")


@dataclass(frozen=True)
class FmuConfig:
    path: str | None = file_path(None)
    """The plant FMU; default build/<the arm's model identifier>.fmu. Built on demand if the
    file does not exist."""

    def __post_init__(self) -> None:
        if self.path is None:
            return
        check_path(self.path, "path")
        try:
            folder = Path(self.path).is_dir()
        except OSError:  # e.g. a parent without search permission: the run says so
            folder = False
        require(not folder, "path", f"{self.path!r} is a folder, not an FMU file")


@dataclass(frozen=True)
class ModelConfig:
    """The runtime parameters of an arm model (the plant's, or the controller's own): the
    fields of robot/parameters.py RUNTIME_PARAMETERS; unset ones are the preset's (the
    plant's) or the plant's (the controller's)."""

    tool_length: float | None = fmu_bounded("tool_length")
    gravity: float | None = fmu_bounded("gravity")
    payload_mass: float | None = fmu_bounded("payload_mass")
    rotor_inertia: bool | None = None

    def apply(self, base: ArmParameters) -> ArmParameters:
        model_fields = [f.name for f in dataclasses.fields(ModelConfig)]
        changes = {k: getattr(self, k) for k in model_fields if getattr(self, k) is not None}
        return base.with_(**changes)


@dataclass(frozen=True)
class PlantConfig(ModelConfig):
    internal_step: float = bounded(DEFAULT_INTERNAL_STEP, Bound(
        MIN_INTERNAL_STEP, MAX_INTERNAL_STEP, "s", fmu_low=True, fmu_high=True))
    """Largest RK4 sub-step inside the FMU, s."""
    initial: str = "min-h"
    """How q0 is chosen with the tool point at x_d(0): ``min-h`` minimises h(q) (eq. 20),
    ``least-norm`` minimises ½qᵀq; both keep every link outside every protected zone."""
    q0: tuple[float, ...] | None = bounded(None, Bound(-100.0, 100.0, "rad"))
    """Explicit initial joint angles, one per joint, rad (overrides `initial`)."""

    def __post_init__(self) -> None:
        one_of(self.initial, INITIAL, "initial")


SPATIAL_NORMAL, SPATIAL_START = (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)
"""A spatial half-circle's default plane: the base x–z plane, started at the top and run
through −x anticlockwise about −y, as the planar PUMA's in its plane."""


@dataclass(frozen=True)
class TrajectoryConfig:
    radius: float = positive(0.23, LENGTH, "m")
    center: tuple[float, ...] = bounded((0.72, 0.14), Bound(-LENGTH, LENGTH, "m"))
    """m: two coordinates (x1, x2) for a planar arm, three (base x, y, z) for a spatial one."""
    duration: float = bounded(2.0, Bound(1e-3, 1e6, "s"))
    normal: tuple[float, float, float] | None = bounded(None, Bound(-LENGTH, LENGTH, ""))
    """A spatial arm's half-circle: its plane's normal (any length); default (0, −1, 0)."""
    start: tuple[float, float, float] | None = bounded(None, Bound(-LENGTH, LENGTH, ""))
    """A spatial arm's half-circle: the direction from its centre to its start (any length,
    not along the normal); default (0, 0, 1), the top."""
    orientation: tuple[float, float, float] | None = bounded(None, Bound(-10.0, 10.0, "rad"))
    """A spatial arm's task holds the last DH frame's orientation at these roll, pitch, yaw
    angles, R_d = Rz(yaw)·Ry(pitch)·Rx(roll) (Robotics Toolbox's rpy2r), rad; unset: the
    task is the tool point alone."""

    def held(self) -> tuple[float, ...]:
        """R_d of `orientation`, row by row (robot/parameters.py `orientation`), or ()."""
        if self.orientation is None:
            return ()
        roll, pitch, yaw = self.orientation
        cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                                  math.sin(pitch), math.cos(yaw), math.sin(yaw))
        return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                -sp, cp * sr, cp * cr)

    @property
    def plane(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(normal, start) of a spatial half-circle, the defaults where unset."""
        return self.normal or SPATIAL_NORMAL, self.start or SPATIAL_START


@dataclass(frozen=True)
class ObstacleConfig:
    name: str = "obstacle"
    center: tuple[float, ...] = bounded((0.22, 0.12), Bound(-LENGTH, LENGTH, "m"))
    """m: two coordinates for a planar arm (a disc), three for a spatial one (a sphere)."""
    radius: float = positive(0.05, LENGTH, "m")
    safety_distance: float = nonnegative(0.03, LENGTH, "m")
    rho: tuple[float, ...] | None = nonnegative(None, 1e6)
    """ρ1 of h(q), one per link segment; default the paper's (0.02, 0.07, 0.001) (§IV) for
    three links, and for s links its first, its middle one s − 2 times and its last."""

    def __post_init__(self) -> None:
        require(OBSTACLE_NAME.fullmatch(self.name) is not None, "name",
                 f"must be 1 to 100 ASCII letters, digits, '-' or '_', got {show(self.name)}")
        require(self.name not in ("virtual", SELF), "name",
                "'virtual' is the virtual obstacle's name, 'self' the arm's own links'")


@dataclass(frozen=True)
class VirtualObstacleConfig:
    """A circle on the half-circle's centre with protected radius R − d_s2 (paper §IV)."""

    enabled: bool = True
    safety_distance: float = nonnegative(0.03, LENGTH, "m")
    rho: tuple[float, ...] | None = nonnegative(None, 1e6)
    """ρ2 of h(q), one per link segment; default the paper's (0.2, 0.1, 0.01) (§IV), spread
    over s links as ObstacleConfig.rho's."""


@dataclass(frozen=True)
class ControllerConfig:
    """What every law shares; each law's own settings are its section (controllers/)."""

    type: str = "pseudo-inverse"
    kp: float = positive(12500.0, STIFFNESS, "1/s²")
    """Task-space stiffness Kp (eq. 7), 1/s²."""
    kv: float | None = nonnegative(None, DAMPING, "1/s")
    """Task-space damping Kv, 1/s; default √Kp."""
    distance: str = "smooth-segment"
    """Distance used in h(q): smooth-segment, segment or line (robot/obstacles.py)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """The controller's own model; unset entries are the plant's."""

    def __post_init__(self) -> None:
        one_of(self.distance, DISTANCES, "distance")
        require(self.type in CONTROLLERS, "type",
                f"unknown controller {self.type!r}; one of {', '.join(CONTROLLERS)}")

    @property
    def damping(self) -> float:
        return math.sqrt(self.kp) if self.kv is None else self.kv


@dataclass(frozen=True)
class CosimConfig:
    step: float = positive(1e-3, 1e6, "s")
    """Communication step h, s."""
    coupling: str = "gauss-seidel"
    duration: float | None = bounded(None, Bound(1e-6, 1e6, "s"))
    """Simulated time, s; default: the trajectory's duration."""

    def __post_init__(self) -> None:
        one_of(self.coupling, COUPLINGS, "coupling")


@dataclass(frozen=True)
class WatchConfig:
    """Limits that stop a run as `diverged`."""

    max_tracking_error_m: float = positive(0.05, LENGTH, "m")
    max_torque_Nm: float = positive(2000.0, WATCH_TORQUE, "N·m")
    max_error_energy: float = positive(100.0, 1e12, "m²/s²")
    """V = ½|ė|² + ½ Kp |e|², m²/s²."""


@dataclass(frozen=True)
class ZoneRequirement:
    name: str
    """A protected zone: an obstacle's name or `virtual`."""
    min_clearance_m: float = bounded(dataclasses.MISSING, Bound(-LENGTH, LENGTH, "m"))
    """m; negative allows that much intrusion."""


@dataclass(frozen=True)
class _RequirementsConfig:
    """What a completed run must meet to pass (exit 0; else exit 5); `RequirementsConfig`
    adds each controller's own requirements."""

    enabled: bool = True
    max_tracking_error_m: float = positive(0.5e-3, LENGTH, "m")
    max_orientation_error_rad: float = positive(1e-3, math.pi, "rad")
    """A held orientation's error angle at most (`trajectory.orientation`; none held: not
    judged)."""
    min_clearance_m: float = bounded(0.0, Bound(-LENGTH, LENGTH, "m"))
    """Every protected zone; `zones` overrides it per zone."""
    zones: tuple[ZoneRequirement, ...] = ()
    torque_limits: bool = True
    """|τ_i| within the arm's limits (the PUMA 560's 186.4, 89.4, 20.1 N·m)."""
    joint_range: bool = False
    """q within the arm's joint ranges (the paper's task leaves them out)."""

    if TYPE_CHECKING:
        def __getattr__(self, key: str) -> Any: ...  # noqa: ANN401 - a controller's


if TYPE_CHECKING:  # the keys the controllers add are Any to a type checker
    RequirementsConfig = _RequirementsConfig
else:
    RequirementsConfig = dataclasses.make_dataclass(
        "RequirementsConfig", [(f.name, f.type, field(default=f.default, metadata=f.metadata))
                               for c in controllers().values() if c.requirements
                               for f in dataclasses.fields(c.requirements)],
        bases=(_RequirementsConfig,), frozen=True)
    RequirementsConfig.__module__ = __name__
    RequirementsConfig.__doc__ = """[requirements]: the keys above and those each controller
    adds (controllers/registry.py `ControllerType.requirements`, e.g. the extended
    Jacobian's `max_abs_y`)."""


@dataclass(frozen=True)
class StabilityConfig:
    check: bool = True
    points: int = bounded(9, Bound(1, MAX_STABILITY_POINTS))
    """Seed points of the h_max search (docs/stability.md)."""


@dataclass(frozen=True)
class OutputConfig:
    folder: str = file_path("runs/run")
    arm_every_s: float = positive(0.1, 1e6, "s")
    """Draw the arm every this many seconds in the trajectory plot."""
    plots: bool = True
    report: bool = True
    """report.html: the run animated, its plots and tables, in one page (docs/report.md)."""
    animation: str | None = None
    """"gif" (or "mp4", with ffmpeg): animation.gif, the arm along the run at 25 frames per
    simulated second, for slides."""
    results: tuple[str, ...] = ("csv",)
    """The files of the run's rows: "csv" (results.csv), "arrow" (results.arrow), or both."""

    def __post_init__(self) -> None:
        check_path(self.folder, "folder")
        require(self.animation in (None, "gif", "mp4"), "animation",
                f'must be "gif" or "mp4", got {show(self.animation)}')
        formats = ", ".join(f'"{name}"' for name in RESULTS_FILES)
        require(len(self.results) > 0, "results", f"must not be empty: one or more of {formats}")
        for i, name in enumerate(self.results):
            require(name in RESULTS_FILES, f"results[{i}]",
                     f"must be one of {formats}, got {show(name)}")
            require(name not in self.results[:i], f"results[{i}]",
                     f"{show(name)} is also results[{self.results.index(name)}]; each format "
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

    if TYPE_CHECKING:
        def __getattr__(self, section: str) -> Any: ...  # noqa: ANN401 - a controller's

    def __post_init__(self) -> None:
        require(NAME.fullmatch(self.name) is not None and self.name not in (".", ".."),
                 "name", "must be 1 to 100 ASCII letters, digits, '-', '_' or '.' (a folder "
                 f"name, not '.' or '..'), got {show(self.name)}")

    @property
    def duration(self) -> float:
        return self.cosim.duration or self.trajectory.duration

    @property
    def steps(self) -> int:
        """Communication steps of the run (h divides the duration: `parse_config`)."""
        return int(round(self.duration / self.cosim.step))

    @property
    def plant_parameters(self) -> ArmParameters:
        """The configured arm: the preset with plant.* and the task's held orientation."""
        arm = self.plant.apply(PRESETS[self.robot.preset])
        if not self.robot.self_collision:
            arm = arm.with_(self_collision=())
        return arm.with_(orientation=self.trajectory.held()) \
            if self.trajectory.orientation is not None and arm.spatial else arm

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


if TYPE_CHECKING:  # the controllers' sections are Any to a type checker
    RunConfig = _RunConfig
else:
    RunConfig = dataclasses.make_dataclass(
        "RunConfig", [(c.section, c.settings, field(default_factory=c.settings))
                      for c in controllers().values() if c.section],
        bases=(_RunConfig,), frozen=True)
    RunConfig.__module__ = __name__  # (pickling: Dask sends configs to its workers)
    RunConfig.__doc__ = """A run's configuration: the sections above and, for each controller
    with settings of its own (controllers/registry.py), its section, e.g. `qp`."""


