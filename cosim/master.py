"""The co-simulation master: the plant FMU and a controller stepped over a fixed h.

Couplings (docs/stability.md): ``gauss-seidel`` (the controller sees the plant's outputs of
t_k) and ``jacobi`` (those of t_{k−1}). Results go to disk as the run goes; whatever ends
the run (completion, divergence, an error, Ctrl-C), summary.json says what happened.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
import traceback
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from selfmotion.controllers.base import Controller
from selfmotion.controllers.compiled import Evaluator
from selfmotion.controllers.extended_jacobian import ExtendedJacobian
from selfmotion.controllers.gradient_projection import GradientProjection
from selfmotion.controllers.pseudo_inverse import PseudoInverse
from selfmotion.controllers.qp import QPController
from selfmotion.controllers.self_motion import PlannedSelfMotion
from selfmotion.cosim.components import (
    ControllerComponent,
    FMUError,
    FMUFiles,
    PlantFMU,
    PlantLinearisation,
    inputs,
    states,
)
from selfmotion.cosim.config import FMU_PARAMETERS, ConfigError, RunConfig
from selfmotion.cosim.csv_sink import CsvSink, WriteError
from selfmotion.cosim.lifetime import Interrupted, reason_of
from selfmotion.cosim.progress import Progress
from selfmotion.cosim.recorder import MemorySink, Recorder, row_function
from selfmotion.cosim.requirements import verdict
from selfmotion.cosim.results import sha256, write_summary
from selfmotion.cosim.run_folder import RunFolder
from selfmotion.cosim.stability import (
    MAX_POINTS,
    Linearisation,
    StabilityReport,
    analyse,
    controller_gains,
)
from selfmotion.cosim.trajectory import HalfCircle
from selfmotion.fmu import BuildError, build_fmu
from selfmotion.robot import RUNTIME_PARAMETERS, ArmModel, preset
from selfmotion.robot.feasibility import (
    Problem,
    configuration_problems,
    path_problems,
    reachable_within_limits,
)
from selfmotion.robot.initial import constrained_minimum
from selfmotion.robot.obstacles import ProtectedCircle, anti_collision, objective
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
REFERENCE_HALVINGS = 4
"""When the nominal diverges, h_max is sought from nominals at h/2 … h/2⁴."""
EXIT_STATUS = {"completed": 0, "aborted": 1, "error": 1, "invalid": 2, "infeasible": 2,
               "refused": 3, "diverged": 4}
EXIT_FAILED = 5
"""A completed run that fails its requirements."""


@dataclass
class Setup:
    """Everything a run needs, built once from the config."""

    cfg: RunConfig
    model: ArmModel
    """The configured arm's model (the plant's parameters): the start, the task's checks and
    the results' task velocity; the simulation itself is the FMU's."""
    trajectory: HalfCircle
    circles: list[ProtectedCircle]
    controller: Controller
    q0: np.ndarray
    recorder: Evaluator
    """The compiled results row of recorder.row_function."""
    fmu_files: FMUFiles
    """The FMU extracted once, with its model description."""

    @property
    def fmu_path(self) -> Path:
        return self.fmu_files.path

    @property
    def fmu_parameters(self) -> dict[str, float | bool]:
        """The FMU's parameters by name (their config keys: FMU_PARAMETER_KEYS)."""
        P = self.model.params
        return {**{p.name: getattr(P, p.field) for p in RUNTIME_PARAMETERS},
                "internal_step": self.cfg.plant.internal_step}


FMU_PARAMETER_KEYS = {name: f"plant.{key}" for key, name in FMU_PARAMETERS.items()}
"""The FMU's parameter → the config key it comes from."""


def link_weights(rho: tuple[float, ...] | None, paper: tuple[float, float, float],
                 n: int) -> tuple[float, ...]:
    """ρ of the n links: as configured, or the paper's three spread over n links (its
    first, its middle one n − 2 times, its last)."""
    if rho is not None:
        return rho
    return (paper[0], *([paper[1]] * (n - 2)), paper[2])


OBSTACLE_RHO, VIRTUAL_RHO = (0.02, 0.07, 0.001), (0.2, 0.1, 0.01)
"""The paper's ρ1 and ρ2 (§IV) for the upper arm, forearm and hand."""


