"""Parameter sweeps on Dask: the cartesian product of a grid, each point a full run.

Points run on a `distributed.LocalCluster` of this machine, or on an existing Dask cluster
given by its scheduler address (cosim/studies/workers.py).
Each point has its own folder ``out/pNNN/`` with the run's files and ``point.json``, written
when the point has finished: its grid values and its identity, a hash of the point's whole
resolved configuration and of the FMU. A rerun skips a point only if it finished in a final
way (`DONE`) with the same identity, so an interrupted sweep resumes and a changed config
or FMU is run again; aborted points are redone. A point that is refused, diverges or is
invalid is recorded as such and the sweep goes on; Ctrl-C or SIGTERM stops the whole sweep
and its cluster. Results go to ``sweep.csv`` (rewritten as points finish) and, for one- and
two-dimensional grids, ``sweep.png``.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from selfmotion.cosim.config import ConfigError, RunConfig, load_config
from selfmotion.cosim.output.results import sha256
from selfmotion.cosim.output.run_folder import RunFolder, remove_stale
from selfmotion.cosim.output.summary import RunSummary
from selfmotion.cosim.run.lifetime import Interrupted
from selfmotion.cosim.run.progress import Progress
from selfmotion.cosim.studies.report import study_page
from selfmotion.cosim.studies.workers import Workers
from selfmotion.robot.compiled import SOURCE_DIGEST

DONE = ("completed", "diverged", "refused", "infeasible", "invalid")
"""A point that ended so is not run again (with the same identity); any other ending
(aborted, error) is redone."""
SCHEMES = ("tcp", "tls", "ws", "wss")
"""Dask's comm schemes between processes (`tls` to encrypt and authenticate:
docs/compare.md)."""
MAX_WORKERS = max(64, 4 * (os.cpu_count() or 1))
"""Local Dask worker processes at most."""
MAX_POINTS = 100_000
"""Points of a grid at most (each is a full run with its own folder)."""


def split_values(text: str) -> list[str]:
    """'0.1,0.2,[1,2]' → ['0.1', '0.2', '[1,2]'] (commas inside brackets or quotes kept)."""
    values, depth, quote, current = [], 0, "", ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            values.append(current.strip())
            current = ""
            continue
        current += ch
    values.append(current.strip())
    return values


def parse_grid(specs: list[str]) -> list[tuple[str, list[str]]]:
    grid: list[tuple[str, list[str]]] = []
    for spec in specs:
        key, sep, text = spec.partition("=")
        key, values = key.strip(), split_values(text)
        if not sep or not key or not text.strip():
            raise ConfigError(f"--grid {spec!r}: expected KEY=V1,V2,...")
        if "" in values:
            raise ConfigError(f"--grid {spec!r}: an empty value (a comma too many?)")
        if key == "name" or key.startswith("output."):
            raise ConfigError(f"--grid {key}: a sweep names and places each point itself "
                              "(OUT/pNNN/); grid over what the run computes")
        if key in {k for k, _ in grid}:
            raise ConfigError(f"--grid {key}: given twice; each key once")
        grid.append((key, values))
    return grid


def points(grid: list[tuple[str, list[str]]]) -> list[dict[str, str]]:
    count = math.prod(len(v) for _, v in grid)
    if count > MAX_POINTS:
        raise ConfigError(f"--grid: {count} points, more than the maximum {MAX_POINTS}")
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*[v for _, v in grid])]


def point_config(config: str, overrides: list[str], params: dict[str, str]) -> RunConfig:
    return load_config(config, [*overrides, *(f"{k}={v}" for k, v in params.items())])


def point_identity(config: str, overrides: list[str], params: dict[str, str], force: bool,
                   fmu_sha256: dict[str, str]) -> str:
    """The hash of what the point's results depend on: its resolved config and the FMU
    (master.identity), --force and this package's sources (robot/compiled.py
    `SOURCE_DIGEST`: a changed package runs the points again); for a point whose config is
    invalid, the config file, the overrides and the values."""
    from selfmotion.cosim.run.master import identity

    try:
        cfg = point_config(config, overrides, params)
    except ConfigError as e:
        text = json.dumps([Path(config).read_text(errors="replace"), overrides, params, str(e)])
        return hashlib.sha256(text.encode()).hexdigest()
    path = str(cfg.fmu_path)
    if path not in fmu_sha256:
        fmu_sha256[path] = sha256(Path(path)) if Path(path).is_file() else "missing"
    return hashlib.sha256(f"{identity(cfg, fmu_sha256[path])} force={force} "
                          f"sources={SOURCE_DIGEST}".encode()).hexdigest()


@dataclass(frozen=True)
class Job:
    """One run of a sweep or a suite: its config file and overrides, the values that label
    its row, its folder and its identity (`point_identity`)."""

    config: str
    overrides: list[str]
    params: dict[str, str]
    """Grid values, applied as overrides after `overrides`, and the first cells of its row."""
    folder: Path
    identity: str


def run_point(job: Job, force: bool) -> dict[str, Any]:
    """One job, in a worker: the run's figures, or why there are none. Raises only for a
    folder that cannot be used; point.json is written last, when the point has ended."""
    from selfmotion.cosim.output.results import write_summary
    from selfmotion.cosim.run.master import run

    out = job.folder
    record = out / "point.json"
    record.unlink(missing_ok=True)
    try:
        cfg = point_config(job.config, job.overrides, job.params)
    except ConfigError as e:
        with RunFolder(out, "point folder", "point"):
            summary = {"status": "invalid", "reason": str(e)}
            write_summary(out / "summary.json", summary)
    else:
        summary = run(cfg, out, force=force, progress=False, log=lambda m: None, kind="point")
    record.write_text(json.dumps({"params": job.params, "identity": job.identity,
                                  "status": summary["status"]}, indent=2) + "\n")
    return row_of(job.params, summary, out)


def row_of(params: dict[str, str], summary: dict[str, Any], out: Path) -> dict[str, Any]:
    """One point's row of sweep.csv: its parameters and figures in m (cosim/output/summary.py)."""
    return {"point": out.name, **params, **RunSummary.of(summary).row("m")}


