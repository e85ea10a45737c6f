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
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.controllers.base import Controller
from selfmotion.controllers.registry import Context, ControllerType, controller_type
from selfmotion.cosim.checks.requirements import verdict
from selfmotion.cosim.checks.stability import (
    MAX_POINTS,
    Linearisation,
    StabilityReport,
    analyse,
)
from selfmotion.cosim.config import FILE_RELATIVE, FMU_PARAMETERS, ConfigError, RunConfig
from selfmotion.cosim.figures.plotter import Plotter, draw_here
from selfmotion.cosim.figures.scene import Scene, Zone
from selfmotion.cosim.loop.compiled_loop import (
    BLOCK_FULL,
    COMPLETED,
    EVENT,
    FMI_ERROR,
    WATCH,
    CompiledLoop,
    compilable,
)
from selfmotion.cosim.loop.components import ControllerComponent, PlantFMU, PlantLinearisation
from selfmotion.cosim.loop.recorder import MemorySink, Recorder, row_function
from selfmotion.cosim.output.csv_sink import WriteError
from selfmotion.cosim.output.results import results_sink, sha256, write_summary
from selfmotion.cosim.output.run_folder import RunFolder
from selfmotion.cosim.run import run_cache
from selfmotion.cosim.run.lifetime import Interrupted, reason_of
from selfmotion.cosim.run.parameters import task_parameters
from selfmotion.cosim.run.progress import Progress, Stage
from selfmotion.cosim.run.task import (
    InfeasibleTask,
    Task,
    feasibility,
    initial_configuration,
    own_settings,
    plan_duration,
    planned_self_motion,
    planning_limits,
    protected_circles,
    self_motion_grid,
    start_on_plan,
)
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.fmu import BuildError, build_fmu, contract
from selfmotion.fmu.files import FMUError, FMUFileError, FMUFiles
from selfmotion.robot import RUNTIME_PARAMETERS, ArmModel, preset
from selfmotion.robot.compiled import Evaluator, exclusive
from selfmotion.robot.feasibility import PROBLEM_KINDS, START_TOLERANCE, Problem
from selfmotion.robot.obstacles import ProtectedCircle
from selfmotion.robot.planner import PlannedPath, verify
from selfmotion.robot.self_motion import SelfMotionGrid

REFERENCE_HALVINGS = 4
"""When the nominal diverges, h_max is sought from nominals at h/2 … h/2⁴."""
EXIT_STATUS = {"completed": 0, "aborted": 1, "error": 1, "invalid": 2, "infeasible": 2,
               "refused": 3, "diverged": 4}
EXIT_FAILED = 5
"""A completed run that fails its requirements."""


@dataclass
class Setup:
    """Everything a run needs, built once from the config."""

    task: Task
    controller: Controller
    q0: np.ndarray
    recorder: Evaluator
    """The compiled results row of recorder.row_function."""
    fmu_files: FMUFiles
    """The FMU extracted once, with its model description."""
    fmu_sha256: str
    loop_identity: str
    """The hash of what the loop depends on (`identity` with loop)."""
    plan: PlannedPath | None = None
    """The planned self-motion the start is on (more than three joints), if any."""

    @property
    def cfg(self) -> RunConfig:
        return self.task.cfg

    @property
    def model(self) -> ArmModel:
        """The configured arm's model (`Task.model`)."""
        return self.task.model

    @property
    def trajectory(self) -> HalfCircle:
        return self.task.trajectory

    @property
    def circles(self) -> list[ProtectedCircle]:
        return self.task.circles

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


def law_type(setup: Setup) -> ControllerType:
    """The controller whose figures and events describe the run's law: the configured one
    or, for a controller FMU that this package exported, the one it was exported from."""
    exported = getattr(setup.controller, "exported_from", None)
    return controller_type(exported or setup.cfg.controller.type)