def protected_circles(cfg: RunConfig) -> list[ProtectedCircle]:
    """The real obstacles (r_b + d_s) and the virtual one (R − d_s2), in config order."""
    n = cfg.plant_parameters.n
    circles = [ProtectedCircle(o.name, o.center, o.radius + o.safety_distance,
                               link_weights(o.rho, OBSTACLE_RHO, n)) for o in cfg.obstacles]
    v = cfg.virtual_obstacle
    if v.enabled:
        circles.append(ProtectedCircle("virtual", cfg.trajectory.center,
                                       cfg.trajectory.radius - v.safety_distance,
                                       link_weights(v.rho, VIRTUAL_RHO, n)))
    return circles


def make_controller(cfg: RunConfig, trajectory: HalfCircle, circles: list[ProtectedCircle],
                    q0: np.ndarray | None = None, grid: SelfMotionGrid | None = None
                    ) -> Controller:
    """The configured law; q0 (rad), the run's start, is where the QP's plan begins, on
    `grid` if given (the controller's model and the QP's joint ranges)."""
    c = cfg.controller
    model = ArmModel(cfg.controller_parameters)
    if c.type == "pseudo-inverse":
        return PseudoInverse(model, trajectory, c.kp, c.damping)
    if c.type == "gradient-projection":
        return GradientProjection(model, trajectory, c.kp, c.damping, circles, c.distance,
                                  c.null_gain, c.null_damping, c.null_gain_scaling)
    if c.type == "qp":
        return QPController(model, trajectory, c.kp, c.damping, circles, cfg.qp,
                            cfg.qp.torque_limits, c.distance, planned_self_motion(
                                cfg, model, trajectory, circles, q0, grid))
    if c.type == "extended-jacobian":
        return ExtendedJacobian(model, trajectory, c.kp, c.damping, circles, c.distance,
                                c.jacobian_a, c.singularity_threshold,
                                c.max_self_motion_acceleration, c.null_gain, c.null_damping)
    raise ValueError(f"unknown controller {c.type!r}")


PLAN_MARGINS = (10e-3, 5e-3, 2e-3)
"""m: a planned self-motion keeps every link the first of these that it can outside every
zone (the QP's barriers hold the rest: the smoothed plan may cut a corner)."""


def self_motion_grid(cfg: RunConfig, model: ArmModel, trajectory: HalfCircle,
                     circles: list[ProtectedCircle], joint_limits: bool) -> SelfMotionGrid:
    """The run's self-motion grid, within the model's joint ranges if `joint_limits`."""
    limits = model.params.free_joint_limits if joint_limits else None
    return SelfMotionGrid.sample(model, trajectory, circles, cfg.duration, limits,
                                 samples=GRID_PATH_SAMPLES, angles=GRID_ANGLES)


def planned_self_motion(cfg: RunConfig, model: ArmModel, trajectory: HalfCircle,
                        circles: list[ProtectedCircle], q0: np.ndarray | None,
                        grid: SelfMotionGrid | None = None) -> PlannedSelfMotion | None:
    """The QP's plan (`qp.plan`): the continuous self-motion over the whole run that keeps
    a margin (PLAN_MARGINS) from every zone at the least Σ h (robot/self_motion.py `plan`),
    from q0's cell, on `grid` (else the model's own, within the joint ranges if the QP
    keeps them); None when there is none, it is not asked for, or the arm has more than
    three joints (the grid is for one redundant degree of freedom): the QP then descends
    h."""
    if not plans(cfg) or model.n != 3:
        return None
    grid = grid or self_motion_grid(cfg, model, trajectory, circles,
                                    cfg.qp.joint_position_limits)
    h = ca.Function("h", [model.q], [objective(model, circles, cfg.controller.distance)])
    cells = np.nan_to_num(grid.q.reshape(-1, model.n))
    cost = h.map(len(cells))(cells.T).full().reshape(grid.clearance.shape)
    start = None if q0 is None else grid.cell(q0, Chain.of(model))
    for margin in PLAN_MARGINS:
        path = plan(grid, cost, margin, start)
        if path is not None:
            return PlannedSelfMotion.smoothed(grid.times, path)
    return None


def plans(cfg: RunConfig) -> bool:
    """Whether the run's controller is a QP that plans its self-motion."""
    return cfg.controller.type == "qp" and cfg.qp.null_space_objective and cfg.qp.plan


