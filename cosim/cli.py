"""The `selfmotion` command line.

Exit status: 0 completed and every requirement met, 1 aborted (Ctrl-C, SIGTERM, a failed
write) or an unexpected error, 2 bad configuration, command line or FMU, an output folder in
use, or an infeasible task, 3 refused by the stability check (use --force), 4 diverged, 5
completed but a requirement failed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from selfmotion.cosim.config import (
    COUPLINGS,
    LAWS,
    ConfigDeprecation,
    ConfigError,
    RunConfig,
)
from selfmotion.cosim.output.run_folder import RunFolder
from selfmotion.cosim.run.lifetime import reason_of, stop_on_signals
from selfmotion.cosim.run.progress import Stage
from selfmotion.fmu import BuildError, build_fmu, default_path
from selfmotion.robot.compiled import CacheError, CacheWarning, CompileError
from selfmotion.robot.presets import PRESETS

if TYPE_CHECKING:
    from selfmotion.cosim.run.master import Setup

EXIT_CONFIG = 2


def _err(message: str) -> None:
    print(f"selfmotion: {message}", file=sys.stderr)


def _fmu_build(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    try:
        params = PRESETS[args.robot]
        path = build_fmu(args.out or default_path(params, args.fmi), params, fmi=args.fmi)
    except BuildError as e:
        _err(f"fmu build: {e}")
        return 1
    print(f"built {path.resolve()} in {time.perf_counter() - start:.1f} s")
    return 0


def _load(args: argparse.Namespace) -> RunConfig:
    """The config file, or the run an exported SSP describes (selfmotion/api.py)."""
    from selfmotion.api import load_config

    return load_config(args.config, args.set)


def _export(args: argparse.Namespace) -> int:
    from selfmotion.api import export

    try:
        cfg = _load(args)
        written = export(cfg, args.out, fmi=args.fmi)
    except ValueError as e:  # ConfigError, InfeasibleTask, no start configuration
        _err(str(e))
        return EXIT_CONFIG
    except BuildError as e:
        _err(f"export: {e}")
        return 1
    for kind, path in written.items():
        print(f"{kind:<11}{path}")
    print(f"run it: selfmotion run {written['ssp']}, or OMSimulator {written['ssp']} "
          f"--mode=cs --stopTime={cfg.duration:g} (docs/fmu.md)")
    return 0


def _path(text: str) -> Path:
    """A path argument: not empty (an empty one would mean the working folder)."""
    if not text:
        raise argparse.ArgumentTypeError("an empty path")
    return Path(text)


def _out_folder(args: argparse.Namespace, cfg: RunConfig) -> Path:
    return Path(args.out) if args.out else Path(cfg.output.folder)


def _run(args: argparse.Namespace) -> int:
    from selfmotion.cosim.figures.plotter import early

    plotter = early()  # started with the command (cosim/__init__.py), importing matplotlib
    try:
        cfg = _load(args)
    except ConfigError as e:
        if plotter is not None:
            plotter.close()
        _err(str(e))
        return EXIT_CONFIG
    if plotter is not None and not cfg.output.plots:
        plotter.close()
        plotter = None
    from selfmotion.api import run
    from selfmotion.cosim.checks.requirements import describe

    out = _out_folder(args, cfg)
    try:
        done = run(cfg, out, force=args.force, check=False,
                   progress=None if not args.quiet else False, plotter=plotter)
    except ConfigError as e:  # the output folder cannot be used
        _err(f"{e} (--out chooses another)")
        return EXIT_CONFIG
    finally:
        if plotter is not None:
            plotter.close()
    summary = done.summary.data
    for warning in summary["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    status = summary["status"]
    if summary["steps"] == 0 and status != "completed":
        _err({"infeasible": f"{summary['reason']} (--force runs it anyway)",
              "refused": f"refused: {summary['reason']}",
              "error": f"error in {summary['reason']} (traceback in {out / 'summary.json'})",
              }.get(status, summary["reason"]))
        return done.exit_status
    clear = ", ".join(f"{k} {v * 1e3:.2f} mm" for k, v in summary["min_clearance_m"].items()
                      if v is not None)
    print(f"{cfg.name}: {status} after {summary['sim_time_s']:.3f} s simulated "
          f"({summary['wall_time_s']:.2f} s wall): max tracking error "
          f"{_number(summary['max_tracking_error_m'], 1e3, '.4f')} mm, min clearance {clear}, "
          f"peak torque {', '.join(_number(v, 1, '.1f') for v in summary['peak_torque_Nm'])} "
          "N.m")
    if summary["reason"]:
        print(f"reason: {summary['reason']}", file=sys.stderr if status != "completed"
              else sys.stdout)
    failed = summary["verdict"]["failed"]
    if failed:
        print("verdict: FAIL\n" + "\n".join(f"  {describe(f)}" for f in failed),
              file=sys.stderr)
    else:
        print("verdict: pass (every requirement met)")
    print(f"results in {out}")
    return done.exit_status


def _number(value: float | None, scale: float, spec: str) -> str:
    """A summary's number as written (None: not finite) scaled and formatted."""
    return format(math.nan if value is None else value * scale, spec)