def make_controller(task: Task, q0: np.ndarray | None = None,
                    grid: SelfMotionGrid | None = None, path: PlannedPath | None = None
                    ) -> Controller:
    """The task's law (controllers/registry.py), with the controller's own model; q0 (rad),
    the run's start, is where a planned self-motion begins, on `grid` if given or along
    `path` (the planner's, for more than three joints) if given: both for the controller's
    model and its joint ranges."""
    model = ArmModel(task.cfg.controller_parameters)
    parameters = {p.name: p.value for p in task_parameters(task.cfg).parameters}
    context = Context(model, task.trajectory, task.circles, task.cfg.controller, task.settings,
                      lambda: planned_self_motion(task, model, q0, grid, path), parameters,
                      task.joint_limits)
    return task.controller.build(context)


def ensure_fmu(cfg: RunConfig, log, progress: bool | None = None) -> Path:  # noqa: ANN001
    """The plant FMU at fmu.path (default build/<model identifier>.fmu), built there from
    the sources of the configured arm if it is missing: the one place that builds it."""
    path = cfg.fmu_path
    if not path.exists():
        log(f"building the plant FMU of {cfg.robot.preset} at {path}")
        try:
            with Stage(f"building the plant FMU ({cfg.robot.preset})", progress):
                build_fmu(path, preset(cfg.robot.preset))
        except (OSError, BuildError) as e:
            raise ConfigError(f"fmu.path = {str(path)!r}: no FMU there, and it cannot be "
                              f"built there: {e}") from None
    return path


def prepare(cfg: RunConfig, log=print, force: bool = False,  # noqa: ANN001
            progress: bool | None = None) -> Setup:
    """Everything a run needs. Raises InfeasibleTask when the task cannot be done (unless
    `force`: then a warning; with no start configuration, always), ConfigError when the FMU
    cannot be used as configured. `progress`: each stage that takes more than a second
    says so on stderr (None: on a terminal; cosim/run/progress.py)."""
    try:
        return _prepare(cfg, log, force, progress)
    except FMUFileError as e:  # a file the config names
        raise ConfigError(str(e)) from None


def _prepare(cfg: RunConfig, log, force: bool, progress: bool | None) -> Setup:  # noqa: ANN001
    fmu_files = FMUFiles(ensure_fmu(cfg, log, progress), "fmu.path", cfg.plant_parameters.n,
                         cfg.plant_parameters.dimension)
    fmu_sha256 = sha256(fmu_files.path)
    key = identity(cfg, fmu_sha256, loop=True)
    task = Task.of(cfg)
    start_key = start_identity(task)
    with exclusive(f"start_{start_key}"), Stage(  # a worker finding the same start waits
            "the start and its planned self-motion", progress):
        q0, problems, grid, path = _start(task, start_key, log)
    if problems:
        if not force:
            raise InfeasibleTask(problems)
        log(f"warning: {InfeasibleTask(problems)} (forced)")
    own = cfg.controller_parameters == cfg.plant_parameters \
        and task.joint_limits == task.keeps_ranges  # the start's plan is the controller's
    with Stage(f"the {cfg.controller.type} law (compiled once per arm)", progress):
        controller = make_controller(task, q0, grid, path if own else None)
    recorder = row_function(task.model, task.trajectory, task.circles, cfg.controller.kp,
                            cfg.watch, len(controller.diagnostic_names))
    setup = Setup(task, controller, q0, recorder, fmu_files, fmu_sha256, key, path)
    setup.fmu_files.check_parameters(setup.fmu_parameters, FMU_PARAMETER_KEYS)
    return setup