def initial_configuration(cfg: RunConfig, model: ArmModel, trajectory: HalfCircle,
                          circles: list[ProtectedCircle], grid: SelfMotionGrid | None = None
                          ) -> np.ndarray:
    """plant.q0 if given; else argmin h(q) (or ½qᵀq) with x(q) = x_d(0), every link at
    least START_CLEARANCE outside every zone, q at least START_JOINT_MARGIN inside the
    joint ranges when the run keeps them (`joint_limits_on`), and, where the self-motion
    grid finds one, on a self-motion that stays collision-free to the end of the path
    (robot/self_motion.py `completable`): a start cut off from the end dooms every law.
    IPOPT starts from robot.initial's guesses, then from such configurations. `grid` is the
    run's self-motion grid (`self_motion_grid`, within the ranges if the run keeps them);
    arms of more than three joints have none, and only the guesses are tried."""
    if cfg.plant.q0 is not None:
        return np.array(cfg.plant.q0)
    x0 = trajectory(0.0)[0]
    grown = [dataclasses.replace(c, radius=c.radius + START_CLEARANCE) for c in circles]
    limits = model.params.free_joint_limits if joint_limits_on(cfg) else None
    rows = [anti_collision(model, c, "segment") for c in grown]
    if limits is not None:
        inner = limits + np.array([START_JOINT_MARGIN, -START_JOINT_MARGIN])
        rows += [ca.DM(inner[:, 0]) - model.q, model.q - ca.DM(inner[:, 1])]
    h = objective(model, circles, cfg.controller.distance) \
        if cfg.plant.initial == "min-h" else None
    g = ca.vertcat(*rows) if rows else None
    attempts: list[dict] = [{}]
    accept = None
    if model.n == 3:
        grid = grid or self_motion_grid(cfg, model, trajectory, circles, limits is not None)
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
        f"x_d(0) = [{x0[0]:.4g}, {x0[1]:.4g}] m keeps every link {START_CLEARANCE * 1e3:g} "
        f"mm outside every protected zone ({', '.join(c.name for c in circles)}): {error}"
    ) from None


def _spread(q: np.ndarray) -> np.ndarray:
    """START_GUESSES of the configurations q (m×n), evenly spread over them."""
    return q[np.linspace(0, len(q) - 1, min(len(q), START_GUESSES)).astype(int)]


class InfeasibleTask(ValueError):
    """The task cannot be done as configured; `problems` say why (robot/feasibility.py)."""

    def __init__(self, problems: list[Problem]) -> None:
        super().__init__("infeasible task: " + "; ".join(p.message for p in problems))
        self.problems = problems


def joint_limits_on(cfg: RunConfig) -> bool:
    """Whether the run must keep q within the PUMA's ranges (a requirement or the QP's)."""
    return cfg.requirements.joint_range or (cfg.controller.type == "qp"
                                            and cfg.qp.joint_position_limits)


def feasibility(cfg: RunConfig, model: ArmModel, trajectory: HalfCircle,
                circles: list[ProtectedCircle], q0: np.ndarray | None) -> list[Problem]:
    """What makes the task impossible before it runs: a zone over the tool's path or the
    shoulder, a start off the path or inside a zone, joints outside their ranges."""
    limits = model.params.free_joint_limits if joint_limits_on(cfg) else None
    problems = path_problems(model, trajectory, circles, cfg.duration)
    if q0 is not None:
        problems += configuration_problems(model, q0, circles, limits, trajectory(0.0)[0],
                                           "plant.q0" if cfg.plant.q0 else "q0")
    if limits is not None:
        problems += reachable_within_limits(model, trajectory, cfg.duration, limits)
    return problems


def ensure_fmu(cfg: RunConfig, log) -> Path:  # noqa: ANN001
    """The plant FMU at fmu.path (default build/<model identifier>.fmu), built there from
    the sources of the configured arm if it is missing: the one place that builds it."""
    path = cfg.fmu_path
    if not path.exists():
        log(f"building the plant FMU of {cfg.robot.preset} at {path}")
        try:
            build_fmu(path, preset(cfg.robot.preset))
        except (OSError, BuildError) as e:
            raise ConfigError(f"fmu.path = {str(path)!r}: no FMU there, and it cannot be "
                              f"built there: {e}") from None
    return path