def _stability(args: argparse.Namespace) -> int:
    from selfmotion.cosim.run.master import one_blas_thread, prepare

    try:
        cfg = _load(args)
        out = _out_folder(args, cfg)
        with RunFolder(out, "output folder", clear=("stability.json", "stability.png")), \
                one_blas_thread():
            setup = prepare(cfg, log=lambda m: print(m, file=sys.stderr))
            return _stability_report(cfg, setup, out)
    except ValueError as e:  # ConfigError, InfeasibleTask or no start configuration
        _err(str(e))
        return EXIT_CONFIG


def _stability_report(cfg: RunConfig, setup: Setup, out: Path) -> int:
    from selfmotion.cosim.checks.stability import radius_curves
    from selfmotion.cosim.figures.plots import stability_figure
    from selfmotion.cosim.run.master import checked_loop

    checked = {}
    for k, c in enumerate(COUPLINGS):
        with Stage(f"the stability check, {c} coupling ({k + 1} of {len(COUPLINGS)})"):
            checked[c] = checked_loop(setup, c)
    reports = {c: r for c, (r, _) in checked.items()}
    print(f"{cfg.name}: {cfg.controller.type}, Kp = {cfg.controller.kp:g}, "
          f"Kv = {cfg.controller.damping:.4g}, h = {cfg.cosim.step * 1e3:g} ms, "
          f"{cfg.duration:g} s")
    print(f"{'coupling':<14}{'nominal':>10}{'rho(h)':>9}{'h_max':>18}{'h_max@rest':>12}"
          f"{'ideal':>10}{'gain':>10}  verdict")
    for c, r in reports.items():
        mark = "  <- configured" if c == cfg.cosim.coupling else ""
        h, dh = r.max_stable_step_s, r.max_stable_step_uncertainty_s
        h_max = f"{h * 1e3:.3f}±{dh * 1e3:.2g}ms" if h is not None and dh is not None else "-"
        print(f"{c:<14}{r.nominal['status']:>10}{r.spectral_radius:>9.4f}{h_max:>18}"
              f"{(r.max_stable_step_at_start_s or 0) * 1e3:>10.3f}ms"
              f"{(r.feedback_linearised_max_step_s or math.nan) * 1e3:>8.3f}ms"
              f"{r.finite_horizon_gain:>10.3g}  {'stable' if r.stable else 'UNSTABLE'}{mark}")
    report = reports[cfg.cosim.coupling]
    for w in report.warnings:
        print(f"warning: {w}")
    print(f"h = {cfg.cosim.step * 1e3:g} ms with {cfg.cosim.coupling}: "
          + ("stable" if report.stable else f"UNSTABLE ({', '.join(report.refused_by)}): "
             f"{report.reason}"))
    controlled = setup.controller.controls_self_motion
    with Stage("the spectral radius over the step, rho(h)"):
        steps, radii = radius_curves({c: lin for c, (_, lin) in checked.items()}, controlled)
    stability_figure(steps, radii, cfg.cosim.step, out / "stability.png")
    (out / "stability.json").write_text(
        json.dumps({c: r.to_dict() for c, r in reports.items()}, indent=2) + "\n")
    print(f"plot in {out / 'stability.png'}")
    return 0 if report.stable else 3