def _start(task: Task, key: str, log=print  # noqa: ANN001
           ) -> tuple[np.ndarray, list[Problem], SelfMotionGrid | None, PlannedPath | None]:
    """The start q0 and the task's problems (kept by `key`, `start_identity`, or found and
    kept), the self-motion grid if one was sampled for them (the QP's plan shares it), and
    for more than three joints the planned self-motion that the start is on (None: the
    planner certified none; robot/planner.py). InfeasibleTask when no start is found."""
    kept = kept_start(key, task)
    if kept is not None:  # this task's start, its problems and its plan, found before
        q0, problems, path = kept
        return q0, problems, None, path
    cfg = task.cfg
    # One self-motion grid for the start and the QP's plan, where both want the same.
    shared = task.model.params.gridded and cfg.plant.q0 is None and task.plans \
        and cfg.controller_parameters == cfg.plant_parameters \
        and task.joint_limits == task.keeps_ranges
    grid = self_motion_grid(task, task.model, task.joint_limits) if shared else None
    path = None
    try:
        try:
            q0 = initial_configuration(task, grid)
        except ValueError as e:
            if task.model.params.gridded or cfg.plant.q0 is not None:
                raise
            q0, path = start_on_plan(task, None, str(e))  # the planner's own start
        else:
            if not task.model.params.gridded:  # a start on a planned self-motion to the end
                q0, path = start_on_plan(task, q0)
    except ValueError as e:
        problems = feasibility(task, None)
        raise InfeasibleTask(problems or [Problem("no-start", str(e))]) from None
    if path is not None and not path.certified:
        log(f"warning: no planned self-motion, so no start known to reach the end without "
            f"a collision and no plan for the QP to follow: {path.reason}")
        path = None
    problems = feasibility(task, q0)
    run_cache.store("start", key, {"q0": q0.tolist(), "problems": [asdict(p) for p in problems],
                                   "plan": None if path is None else path.to_dict()})
    return q0, problems, grid, path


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
    loop: str = "python"
    """Where the steps ran: "compiled" (C, cosim/loop/compiled_loop.py) or "python"."""


def loop(setup: Setup, recorder: Recorder, coupling: str, progress: bool | None,
         log, compiled: bool = True) -> LoopOutcome:  # noqa: ANN001
    """The co-simulation loop. Per step: the controller's compiled law, the recorder's
    compiled row, three FMI calls; no allocation and no Python arithmetic on arrays. With a
    compiled law (and `compiled`), the steps run in C (cosim/loop/compiled_loop.py), with the
    same results; otherwise here.

    Gauss-Seidel: τ_k = law(t_k, y_k). Jacobi: τ_k = law(t_{k−1}, y_{k−1}), the sample one
    step old with its own time (k = 0 uses y_0)."""
    cfg = setup.cfg
    h, jacobi = cfg.cosim.step, coupling == "jacobi"
    steps = cfg.steps
    law = setup.controller
    controller = ControllerComponent(law, setup.model.n)
    event = law_type(setup).event
    settings = own_settings(setup.cfg, law_type(setup).name)  # an exported law's too
    event_index = law.diagnostic_names.index(event.diagnostic) \
        if event is not None and event.diagnostic in law.diagnostic_names else -1
    in_event = False
    events: list[str] = []
    controller_time = np.full(steps + 1, np.nan)
    status, reason, taken = "aborted", None, 0
    bar = Progress(steps, f"{cfg.name}", progress)
    plant = PlantFMU(setup.fmu_files, setup.fmu_parameters, setup.q0)
    clock = time.perf_counter
    now = np.zeros(1)  # the recorder's time: that of the row, whatever the coupling
    in_c: CompiledLoop | None = None
    diagnostics = controller.diagnostics

    def toggle_event(t: float) -> None:
        """The law's event begins or ends at t: said in the log and the summary."""
        nonlocal in_event
        assert event is not None, "called only for a law with an event"
        in_event = not in_event
        events.append(event.describe(t, in_event, dict(zip(
            law.diagnostic_names, diagnostics.tolist(), strict=True)), settings))
        log(events[-1])

    try:
        y = plant.outputs()  # the same array every step
        recorder.bind(now, y, controller.torque, controller.diagnostics)
        controller.set_inputs(y, 0.0)
        if compiled and compilable(controller):
            in_c = CompiledLoop(plant, controller, recorder, h, steps, jacobi, event_index,
                                controller_time)
            status, reason = _steps_in_c(in_c, recorder, bar, toggle_event)
        for k in range(steps + 1 if in_c is None else 0):
            t = k * h
            now[0] = t
            if not jacobi:
                controller.set_inputs(y, t)
            start = clock()
            tau = controller.outputs()
            controller_time[k] = clock() - start
            if jacobi:  # the sample for the next step
                controller.set_inputs(y, t)
            if event_index >= 0 and (diagnostics[event_index] > 0) != in_event:
                toggle_event(t)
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
        if in_c is not None:  # the rows that C wrote and Python has not taken
            taken = in_c.state.taken
            if in_c.state.filled:
                recorder.filled = in_c.state.filled
        bar.close()
        try:
            recorder.close()
        except WriteError as e:  # the last rows could not be written
            status, reason = "aborted", str(e)
        except KeyboardInterrupt as e:  # again, while the last rows were being written
            status, reason = "aborted", reason or reason_of(e)
        finally:
            plant.close()
    return LoopOutcome(status, reason, taken, events, controller_time,
                       "python" if in_c is None else "compiled")