def prepare(cfg: RunConfig, log=print, force: bool = False) -> Setup:  # noqa: ANN001
    """Everything a run needs. Raises InfeasibleTask when the task cannot be done (unless
    `force`: then a warning; with no start configuration, always), ConfigError when the FMU
    cannot be used as configured."""
    fmu_path = ensure_fmu(cfg, log)
    plant_model = ArmModel(cfg.plant_parameters)
    trajectory = HalfCircle(cfg.trajectory.radius, cfg.trajectory.center,
                            cfg.trajectory.duration)
    circles = protected_circles(cfg)
    # One self-motion grid for the start and the QP's plan, where both want the same one.
    shared = plant_model.n == 3 and cfg.plant.q0 is None and plans(cfg) \
        and cfg.controller_parameters == cfg.plant_parameters \
        and joint_limits_on(cfg) == cfg.qp.joint_position_limits
    grid = self_motion_grid(cfg, plant_model, trajectory, circles, joint_limits_on(cfg)) \
        if shared else None
    try:
        q0 = initial_configuration(cfg, plant_model, trajectory, circles, grid)
    except ValueError as e:
        problems = feasibility(cfg, plant_model, trajectory, circles, None)
        raise InfeasibleTask(problems or [Problem("no-start", str(e))]) from None
    problems = feasibility(cfg, plant_model, trajectory, circles, q0)
    if problems:
        if not force:
            raise InfeasibleTask(problems)
        log(f"warning: {InfeasibleTask(problems)} (forced)")
    controller = make_controller(cfg, trajectory, circles, q0, grid)
    recorder = row_function(plant_model, trajectory, circles, cfg.controller.kp, cfg.watch,
                            len(controller.diagnostic_names))
    setup = Setup(cfg, plant_model, trajectory, circles, controller, q0, recorder,
                  FMUFiles(fmu_path, "fmu.path", plant_model.n))
    setup.fmu_files.check_parameters(setup.fmu_parameters, FMU_PARAMETER_KEYS)
    return setup


@dataclass
class LoopOutcome:
    status: str
    """completed, diverged or aborted."""
    reason: str | None
    steps: int
    """Communication steps taken."""
    events: list[str]
    controller_time: np.ndarray
    """s per step of the controller's call (NaN where not reached)."""


def loop(setup: Setup, recorder: Recorder, coupling: str, progress: bool | None,
         log) -> LoopOutcome:  # noqa: ANN001
    """The co-simulation loop. Per step: the controller's compiled law, the recorder's
    compiled row, three FMI calls; no allocation and no Python arithmetic on arrays.

    Gauss-Seidel: τ_k = law(t_k, y_k). Jacobi: τ_k = law(t_{k−1}, y_{k−1}), the sample one
    step old with its own time (k = 0 uses y_0)."""
    cfg = setup.cfg
    h, jacobi = cfg.cosim.step, coupling == "jacobi"
    steps = cfg.steps
    law = setup.controller
    controller = ControllerComponent(law, setup.model.n)
    fallback_index = law.diagnostic_names.index("fallback") \
        if "fallback" in law.diagnostic_names else -1
    in_fallback = False
    events: list[str] = []
    controller_time = np.full(steps + 1, np.nan)
    status, reason, taken = "aborted", None, 0
    bar = Progress(steps, f"{cfg.name}", progress)
    plant = PlantFMU(setup.fmu_files, setup.fmu_parameters, setup.q0)
    clock = time.perf_counter
    now = np.zeros(1)  # the recorder's time: that of the row, whatever the coupling
    try:
        y = plant.outputs()  # the same array every step
        recorder.bind(now, y, controller.torque, controller.diagnostics)
        controller.set_inputs(y, 0.0)
        diagnostics = controller.diagnostics
        for k in range(steps + 1):
            t = k * h
            now[0] = t
            if not jacobi:
                controller.set_inputs(y, t)
            start = clock()
            tau = controller.outputs()
            controller_time[k] = clock() - start
            if jacobi:  # the sample for the next step
                controller.set_inputs(y, t)
            if fallback_index >= 0 and (diagnostics[fallback_index] > 0) != in_fallback:
                in_fallback = not in_fallback
                events.append(_fallback_event(t, in_fallback, law, diagnostics, log))
            code = recorder.record()
            if code:
                status, reason = "diverged", recorder.reason(code)
                break
            if k == steps:
                status = "completed"
                break
            plant.set_inputs(tau)
            plant.step(t, h)
            plant.outputs()
            taken = k + 1
            if not taken & 255:
                bar.update(taken)
    except KeyboardInterrupt as e:
        reason = reason_of(e)
    except FMUError as e:
        status, reason = "diverged", str(e)
    except WriteError as e:
        status, reason = "aborted", str(e)
    finally:
        bar.close()
        try:
            recorder.close()
        except WriteError as e:  # the last rows could not be written
            status, reason = "aborted", str(e)
        finally:
            plant.close()
    return LoopOutcome(status, reason, taken, events, controller_time)