def finished(job: Job) -> dict[str, Any] | None:
    """The row of a job that ended in a `DONE` way with this identity, if any."""
    try:
        record = json.loads((job.folder / "point.json").read_text())
        summary = json.loads((job.folder / "summary.json").read_text())
    except (OSError, ValueError):  # missing, not UTF-8, not JSON: not done
        return None
    if record != {"params": job.params, "identity": job.identity,
                  "status": summary.get("status")}:
        return None
    return row_of(job.params, summary, job.folder) if summary.get("status") in DONE else None


def check_workers(workers: int, scheduler: str | None) -> None:
    """--workers and --scheduler as sweep and suite take them; else ConfigError."""
    if not 0 <= workers <= MAX_WORKERS:
        raise ConfigError(f"--workers: must be 0 to {MAX_WORKERS} (local worker processes, "
                          f"this machine has {os.cpu_count()} cores), got {workers}")
    if scheduler is not None:
        check_scheduler(scheduler)


def check_scheduler(address: str) -> None:
    """A Dask scheduler address: SCHEME://HOST:PORT with a known scheme; else ConfigError."""
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as e:
        raise ConfigError(f"--scheduler {address!r}: {e}") from None
    if parts.scheme not in SCHEMES or parts.path not in ("", "/") or parts.query:
        raise ConfigError(f"--scheduler {address!r}: expected SCHEME://HOST:PORT with SCHEME "
                          f"one of {', '.join(SCHEMES)}, e.g. tcp://10.0.0.5:8786")
    if not parts.hostname or port is None:
        raise ConfigError(f"--scheduler {address!r}: needs a host and a port, e.g. "
                          "tcp://10.0.0.5:8786")


