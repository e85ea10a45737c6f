"""The Python interface: what the `selfmotion` commands do, as functions that return objects.

    import selfmotion
    cfg = selfmotion.load_config("examples/paper_fig5_extended_jacobian.toml",
                                 {"output.plots": False})
    run = selfmotion.run(cfg, "runs/fig5")
    run.verdict.passed, run.summary.max_tracking_error_m, run.results.to_pandas()

`run` raises a `RunError` for what the command's exit status says (`Infeasible` 2,
`Refused` 3, `Diverged` 4, `Failed` 5, `Aborted` 1), carrying the `Run` with everything
it wrote; `check=False` returns the Run whatever its outcome. A bad config raises
`ConfigError` (exit status 2). docs/python.md.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from selfmotion.cosim.config import ConfigError, RunConfig
from selfmotion.cosim.config import load_config as _load_file
from selfmotion.robot.compiled import temporary_path

if TYPE_CHECKING:
    import pyarrow as pa

    from selfmotion.cosim.figures.plotter import Plotter

Overrides = Mapping[str, Any] | Sequence[str] | None
"""Config keys to set: {"output.plots": False} or ["output.plots=false"] (as --set takes
them)."""
Log = Callable[[str], None]


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)


class RunError(Exception):
    """A run that ended short of passing; `run` is what it wrote, `exit_status` the
    command's for it."""

    exit_status = 1

    def __init__(self, run: Run) -> None:
        super().__init__(run.summary.reason or run.summary.status)
        self.run = run


class Infeasible(RunError):
    """The task cannot be done (no start, a zone on the path) or the FMU or a parameter is
    invalid: status ``infeasible`` or ``invalid``."""

    exit_status = 2


class Refused(RunError):
    """The stability check refused the loop (``force=True`` runs it anyway)."""

    exit_status = 3


class Diverged(RunError):
    """The loop diverged."""

    exit_status = 4


class Failed(RunError):
    """The run completed and failed a requirement (`Run.verdict` says which)."""

    exit_status = 5

    def __init__(self, run: Run) -> None:
        super().__init__(run)
        self.args = ("; ".join(f.requirement for f in run.verdict.failed),)


class Aborted(RunError):
    """Stopped (Ctrl-C, SIGTERM, a failed write) or an unexpected error (its traceback in
    summary.json)."""


ERRORS: dict[str, type[RunError]] = {"infeasible": Infeasible, "invalid": Infeasible,
                                     "refused": Refused, "diverged": Diverged,
                                     "aborted": Aborted, "error": Aborted}
"""The exception of a run's status (a completed run that fails its requirements: Failed)."""


@dataclass(frozen=True)
class Failure:
    """A requirement not met: its value, its limit and when (s), as summary.json has them."""

    requirement: str
    value: Any
    limit: Any
    time_s: float | None = None


@dataclass(frozen=True)
class Verdict:
    """The run judged against its requirements."""

    passed: bool
    failed: tuple[Failure, ...] = ()

    @classmethod
    def of(cls, data: Mapping[str, Any] | None) -> Verdict:
        if not data:
            return cls(False)
        return cls(bool(data.get("pass")), tuple(
            Failure(f["requirement"], f.get("value"), f.get("limit"), f.get("time_s"))
            for f in data.get("failed", ())))


@dataclass(frozen=True)
class Summary:
    """summary.json, typed: what every run has, and what a run that stepped has (None
    before it stepped); `data` is the whole file (the stability report, the events, each
    controller's own figures)."""

    status: str
    """completed, infeasible, invalid, refused, diverged, aborted or error."""
    reason: str | None
    controller: str
    steps: int
    sim_time_s: float
    wall_time_s: float
    warnings: tuple[str, ...]
    max_tracking_error_m: float | None
    rms_tracking_error_m: float | None
    min_clearance_m: dict[str, float | None]
    """By zone name ("virtual" the virtual obstacle's), m."""
    peak_torque_Nm: tuple[float, ...]
    torque_limit_violations: int | None
    events: tuple[str, ...]
    verdict: Verdict
    data: dict[str, Any] = field(repr=False)

    @classmethod
    def of(cls, data: dict[str, Any]) -> Summary:
        return cls(data["status"], data.get("reason"), data["controller"], data["steps"],
                   data["sim_time_s"], data["wall_time_s"], tuple(data.get("warnings", ())),
                   data.get("max_tracking_error_m"), data.get("rms_tracking_error_m"),
                   dict(data.get("min_clearance_m") or {}),
                   tuple(data.get("peak_torque_Nm") or ()),
                   data.get("torque_limit_violations"), tuple(data.get("events") or ()),
                   Verdict.of(data.get("verdict")), data)