def _steps_in_c(in_c: CompiledLoop, recorder: Recorder, bar: Progress,
                toggle_event: Callable[[float], None]) -> tuple[str, str | None]:
    """The compiled loop's steps, a block of rows at a time, until it ends: (completed or
    diverged, why); an FMI error is raised as the Python loop raises it."""
    while True:
        why = in_c.run()
        if why == BLOCK_FULL:
            recorder.filled, in_c.state.filled = in_c.state.filled, 0
            recorder.flush()
            bar.update(in_c.state.taken)
        elif why == EVENT:
            toggle_event(in_c.time)
        elif why == WATCH:
            return "diverged", recorder.reason(in_c.state.code)
        elif why == FMI_ERROR:
            raise in_c.failure()
        elif why == COMPLETED:
            return "completed", None
        else:
            raise RuntimeError(f"the compiled loop returned {why}, which it never should")


def recorder_of(setup: Setup, sink) -> Recorder:  # noqa: ANN001
    law = setup.controller
    recorder = Recorder(setup.recorder, [c.name for c in setup.circles], setup.model.params,
                        law.diagnostic_names, setup.cfg.watch, sink)
    if setup.plan is not None:
        recorder.follow(setup.plan)
    return recorder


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
    X = rows[index][:, [col[name] for name in contract.states(n)]]
    U = rows[index][:, [col[name] for name in contract.tau(n)]]
    if not np.all(np.isfinite(X)) or not np.all(np.isfinite(U)):
        keep = np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(U), axis=1)
        index, t, X, U = index[keep], t[keep], X[keep], U[keep]
    plant = PlantLinearisation(setup.fmu_files, setup.fmu_parameters)
    try:
        A, B = plant(X, U)
    finally:
        plant.close()
    K = setup.controller.gains(t, X)
    jac = setup.model.jacobian.map(len(t))
    m = setup.model.params.task_dimension
    J = np.transpose(np.reshape(jac(X[:, :n].T, setup.model.p0).full().T,
                                (len(t), n, m)), (0, 2, 1))
    finite = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2)) \
        & np.all(np.isfinite(K), axis=(1, 2))  # far into a divergence, derivatives overflow
    return Linearisation(index[finite], t[finite], X[finite], A[finite], B[finite], K[finite],
                         J[finite])


def stability_check(setup: Setup, coupling: str | None = None) -> StabilityReport:
    """The check of docs/stability.md for the configured coupling (or another); its report
    is kept by the loop's identity (`kept_stability`)."""
    coupling = coupling or setup.cfg.cosim.coupling
    report = checked_loop(setup, coupling)[0]
    run_cache.store("stability", (setup.loop_identity, coupling), report.to_dict())
    return report