def recorder_of(setup: Setup, sink) -> Recorder:  # noqa: ANN001
    law = setup.controller
    return Recorder(setup.recorder, [c.name for c in setup.circles], setup.model.link_names,
                    law.diagnostic_names, setup.model.params.free_torque_limits,
                    setup.cfg.watch, sink)


def nominal_run(setup: Setup, coupling: str) -> tuple[dict[str, Any], np.ndarray, list[str]]:
    """The loop as configured, written nowhere: (outcome, rows, header of the rows)."""
    memory = MemorySink()
    recorder = recorder_of(setup, lambda header: memory)
    outcome = loop(setup, recorder, coupling, False, lambda m: None)
    if outcome.status == "aborted":  # Ctrl-C or SIGTERM during the check
        raise Interrupted(outcome.reason)
    rows = memory.rows(len(recorder.header))
    nominal = {"status": outcome.status, "reason": outcome.reason, "steps": outcome.steps,
               "time_s": outcome.steps * setup.cfg.cosim.step}
    return nominal, rows, recorder.header


def linearise(setup: Setup, rows: np.ndarray, header: list[str], steps: int) -> Linearisation:
    """Plant (FMU) and controller linearised at (at most MAX_POINTS) steps of a nominal run;
    the last row is left out when the nominal completed (no step follows it)."""
    count = min(len(rows), steps)
    index = np.unique(np.linspace(0, count - 1, min(count, MAX_POINTS)).astype(int))
    col = {name: i for i, name in enumerate(header)}
    t = rows[index, col["time"]]
    n = setup.model.n
    X = rows[index][:, [col[name] for name in states(n)]]
    U = rows[index][:, [col[name] for name in inputs(n)]]
    if not np.all(np.isfinite(X)) or not np.all(np.isfinite(U)):
        keep = np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(U), axis=1)
        index, t, X, U = index[keep], t[keep], X[keep], U[keep]
    plant = PlantLinearisation(setup.fmu_files, setup.fmu_parameters)
    try:
        A, B = plant(X, U)
    finally:
        plant.close()
    K = controller_gains(setup.controller.torques, t, X)
    jac = setup.model.jacobian.map(len(t))
    J = np.transpose(np.reshape(jac(X[:, :n].T, setup.model.p0).full().T,
                                (len(t), n, 2)), (0, 2, 1))
    finite = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2)) \
        & np.all(np.isfinite(K), axis=(1, 2))  # far into a divergence, derivatives overflow
    return Linearisation(index[finite], t[finite], X[finite], A[finite], B[finite], K[finite],
                         J[finite])


def stability_check(setup: Setup, coupling: str | None = None) -> StabilityReport:
    """The check of docs/stability.md for the configured coupling (or another)."""
    return checked_loop(setup, coupling)[0]


def checked_loop(setup: Setup, coupling: str | None = None
                 ) -> tuple[StabilityReport, Linearisation]:
    """The check's report and the linearisation that h_max comes from."""
    cfg = setup.cfg
    coupling = coupling or cfg.cosim.coupling
    nominal, rows, header = nominal_run(setup, coupling)
    lin = linearise(setup, rows, header, cfg.steps)
    reference = None
    if nominal["status"] != "completed":  # h_max from a smaller step whose nominal completes
        for halvings in range(1, REFERENCE_HALVINGS + 1):
            step = cfg.cosim.step / 2**halvings
            smaller = dataclasses.replace(setup, cfg=dataclasses.replace(
                cfg, cosim=dataclasses.replace(cfg.cosim, step=step)))
            ref_nominal, ref_rows, _ = nominal_run(smaller, coupling)
            if ref_nominal["status"] == "completed":
                reference = linearise(smaller, ref_rows, header, smaller.cfg.steps)
                break
    report = analyse(lin, nominal, cfg.steps, cfg.cosim.step, coupling,
                     setup.controller.controls_self_motion, cfg.controller.kp,
                     cfg.controller.damping, cfg.stability.points, reference)
    return report, lin if reference is None else reference