@dataclass(frozen=True)
class Run:
    """A run's folder and what it wrote there."""

    folder: Path
    summary: Summary

    @classmethod
    def read(cls, folder: Path | str) -> Run:
        """The run in `folder` (its summary.json)."""
        folder = Path(folder)
        return cls(folder, Summary.of(json.loads((folder / "summary.json").read_text())))

    @property
    def verdict(self) -> Verdict:
        return self.summary.verdict

    @property
    def exit_status(self) -> int:
        """The command's exit status for this run (selfmotion.cosim.cli)."""
        from selfmotion.cosim.run.master import exit_status

        return exit_status(self.summary.data)

    @property
    def results(self) -> pa.Table:
        """The rows (results.arrow if the run wrote one, else results.csv) as an Arrow
        table: `.to_pandas()`, or `polars.from_arrow(...)`; FileNotFoundError for a run
        that wrote none (refused, infeasible)."""
        import pyarrow.csv
        import pyarrow.ipc

        from selfmotion.cosim.output.results import results_file

        path = results_file(self.folder)
        if path is None:
            raise FileNotFoundError(f"{self.folder}: no results (the run is "
                                    f"{self.summary.status}: {self.summary.reason})")
        if path.suffix == ".arrow":
            with pyarrow.ipc.open_file(path) as reader:
                return reader.read_all()
        return pyarrow.csv.read_csv(path)

    @property
    def report_path(self) -> Path | None:
        """report.html, if the run wrote one."""
        path = self.folder / "report.html"
        return path if path.exists() else None


@dataclass(frozen=True)
class Study:
    """A comparison's, sweep's or suite's folder and its table's rows."""

    folder: Path
    rows: list[dict[str, Any]]
    table: Path
    """comparison.csv, sweep.csv or suite.csv."""

    def runs(self) -> list[Run]:
        """Each run of the study, from its folder."""
        return [Run.read(p.parent) for p in sorted(self.folder.glob("*/summary.json"))]