def kept_stability(setup: Setup) -> StabilityReport | None:
    """The report of an earlier check of the same loop (`identity` with loop), if one is kept
    (and is one)."""
    return run_cache.load("stability", (setup.loop_identity, setup.cfg.cosim.coupling),
                          StabilityReport.of)


def kept_start(key: str, task: Task
               ) -> tuple[np.ndarray, list[Problem], PlannedPath | None] | None:
    """The start q0, the problems and the planned self-motion found before for the same
    start (`start_identity`), if they are kept and are a start of the task: finite, the
    configured plant.q0 if one is set, else the tool point on x_d(0); problems of known
    kinds; a plan from q0 if there was one (a damaged or planted file is found anew)."""
    return run_cache.load("start", key, lambda kept: _start_of(kept, task))


def _start_of(kept: dict, task: Task
              ) -> tuple[np.ndarray, list[Problem], PlannedPath | None] | None:
    """`kept_start`'s start, if the kept data `kept` is one of the task."""
    try:
        q0 = np.array(kept["q0"], dtype=float)
        problems = [Problem(**p) for p in kept["problems"]]
        path = PlannedPath.of(kept["plan"], task.model.n) if kept.get("plan") is not None \
            else None
        if kept.get("plan") is not None and (path is None or not np.allclose(path.q[0], q0)
                                             or not verify(task.model, task.circles,
                                                           task.trajectory, plan_duration(task),
                                                           planning_limits(task.model,
                                                                           task.joint_limits),
                                                           path)):
            return None
    except (KeyError, TypeError, ValueError):
        return None
    if q0.shape != (task.model.n,) or not np.all(np.isfinite(q0)) or any(
            not isinstance(p.kind, str) or not isinstance(p.message, str) or p.kind not in
            PROBLEM_KINDS for p in problems):
        return None
    configured = task.cfg.plant.q0
    if configured is not None:
        return (q0, problems, path) if np.array_equal(q0, configured) else None
    x = task.model.fk(q0, task.model.p0).full().ravel()
    target = task.model.params.target(task.trajectory(0.0)[0])
    on_path = float(np.linalg.norm(x - target)) <= START_TOLERANCE
    return (q0, problems, path) if on_path else None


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
            smaller = dataclasses.replace(setup, task=dataclasses.replace(
                setup.task, cfg=dataclasses.replace(
                    cfg, cosim=dataclasses.replace(cfg.cosim, step=step))))
            ref_nominal, ref_rows, _ = nominal_run(smaller, coupling)
            if ref_nominal["status"] == "completed":
                reference = linearise(smaller, ref_rows, header, smaller.cfg.steps)
                break
    report = analyse(lin, nominal, cfg.steps, cfg.cosim.step, coupling,
                     setup.controller.controls_self_motion, cfg.controller.kp,
                     cfg.controller.damping, cfg.stability.points, reference)
    return report, lin if reference is None else reference


OUTSIDE_THE_LOOP = ("name", "output", "requirements")
"""The config's parts that the loop does not depend on (what is written, and judged), but
requirements.joint_range, which the start and the feasibility checks keep to."""