def stable_null_gains(h: float, damping: float) -> tuple[float, float]:
    """(largest k_d, largest k_h at that k_d) that keep s̈ = −k_h s − k_d ṡ, sampled at h
    (s) with zero-order hold and the state of the same instant (Gauss-Seidel), stable:
    the closed loop's z² − (2 − k_d h − k_h h²/2) z + 1 − k_d h + k_h h²/2 has its roots in
    the unit circle iff k_d h < 2 and k_h h < 2 k_d (Jury)."""
    return 2 / h, 2 * damping / h


def null_gain_hint(cfg: RunConfig) -> str:
    """For gradient projection whose null-space gains leave the sampled self-motion
    unstable (`stable_null_gains`), which gains would not; else ""."""
    c, h = cfg.controller, cfg.cosim.step
    if c.type != "gradient-projection":
        return ""
    max_damping, max_gain = stable_null_gains(h, c.null_damping)
    if c.null_damping < max_damping and c.null_gain < max_gain:
        return ""
    if c.null_damping >= max_damping:
        return (f"; controller.null_damping = {c.null_damping:g} 1/s needs h < "
                f"{2 / c.null_damping:.3g} s: below {max_damping:.4g} 1/s it would be stable")
    scaling = "" if c.null_gain_scaling == "curvature" else \
        " (with controller.null_gain_scaling = \"curvature\": eq. (10) as printed also " \
        "multiplies it by the curvature of h)"
    return (f"; controller.null_gain = {c.null_gain:g} 1/s² at h = {h:g} s: below "
            f"{max_gain:.4g} 1/s² (2·null_damping/h) the self-motion would be stable{scaling}")