def _toml(key: str, value: Any) -> str:  # noqa: ANN401
    """`value` as TOML text (what --set takes after `=`); numpy's numbers and arrays as
    Python's."""
    if hasattr(value, "tolist") and not isinstance(value, str):
        value = value.tolist()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if not math.isfinite(value) else repr(value)
    if isinstance(value, str | os.PathLike):
        return json.dumps(os.fspath(value))
    if isinstance(value, Sequence):
        return "[" + ", ".join(_toml(key, v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {_toml(key, v)}" for k, v in value.items()) + "}"
    raise ConfigError(f"{key}: {value!r} ({type(value).__name__}) has no TOML value")


def assignments(overrides: Overrides) -> list[str]:
    """`overrides` as --set's KEY=VALUE strings."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{key}={_toml(key, value)}" for key, value in overrides.items()]
    if isinstance(overrides, str):
        raise ConfigError(f"overrides: a mapping or a list of KEY=VALUE, not the string "
                          f"{overrides!r}")
    return list(overrides)


def load_config(path: Path | str, overrides: Overrides = None) -> RunConfig:
    """The `RunConfig` of a TOML file, or of the loop an exported SSP describes (its FMUs
    extracted into a temporary folder removed when Python exits), with `overrides` set;
    ConfigError naming the file or the key otherwise."""
    path = Path(path)
    sets = assignments(overrides)
    if path.suffix.lower() == ".ssp":
        from selfmotion.cosim.exchange.export import load_ssp

        folder = temporary_path("ssp")
        atexit.register(shutil.rmtree, folder, True)
        return load_ssp(path, folder, sets)
    return _load_file(path, sets)


def _config(config: RunConfig | Path | str, overrides: Overrides) -> RunConfig:
    if isinstance(config, RunConfig):
        if overrides:
            raise ConfigError("overrides: give them to load_config (a RunConfig is frozen)")
        return config
    return load_config(config, overrides)


def _variant(config: RunConfig | Path | str, sets: list[str]) -> RunConfig:
    """`config` with the KEY=VALUE `sets` (a RunConfig's as its data with them)."""
    if not isinstance(config, RunConfig):
        return load_config(config, sets)
    from selfmotion.cosim.config import apply_override, config_data, parse_config

    data = config_data(config)
    for assignment in sets:
        apply_override(data, assignment)
    return parse_config(data)


def run(config: RunConfig | Path | str, out: Path | str | None = None, *,
        overrides: Overrides = None, force: bool = False, check: bool = True,
        progress: bool | None = None, log: Log | None = _stderr,
        plotter: Plotter | None = None) -> Run:
    """Runs one configuration (a RunConfig, or a config or SSP file with `overrides`) into
    `out` (default: its output.folder), as `selfmotion run` does; returns the Run. With
    `check`, a run that does not complete and pass raises its RunError (the Run attached);
    `force` runs what the checks before it refuse; `progress` None: a bar on a terminal;
    `log`: where its messages go (None: nowhere); `plotter`: the figures' process, if
    started already (the command starts it while it reads the config)."""
    from selfmotion.cosim.run.master import run as run_loop

    cfg = _config(config, overrides)
    folder = Path(out) if out is not None else Path(cfg.output.folder)
    run_loop(cfg, folder, force=force, progress=progress, log=log or (lambda _: None),
             plotter=plotter)
    result = Run.read(folder)  # summary.json, as written (NaN as null)
    if check:
        raise_for(result)
    return result


def raise_for(result: Run) -> None:
    """The run's RunError, if it did not complete and pass."""
    status = result.summary.status
    if status != "completed":
        raise ERRORS[status](result)
    if not result.verdict.passed:
        raise Failed(result)


def compare(*configs: RunConfig | Path | str, variants: Sequence[str] | None = None,
            overrides: Overrides = None, out: Path | str | None = None, force: bool = False,
            log: Log | None = _stderr) -> Study:
    """`selfmotion compare`: the configs side by side, or one config with each controller
    type of `variants`, into `out` (default runs/compare): comparison.csv, comparison.md,
    the figures and a run folder per variant."""
    from selfmotion.cosim.studies.compare import compare as compare_runs

    sets = assignments(overrides)
    if variants is not None:
        if isinstance(variants, str):
            raise ConfigError(f"variants: a list of controller types, not the string "
                              f"{variants!r}")
        if len(configs) != 1:
            raise ConfigError("--variants takes exactly one CONFIG")
        names = [v.strip() for v in variants]
        if "" in names or len(set(names)) != len(names):
            raise ConfigError(f"--variants {','.join(variants)!r}: controller types, each "
                              "once, e.g. pseudo-inverse,extended-jacobian")
        loaded = [_variant(configs[0], [*sets, f"controller.type={v}", f"name={v}"])
                  for v in names]
    else:
        paths = [Path(c).resolve() for c in configs if not isinstance(c, RunConfig)]
        if len(set(paths)) != len(paths):
            raise ConfigError("compare: a CONFIG given twice")
        loaded = [_config(c, sets or None) for c in configs]
    folder = Path(out) if out is not None else Path("runs") / "compare"
    rows = compare_runs(loaded, folder, force=force, log=log or (lambda _: None))
    return Study(folder, rows, folder / "comparison.csv")


def sweep(config: Path | str, grid: Mapping[str, Sequence[Any]] | Sequence[str], *,
          overrides: Overrides = None, out: Path | str | None = None, workers: int = 2,
          scheduler: str | None = None, force: bool = False,
          log: Log | None = _stderr) -> Study:
    """`selfmotion sweep`: every point of `grid` ({"cosim.step": [0.001, 0.002]}, or
    --grid's KEY=V1,V2 strings) of the config file `config` (its workers read it) into
    `out` (default runs/sweep-<config's name>), on Dask (`workers` local ones, or
    `scheduler`; 0: here, one after the other)."""
    if isinstance(config, RunConfig):
        raise ConfigError("sweep: a config file (each worker reads it), not a RunConfig")
    from selfmotion.cosim.studies.sweep import parse_grid
    from selfmotion.cosim.studies.sweep import sweep as sweep_grid

    path = Path(config)
    texts = [f"{key}=" + ",".join(v if isinstance(v, str) else _toml(key, v) for v in values)
             for key, values in grid.items()] if isinstance(grid, Mapping) else list(grid)
    folder = Path(out) if out is not None else Path("runs") / f"sweep-{path.stem}"
    rows = sweep_grid(path, parse_grid(texts), folder, assignments(overrides),
                      workers=workers, scheduler=scheduler, force=force,
                      log=log or (lambda _: None))
    return Study(folder, rows, folder / "sweep.csv")


def suite(tasks: int = 20, seed: int = 0, controllers: str | Sequence[str] | None = None, *,
          robot: str | None = None, overrides: Overrides = None,
          out: Path | str | None = None, workers: int = 2, scheduler: str | None = None,
          force: bool = False, log: Log | None = _stderr) -> Study:
    """`selfmotion suite`: `tasks` random certified tasks of `seed` on `robot` (a preset
    name; default the config's), each run with every controller (types, or
    LABEL:TYPE+KEY=VALUE+... as --controllers takes them; default all four), into `out`
    (default runs/suite): suite.csv, suite.md, a folder per task and controller."""
    from selfmotion.cosim.config import LAWS
    from selfmotion.cosim.studies.suite import parse_controllers
    from selfmotion.cosim.studies.suite import suite as run_suite

    text = ",".join(LAWS) if controllers is None else \
        controllers if isinstance(controllers, str) else ",".join(controllers)
    folder = Path(out) if out is not None else Path("runs") / "suite"
    arm = [f"robot.preset={robot}"] if robot else []
    rows = run_suite(tasks, seed, parse_controllers(text), folder,
                     [*arm, *assignments(overrides)], workers=workers, scheduler=scheduler,
                     force=force, log=log or (lambda _: None))
    return Study(folder, rows, folder / "suite.csv")


def export(config: RunConfig | Path | str, out: Path | str | None = None, *, fmi: int = 2,
           overrides: Overrides = None, log: Log | None = _stderr) -> dict[str, Path]:
    """`selfmotion export`: the plant FMU, the controller FMU and the SSP of the loop into
    `out` (default export/<name>); their paths by kind ("plant", "controller", "ssp")."""
    from selfmotion.cosim.exchange.export import export as export_loop
    from selfmotion.cosim.output.run_folder import RunFolder

    cfg = _config(config, overrides)
    folder = Path(out) if out is not None else Path("export") / cfg.name
    with RunFolder(folder, "export folder", "export", ("*.fmu", "*.ssp", "*.partial")):
        return export_loop(cfg, folder, fmi, log=log or (lambda _: None))


def report(folder: Path | str) -> Path:
    """`selfmotion report`: writes folder/report.html for the run, comparison, sweep or
    suite there (docs/report.md) and returns its path; ConfigError if it is none of them."""
    from selfmotion.cosim.studies.report import report as write_report

    path = Path(folder)
    if not path.is_dir():
        raise ConfigError(f"{path}: no such folder")
    try:
        return write_report(path)
    except (OSError, ValueError) as e:  # e.g. a results.csv cut short by a killed run
        raise ConfigError(f"{path}: cannot be read for a report: {e}") from None