def identity(cfg: RunConfig, fmu_sha256: str, loop: bool = False) -> str:
    """What a run's results depend on, as one hash: the resolved config and the contents of
    the files it reads (the plant FMU's SHA-256 `fmu_sha256`, a controller FMU's), not
    their paths (an SSP's are extracted anew each run). With `loop`, what the loop alone
    (its start, its stability, its rows) depends on: the config but its
    `OUTSIDE_THE_LOOP` parts, and whether the joint ranges are kept."""
    config = cfg.to_dict()
    for section, key in FILE_RELATIVE:
        config[section] = {**config[section], key: None}
    task = Task.of(cfg)
    files: dict[str, Any] = {"fmu_sha256": fmu_sha256, "controller_files": [
        sha256(Path(p)) if Path(p).is_file() else None for p in task.controller.files(
            task.settings)]}
    if loop:
        config = {k: v for k, v in config.items() if k not in OUTSIDE_THE_LOOP}
        files["joint_limits"] = task.joint_limits
    text = json.dumps({"config": config, **files}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def start_identity(task: Task) -> str:
    """What the start q0 and the task's problems depend on (`initial_configuration`,
    `feasibility`), as one hash: the arm, the path, the zones, how the start is chosen and
    the ranges kept; not the controller, so that the controllers of a suite's task or of a
    comparison share them."""
    cfg = task.cfg
    data = cfg.to_dict()
    start = {"robot": data["robot"], "plant": data["plant"], "trajectory": data["trajectory"],
             "duration": cfg.duration, "joint_limits": task.joint_limits,
             "circles": [dataclasses.asdict(c) for c in task.circles],
             "distance": cfg.controller.distance  # h's: min-h, and any arm's plan
             if cfg.plant.initial == "min-h" or not task.model.params.gridded else None}
    text = json.dumps(start, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def one_blas_thread() -> AbstractContextManager:
    """OpenBLAS and the other BLAS libraries held to one thread (threadpoolctl) while a run
    computes: its matrices are a few joints wide, and BLAS threads give nothing there but
    spin beside other runs on the same cores (the command line starts with one thread:
    selfmotion/cosim/__init__.py `BLAS_THREADS`; this is for a run from Python)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def run(cfg: RunConfig, out: Path, force: bool = False, progress: bool | None = None,
        log=print, kind: str = "run", plotter: Plotter | None = None  # noqa: ANN001
        ) -> dict[str, Any]:
    """Runs one configuration into the folder `out`; returns the summary.

    `out` is locked while the run lasts and cleared of an earlier run's files first
    (cosim/output/run_folder.py; `kind` is "point" or "variant" for a sweep's or a comparison's,
    whose figures are drawn in this process; a run's by cosim/figures/plotter.py).
    summary.json is written whatever ends the run: completion, a refusal, a bad FMU or
    parameter (``invalid``), Ctrl-C or SIGTERM (``aborted``), a failed write of results.csv
    (``aborted``), an unexpected exception (``error``, with its traceback). Raises
    ConfigError only when `out` itself cannot be used. `plotter`: the figures' process if
    started already (the command starts it as soon as it has read the config); run closes
    it.
    """
    with RunFolder(out, "output folder", kind):
        started = time.perf_counter()
        summary: dict[str, Any] = {
            "status": "aborted", "reason": None, "controller": cfg.controller.type,
            "steps": 0, "sim_time_s": 0.0, "wall_time_s": 0.0,
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "warnings": [], "config": cfg.to_dict(),
        }
        try:
            if cfg.output.plots and kind == "run" and plotter is None:  # imports as it runs
                plotter = Plotter()
        except OSError as e:  # no process to be had: the figures are drawn here
            summary["warnings"].append(f"the figures' process did not start: {e}")
        try:
            with one_blas_thread():
                setup = _checked_run(cfg, out, force, progress, log, summary)
            summary["wall_time_s"] = time.perf_counter() - started
            summary["verdict"] = verdict(cfg, summary)
            write_summary(out / "summary.json", summary)
            failed = None
            try:  # a run refused or infeasible: its report alone
                view = scene(setup, summary["steps"] > 0, kind) if setup is not None \
                    else scene_of(cfg, protected_circles(cfg), (),
                                  cfg.output.report and kind != "point")
                if view.figures or view.report or view.animation:
                    with Stage("the figures and the report", progress):
                        if plotter is not None and view.figures:
                            failed = plotter.draw(out, view)
                        else:
                            draw_here(out, view)
            except (Exception, KeyboardInterrupt) as e:  # noqa: BLE001 - the run stands
                failed = f"{type(e).__name__}: {e}"
            if failed:
                summary["warnings"].append(f"plots not drawn: {failed}")
                write_summary(out / "summary.json", summary)
        finally:
            if plotter is not None:
                plotter.close()
        return summary


def zones(cfg: RunConfig, circles: list[ProtectedCircle]
          ) -> tuple[tuple[Zone, ...], tuple[Zone, ...]]:
    """What the figures draw of the task: the obstacles with their safety distances, and
    the protected circles."""
    return (tuple(Zone(o.name, o.center, o.radius, o.safety_distance) for o in cfg.obstacles),
            tuple(Zone(c.name, c.center, c.radius) for c in circles))


def scene(setup: Setup, stepped: bool = True, kind: str = "run") -> Scene:
    """What the run's figures and report draw besides its results: no figures for a run
    that did not step, no report for a sweep's or a suite's (`kind` "point": hundreds of
    them; `selfmotion report` writes one)."""
    cfg = setup.cfg
    return scene_of(cfg, setup.circles, Scene.figures if cfg.output.plots and stepped else (),
                    cfg.output.report and kind != "point",
                    cfg.output.animation if stepped else None)


def scene_of(cfg: RunConfig, circles: list[ProtectedCircle], figures: tuple[str, ...],
             report: bool, animation: str | None = None) -> Scene:
    """The `Scene` of a run of `cfg` whose protected zones are `circles`."""
    params = cfg.plant_parameters
    return Scene(cfg.name, cfg.controller.type, *zones(cfg, circles), params.link_names,
                 params, max(1, int(round(cfg.output.arm_every_s / cfg.cosim.step))),
                 figures, report, animation)


def _checked_run(cfg: RunConfig, out: Path, force: bool, progress: bool | None, log,  # noqa: ANN001
                 summary: dict[str, Any]) -> Setup | None:
    """Set-up, stability check and run, updating `summary` whatever ends them; the set-up
    if the loop ran."""
    stage = "set-up"
    recorder = None
    try:
        setup = prepare(cfg, log, force, progress)
        summary.update(q0=setup.q0.tolist(), identity=identity(cfg, setup.fmu_sha256),
                       fmu={"path": str(setup.fmu_path.resolve()),
                            "sha256": setup.fmu_sha256})
        # The writer starts now, and is ready by the end of the check.
        recorder = recorder_of(setup, lambda header: results_sink(out, header,
                                                                  cfg.output.results))
        if cfg.stability.check:
            stage = "the stability check"
            check_started = time.perf_counter()
            kept = kept_stability(setup)
            with Stage("the stability check", progress):
                report = kept or stability_check(setup)
            summary["stability"] = {**report.to_dict(), "kept": kept is not None,
                                    "wall_time_s": time.perf_counter() - check_started}
            summary["warnings"] += report.warnings
            if not report.stable:
                hint = setup.task.controller.hint(cfg.controller, setup.task.settings,
                                                  cfg.cosim.step)
                message = f"unstable: {report.reason}{hint}"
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
    times = outcome.controller_time[np.isfinite(outcome.controller_time)] * 1e6
    median = float(np.median(times)) if times.size else None
    p99 = float(np.percentile(times, 99)) if times.size else None
    figures = recorder.figures()
    kind = law_type(setup)
    figures.update(kind.figures(  # from its diagnostics
        recorder.statistics(median, p99), own_settings(cfg, kind.name)))
    figures.update(getattr(setup.controller, "figures", dict)())  # a controller FMU's
    for event in recorder.plan_events():
        log(event)
        outcome.events.append(event)
    return {"status": outcome.status, "reason": outcome.reason, "steps": outcome.steps,
            "sim_time_s": outcome.steps * cfg.cosim.step, "loop": outcome.loop,
            "controller_median_us": median,
            "controller_p99_us": p99, "events": outcome.events, **figures}


def exit_status(summary: dict[str, Any]) -> int:
    """0 completed and passed, 1 aborted or an error, 2 invalid or infeasible, 3 refused,
    4 diverged, 5 completed and failed."""
    if summary["status"] == "completed" and not summary["verdict"]["pass"]:
        return EXIT_FAILED
    return EXIT_STATUS[summary["status"]]