def identity(cfg: RunConfig, fmu_sha256: str) -> str:
    """What a run's results depend on, as one hash: the resolved config and the FMU."""
    text = json.dumps({"config": cfg.to_dict(), "fmu_sha256": fmu_sha256}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def run(cfg: RunConfig, out: Path, force: bool = False, progress: bool | None = None,
        log=print, kind: str = "run") -> dict[str, Any]:  # noqa: ANN001
    """Runs one configuration into the folder `out`; returns the summary.

    `out` is locked while the run lasts and cleared of an earlier run's files first
    (cosim/run_folder.py; `kind` is "point" or "variant" for a sweep's or a comparison's).
    summary.json is written whatever ends the run: completion, a refusal, a bad FMU or
    parameter (``invalid``), Ctrl-C or SIGTERM (``aborted``), a failed write of results.csv
    (``aborted``), an unexpected exception (``error``, with its traceback). Raises
    ConfigError only when `out` itself cannot be used.
    """
    with RunFolder(out, "output folder", kind):
        started = time.perf_counter()
        summary: dict[str, Any] = {
            "status": "aborted", "reason": None, "controller": cfg.controller.type,
            "steps": 0, "sim_time_s": 0.0, "wall_time_s": 0.0,
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "warnings": [], "config": cfg.to_dict(),
        }
        setup = _checked_run(cfg, out, force, progress, log, summary)
        summary["wall_time_s"] = time.perf_counter() - started
        summary["verdict"] = verdict(cfg, summary)
        write_summary(out / "summary.json", summary)
        if setup is not None and cfg.output.plots and summary["steps"] > 0:
            try:
                from selfmotion.cosim.plots import plot_run

                plot_run(out, scene(setup))
            except (Exception, KeyboardInterrupt) as e:  # noqa: BLE001 - the run stands
                summary["warnings"].append(f"plots not drawn: {type(e).__name__}: {e}")
                write_summary(out / "summary.json", summary)
        return summary


def scene(setup: Setup) -> Any:  # noqa: ANN401 - cosim.plots imports matplotlib
    """What the run's figures draw besides its results (cosim/plots.py `Scene`)."""
    from selfmotion.cosim.plots import Obstacle, Scene

    cfg, model = setup.cfg, setup.model
    return Scene(cfg.name, cfg.controller.type,
                 [Obstacle(o.name, o.center, o.radius, o.radius + o.safety_distance)
                  for o in cfg.obstacles], setup.circles, model.link_names,
                 lambda q: model.joint_points(q, model.p0).full(),
                 max(1, int(round(cfg.output.arm_every_s / cfg.cosim.step))))


def _checked_run(cfg: RunConfig, out: Path, force: bool, progress: bool | None, log,  # noqa: ANN001
                 summary: dict[str, Any]) -> Setup | None:
    """Set-up, stability check and run, updating `summary` whatever ends them; the set-up
    if the loop ran."""
    stage = "set-up"
    recorder = None
    try:
        setup = prepare(cfg, log, force)
        fmu_sha256 = sha256(setup.fmu_path)
        summary.update(q0=setup.q0.tolist(), identity=identity(cfg, fmu_sha256),
                       fmu={"path": str(setup.fmu_path.resolve()), "sha256": fmu_sha256})
        # The writer starts now, and is ready by the end of the check.
        recorder = recorder_of(setup, lambda header: CsvSink(out / "results.csv", header))
        if cfg.stability.check:
            stage = "the stability check"
            check_started = time.perf_counter()
            report = stability_check(setup)
            summary["stability"] = {**report.to_dict(),
                                    "wall_time_s": time.perf_counter() - check_started}
            summary["warnings"] += report.warnings
            if not report.stable:
                message = f"unstable: {report.reason}{null_gain_hint(cfg)}"
                if not force:
                    summary.update(status="refused",
                                   reason=message + "; --force runs it anyway")
                    return None
                summary["warnings"].append(message + " (forced)")
        stage = "the run"
        summary.update(_simulate(setup, recorder, progress, log))
        return setup
    except InfeasibleTask as e:
        summary.update(status="infeasible", reason=str(e),
                       problems=[asdict(p) for p in e.problems])
    except ConfigError as e:
        summary.update(status="invalid", reason=str(e))
    except WriteError as e:
        summary.update(status="aborted", reason=str(e))
    except KeyboardInterrupt as e:
        summary.update(status="aborted", reason=f"{reason_of(e)} during {stage}")
    except Exception as e:  # noqa: BLE001 - recorded, with its traceback, in summary.json
        summary.update(status="error", reason=f"{stage}: {type(e).__name__}: {e}",
                       traceback=traceback.format_exc())
    finally:
        if recorder is not None:  # ends the writer when the loop did not run
            recorder.sink.close()
    return None


def _simulate(setup: Setup, recorder: Recorder, progress: bool | None,
              log) -> dict[str, Any]:  # noqa: ANN001
    """The run: the loop writing results.csv through `recorder`; its figures for the
    summary."""
    cfg = setup.cfg
    outcome = loop(setup, recorder, cfg.cosim.coupling, progress, log)
    figures = recorder.figures()
    times = outcome.controller_time[np.isfinite(outcome.controller_time)] * 1e6
    median = float(np.median(times)) if times.size else None
    p99 = float(np.percentile(times, 99)) if times.size else None
    if "qp" in figures:
        figures["qp"] = {"solver": cfg.qp.solver, "persistent": cfg.qp.persistent,
                         "median_solve_us": median, "p99_solve_us": p99, **figures["qp"]}
    return {"status": outcome.status, "reason": outcome.reason, "steps": outcome.steps,
            "sim_time_s": outcome.steps * cfg.cosim.step, "controller_median_us": median,
            "controller_p99_us": p99, "events": outcome.events, **figures}


def _fallback_event(t: float, entering: bool, law: Controller, diagnostics: np.ndarray,
                    log) -> str:  # noqa: ANN001
    margin = diagnostics[law.diagnostic_names.index("singularity_margin")]
    if entering:
        message = (f"t = {t:.4f} s: the extended task fades out (sine margin {margin:.3g}): "
                   "an algorithmic singularity of J_e or a fold of h is near; the self-motion "
                   "is damped or descends h")
    else:
        message = f"t = {t:.4f} s: sine margin {margin:.3g}: full extended Jacobian"
    log(message)
    return message


def exit_status(summary: dict[str, Any]) -> int:
    """0 completed and passed, 1 aborted or an error, 2 invalid or infeasible, 3 refused,
    4 diverged, 5 completed and failed."""
    if summary["status"] == "completed" and not summary["verdict"]["pass"]:
        return EXIT_FAILED
    return EXIT_STATUS[summary["status"]]