def _compare(args: argparse.Namespace) -> int:
    from selfmotion.api import compare

    try:
        variants = None if args.variants is None else args.variants.split(",")
        study = compare(*args.configs, variants=variants, overrides=args.set, out=args.out,
                        force=args.force)
    except ConfigError as e:
        _err(str(e))
        return EXIT_CONFIG
    print((study.folder / "comparison.md").read_text().split("\n\n![")[0])
    print(f"comparison in {study.folder}")
    return 0 if all(r["status"] == "completed" for r in study.rows) else 1


def _study(kind: str, out: Path, table: str, start: Callable[[], list[dict]]) -> int:
    """Runs a sweep or a suite (`start`), says how it ended, and returns the exit status:
    2 for bad arguments, 1 if stopped or if a run ended in an error, else 0."""
    try:
        rows = start()
    except ConfigError as e:
        _err(str(e))
        return EXIT_CONFIG
    except KeyboardInterrupt as e:
        _err(f"{kind} stopped: {reason_of(e)}; the runs that ended are in {out / table}; "
             "rerun the same command to resume")
        return 1
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    if kind == "suite":
        print((out / "suite.md").read_text().rstrip())
    else:
        print(f"{len(rows)} points: " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    print(f"{kind} in {out}")
    if counts.get("error"):
        _err(f"{counts['error']} runs ended in an error (their summary.json has the "
             "traceback); a rerun redoes them")
        return 1
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from selfmotion.api import sweep

    out = args.out or Path("runs") / f"sweep-{args.config.stem}"
    return _study("sweep", out, "sweep.csv", lambda: sweep(
        args.config, args.grid, overrides=args.set, out=out, workers=args.workers,
        scheduler=args.scheduler, force=args.force).rows)


def _suite(args: argparse.Namespace) -> int:
    from selfmotion.api import suite

    out = args.out or Path("runs") / "suite"
    return _study("suite", out, "suite.csv", lambda: suite(
        args.tasks, args.seed, args.controllers, robot=args.robot, overrides=args.set,
        out=out, workers=args.workers, scheduler=args.scheduler, force=args.force).rows)


def _report(args: argparse.Namespace) -> int:
    from selfmotion.api import report

    try:
        path = report(args.folder)
    except ConfigError as e:
        _err(f"report: {e}")
        return EXIT_CONFIG
    print(f"report in {path}")
    return 0


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(
        prog="selfmotion",
        description="Simulate and control a redundant planar arm (the paper's PUMA 560 or "
                    "another preset) through FMI 2.0 and 3.0 co-simulation.",
        epilog="Exit status: 0 completed and passed, 1 aborted or an error, 2 bad "
               "configuration, command line or FMU, output folder in use, or infeasible task, "
               "3 refused as unstable, 4 diverged, 5 completed but failed a requirement.",
    )
    commands = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    fmu = commands.add_parser("fmu", help="build the plant FMU",
                              description="Work with the plant FMU.")
    fmu_commands = fmu.add_subparsers(dest="fmu_command", required=True, metavar="ACTION")
    build = fmu_commands.add_parser(
        "build", help="generate, compile and package an arm's plant FMU",
        description="Generate the model's C code with CasADi, compile it with the machine's C "
                    "compiler (CC, default cc) and package an FMI 2.0 (or 3.0) FMU for Model "
                    "Exchange and Co-Simulation.",
    )
    build.add_argument("--robot", choices=list(PRESETS), default="puma560",
                       help="the arm (robot/presets.py; default: puma560)")
    build.add_argument("--out", type=_path,
                       help="where to write the FMU (default: build/<model identifier>.fmu, "
                            "e.g. build/Puma560Planar.fmu; FMI 3.0: build/fmi3/...)")
    build.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                       help="FMI version (default 2)")
    build.set_defaults(handler=_fmu_build)

    def config_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("config", type=_path, help="TOML run configuration (docs/config.md), "
                       "or an SSP that `selfmotion export` wrote")
        p.add_argument("--out", type=_path, help="output folder (default: output.folder)")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override one dotted key, e.g. --set cosim.step=0.002 "
                            "--set cosim.coupling=jacobi (repeatable)")

    run = commands.add_parser(
        "run", help="run one configuration",
        description="Check that the task is feasible and the loop stable, then co-simulate "
                    "the plant FMU and the controller; write results.csv, summary.json and "
                    "plots to the output folder, and judge the run against [requirements] "
                    "(exit 0 pass, 5 fail).",
    )
    config_arguments(run)
    run.add_argument("--force", action="store_true",
                     help="run even if the task is infeasible or the check finds the loop "
                          "unstable")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=_run)

    stability = commands.add_parser(
        "stability", help="analyse the sampled loop's stability without running",
        description="Run the nominal loop, linearise plant and controller at its steps, "
                    "discretise with zero-order hold, and report for both couplings the "
                    "nominal's outcome, the spectral radius, the largest stable step and the "
                    "finite-horizon gain (docs/stability.md); plot rho against h.",
    )
    config_arguments(stability)
    stability.set_defaults(handler=_stability)

    ex = commands.add_parser(
        "export", help="write the loop as a plant FMU, a controller FMU and an SSP",
        description="Build the configured controller as an FMI Co-Simulation FMU (the law, "
                    "trajectory and zones compiled in), copy the plant FMU beside it and write "
                    "OUT/<name>.ssp: both connected, with the plant's parameters and start, "
                    "the step and the stop time, for OMSimulator or `selfmotion run "
                    "OUT/<name>.ssp` (docs/fmu.md).",
    )
    ex.add_argument("config", type=_path, help="TOML run configuration (docs/config.md)")
    ex.add_argument("--out", type=_path, help="output folder (default: export/<name>)")
    ex.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                    help="FMI version of the FMUs (default 2)")
    ex.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override one dotted key (repeatable)")
    ex.set_defaults(handler=_export)

    comp = commands.add_parser(
        "compare", help="run controller variants on one task and tabulate them",
        description="Run each CONFIG (or one CONFIG once per --variants controller) into "
                    "OUT/<name>/, then write comparison.md, comparison.csv and overlay plots "
                    "(paths, clearance, tracking error). Exit status 1 if a variant did not "
                    "complete.",
    )
    comp.add_argument("configs", nargs="+", type=_path, metavar="CONFIG")
    comp.add_argument("--variants", metavar="LIST",
                      help="comma-separated controller types to run on the one CONFIG, e.g. "
                           "pseudo-inverse,gradient-projection,extended-jacobian,qp")
    comp.add_argument("--out", type=_path, help="output folder (default: runs/compare)")
    comp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override a key in every variant (repeatable)")
    comp.add_argument("--force", action="store_true", help="run variants the check refuses")
    comp.set_defaults(handler=_compare)

    sw = commands.add_parser(
        "sweep", help="run a grid of parameter values on Dask",
        description="Run the cartesian product of the --grid values, each point a full run in "
                    "OUT/pNNN/, on a Dask LocalCluster (or the cluster at --scheduler). "
                    "Finished points are not run again: rerun the same command to resume. "
                    "Writes sweep.csv and, for 1-D and 2-D grids, sweep.png.",
    )
    sw.add_argument("config", type=_path, help="TOML run configuration")
    sw.add_argument("--grid", action="append", required=True, metavar="KEY=V1,V2,...",
                    help="a dotted key and its values, e.g. --grid cosim.step=0.001,0.002 "
                         "(repeatable: the grid is the product)")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key at every point (repeatable)")
    sw.add_argument("--workers", type=int, default=2,
                    help="local Dask workers (default 2; 0: no Dask, one point after the other)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    sw.add_argument("--out", type=_path, help="output folder (default: runs/sweep-<config>)")
    sw.add_argument("--force", action="store_true", help="run points the check refuses")
    sw.set_defaults(handler=_sweep)

    su = commands.add_parser(
        "suite", help="run every controller on random tasks certified feasible",
        description="Draw --tasks random tasks from --seed (half-circle, 1-3 obstacles near "
                    "the arm, the virtual obstacle), keep those certified feasible (a "
                    "collision-free self-motion joins up along the path, within the joint "
                    "ranges if requirements.joint_range: docs/method.md), and run every "
                    "controller on each, on Dask like "
                    "sweep. Writes OUT/tasks/tNNN.toml, a run folder per task and controller, "
                    "suite.csv and suite.md (success rates, failures by class). Rerun the "
                    "same command to resume. Exit status 1 if a run ended in an error.",
    )
    su.add_argument("--tasks", type=int, default=20, help="tasks to draw (default 20)")
    su.add_argument("--seed", type=int, default=0, help="the tasks' seed (default 0)")
    su.add_argument("--controllers", default=",".join(LAWS), metavar="LIST",
                    help="comma-separated controller types, or LABEL:TYPE+KEY=VALUE+... for "
                         "one with settings, e.g. barrier-only:qp+qp.null_space_objective="
                         f"false (default {','.join(LAWS)})")
    su.add_argument("--robot", choices=sorted(PRESETS), metavar="PRESET",
                    help="the arm (robot.preset): " + ", ".join(sorted(PRESETS)) +
                         " (default: the config's, puma560)")
    su.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key in every run: the arm, controllers, cosim, "
                         "requirements (repeatable)")
    workers = su.add_mutually_exclusive_group()
    workers.add_argument("--workers", type=int, default=2,
                         help="local Dask workers (default 2; 0: no Dask)")
    workers.add_argument("--scheduler", metavar="ADDRESS",
                         help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    su.add_argument("--out", type=_path, help="output folder (default: runs/suite)")
    su.add_argument("--force", action="store_true", help="run what the check refuses")
    su.set_defaults(handler=_suite)

    rep = commands.add_parser(
        "report", help="write report.html for a run, comparison, sweep or suite folder",
        description="Write DIR/report.html from what a run, comparison, sweep or suite wrote "
                    "there: a run's arm animated, its plots and tables; a study's table, "
                    "success by controller, overlays and links to its runs' reports "
                    "(docs/report.md). One file that opens offline.")
    rep.add_argument("folder", type=_path, metavar="DIR", help="a run's or a study's folder")
    rep.set_defaults(handler=_report)
    for command in [*commands.choices.values(), *fmu_commands.choices.values()]:
        command.set_defaults(usage_of=command)  # its own usage for its own errors
    return top


def main(argv: Sequence[str] | None = None) -> int:
    top = parser()
    args, unknown = top.parse_known_args(argv)
    if unknown:  # a command's usage, not the top-level one
        getattr(args, "usage_of", top).error(f"unrecognized arguments: {' '.join(unknown)}")
    try:
        os.getcwd()
    except FileNotFoundError:
        _err("the working folder no longer exists; cd to one that does")
        return EXIT_CONFIG
    stop_on_signals()
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file-size limit: a write error instead
    with warnings.catch_warnings():
        warnings.simplefilter("once", ConfigDeprecation)
        warnings.showwarning = _show_deprecation
        return _handle(args)


def _show_deprecation(message: Warning | str, category: type[Warning], filename: str,
                      lineno: int, file: Any = None, line: str | None = None) -> None:  # noqa: ANN401
    """A config key of an earlier layout, a cache folder not used: one line on stderr
    (others as Python prints them)."""
    if issubclass(category, ConfigDeprecation | CacheWarning):
        _err(f"warning: {message}")
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def _handle(args: argparse.Namespace) -> int:
    try:
        return args.handler(args)
    except KeyboardInterrupt as e:  # between runs: what finished is on disk
        _err(f"{reason_of(e)}: stopped")
        return 1
    except OSError as e:  # an output file that cannot be written (a full disk)
        _err(f"cannot write {e.filename or 'an output file'}: {e.strerror or e}")
        return 1
    except (CompileError, CacheError) as e:  # a compiled law or the master's loop: no
        _err(str(e))  # compiler, no cache folder, ...
        return 1


if __name__ == "__main__":
    sys.exit(main())