def write_rows(rows: list[dict[str, Any]], path: Path) -> None:
    """The rows as CSV (columns: every key of any row, in order), written whole or not at
    all."""
    keys = list(dict.fromkeys(k for row in rows for k in row))
    partial = path.with_suffix(".csv.partial")
    with partial.open("w", newline="") as f:
        writer = csv.DictWriter(f, keys)
        writer.writeheader()
        writer.writerows(rows)
    partial.replace(path)


def sweep(config: Path, grid: list[tuple[str, list[str]]], out: Path, overrides: list[str],
          workers: int = 2, scheduler: str | None = None, force: bool = False,
          progress: bool | None = None, log=print) -> list[dict[str, Any]]:  # noqa: ANN001
    """Runs every point of the grid; returns the rows of sweep.csv. `workers` = 0 runs the
    points in this process, one after the other, without Dask. Ctrl-C (KeyboardInterrupt)
    or SIGTERM (`Interrupted`) stops the sweep and is raised after sweep.csv is written."""
    from selfmotion.cosim.run.master import ensure_fmu

    check_workers(workers, scheduler)
    base = load_config(config, overrides)  # a bad file or key fails here, before any run
    for key, values in grid:
        load_config(config, [*overrides, f"{key}={values[0]}"])
    grid_points = points(grid)
    with RunFolder(out, "sweep folder", "sweep", ("sweep.csv", "sweep.png", "report.html",
                                                  "*.partial")):
        remove_stale(out, "point", {f"p{i:03d}" for i in range(len(grid_points))})
        ensure_fmu(base, log)
        jobs: list[Job] = []
        shas: dict[str, str] = {}
        seen: dict[str, Any] = {}
        for i, params in enumerate(grid_points):
            point_id = point_identity(str(config), overrides, params, force, shas)
            if point_id in seen:
                raise ConfigError(f"--grid: {params} and {seen[point_id]} are the same run "
                                  "(the same configuration)")
            seen[point_id] = params
            jobs.append(Job(str(config.resolve()), overrides, params,
                            (out / f"p{i:03d}").resolve(), point_id))
        def save(rows: list[dict[str, Any]]) -> None:
            write_rows(sorted(rows, key=lambda r: r["point"]), out / "sweep.csv")

        with Workers(workers, scheduler) as pool:
            rows = run_jobs(jobs, "sweep", save, pool, force, progress, log)
        from selfmotion.cosim.figures.plots import sweep_figure

        sweep_figure(rows, grid, out / "sweep.png")
        study_page(out, log)
    return rows


def run_jobs(jobs: list[Job], label: str, save: Callable[[list[dict[str, Any]]], None],
             pool: Workers, force: bool, progress: bool | None,
             log: Callable[[str], None]) -> list[dict[str, Any]]:
    """Runs the jobs not already done (`finished`) on `pool`; `save(rows)` after each one
    and at the end, however it ends. An aborted job (Ctrl-C, SIGTERM, a failed write) stops
    them all: `Interrupted` is raised. Ending, it stops `pool`'s workers, then saves every
    job that finished, those that finished while it stopped included."""
    rows, todo = [], []
    for job in jobs:
        done = finished(job)
        if done is None:
            todo.append(job)
        else:
            rows.append(done)
    if rows:
        log(f"resuming: {len(rows)} of {len(jobs)} points already done (same configuration "
            "and FMU)")
    bar = Progress(len(todo), label, progress, delay_s=0.0)
    try:
        for row in pool.completed(run_point, todo, force):
            rows.append(row)
            save(rows)
            failed = sum(r["status"] not in ("completed",) for r in rows[len(jobs) - len(todo):])
            bar.update(len(rows) - len(jobs) + len(todo), failed)
            if row["status"] == "aborted":
                raise Interrupted(f"{row['reason']} ({row['point']})")
    finally:
        bar.close()
        pool.close()  # no job finishes after this: the rows on disk are all there are
        recorded = {row["point"] for row in rows}
        rows += [row for job in todo if job.folder.name not in recorded
                 and (row := finished(job)) is not None]
        save(rows)
    return rows
