"""Parameter sweeps on Dask: the cartesian product of a grid, each point a full run.

Points run on a `distributed.LocalCluster` of this machine, or on an existing Dask cluster
given by its scheduler address (workers there need selfmotion installed and the same paths).
Each point has its own folder ``out/pNNN/`` with the run's files and ``point.json``; a
point whose summary.json is already there, for the same parameters, is not run again, so
an interrupted sweep resumes. A point that fails, is refused or diverges is recorded as such
and the sweep goes on. Results go to ``sweep.csv`` (rewritten as points finish) and, for
one- and two-dimensional grids, ``sweep.png``.
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import traceback
from pathlib import Path
from typing import Any

from cosim.config import ConfigError, load_config
from cosim.progress import Progress
from cosim.requirements import verdict_cells

FINAL = ("completed", "diverged", "refused", "aborted", "invalid", "infeasible", "failed")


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
    return [v for v in values if v]


def parse_grid(specs: list[str]) -> list[tuple[str, list[str]]]:
    grid = []
    for spec in specs:
        key, sep, text = spec.partition("=")
        values = split_values(text)
        if not sep or not key.strip() or not values:
            raise ConfigError(f"--grid {spec!r}: expected KEY=V1,V2,...")
        grid.append((key.strip(), values))
    if len({k for k, _ in grid}) != len(grid):
        raise ConfigError("--grid: each key once")
    return grid


def points(grid: list[tuple[str, list[str]]]) -> list[dict[str, str]]:
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*[v for _, v in grid])]


def run_point(config: str, overrides: list[str], params: dict[str, str], folder: str,
              force: bool) -> dict[str, Any]:
    """One point, in a worker: the run's figures, or why there are none. Never raises."""
    from cosim.master import run

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    (out / "point.json").write_text(json.dumps(params, indent=2) + "\n")
    try:
        cfg = load_config(config, [*overrides, *(f"{k}={v}" for k, v in params.items())])
    except ConfigError as e:
        return _record(out, params, {"status": "invalid", "reason": str(e)})
    try:
        summary = run(cfg, out, force=force, progress=False, log=lambda m: None)
    except Exception as e:  # noqa: BLE001 - the sweep records every failure and goes on
        return _record(out, params, {"status": "failed", "reason": f"{type(e).__name__}: {e}",
                                     "traceback": traceback.format_exc()})
    return row_of(params, summary, out)


def _record(out: Path, params: dict[str, str], summary: dict[str, Any]) -> dict[str, Any]:
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return row_of(params, summary, out)


def row_of(params: dict[str, str], summary: dict[str, Any], out: Path) -> dict[str, Any]:
    row: dict[str, Any] = {"point": out.name, **params, "status": summary.get("status"),
                           **verdict_cells(summary), "reason": summary.get("reason")}
    for key in ("max_tracking_error_m", "rms_tracking_error_m", "intrusion_steps",
                "torque_limit_violations", "wall_time_s", "controller_median_us"):
        row[key] = summary.get(key)
    for name, value in (summary.get("min_clearance_m") or {}).items():
        row[f"min_clearance_{name}_m"] = value
    for i, value in enumerate(summary.get("peak_torque_Nm") or []):
        row[f"peak_torque_{i + 1}_Nm"] = value
    stability = summary.get("stability") or {}
    row["spectral_radius"] = stability.get("spectral_radius")
    row["max_stable_step_s"] = stability.get("max_stable_step_s")
    return row


def _finished(folder: Path, params: dict[str, str]) -> dict[str, Any] | None:
    """The row of a point already run with these parameters, if any."""
    try:
        if json.loads((folder / "point.json").read_text()) != params:
            return None
        summary = json.loads((folder / "summary.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return row_of(params, summary, folder) if summary.get("status") in FINAL else None


def write_rows(rows: list[dict[str, Any]], path: Path) -> None:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    partial = path.with_suffix(".csv.partial")
    with partial.open("w", newline="") as f:
        writer = csv.DictWriter(f, keys)
        writer.writeheader()
        writer.writerows(sorted(rows, key=lambda r: r["point"]))
    partial.replace(path)


def sweep(config: Path, grid: list[tuple[str, list[str]]], out: Path, overrides: list[str],
          workers: int = 2, scheduler: str | None = None, force: bool = False,
          progress: bool | None = None, log=print) -> list[dict[str, Any]]:  # noqa: ANN001
    """Runs every point of the grid; returns the rows of sweep.csv. `workers` = 0 runs the
    points in this process, one after the other, without Dask."""
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    from fmu import build_fmu

    base = load_config(config, overrides)  # a bad file or key fails here, before any run
    for key, values in grid:
        load_config(config, [*overrides, f"{key}={values[0]}"])
    fmu = Path(base.fmu.path)
    if not fmu.exists():
        log(f"building the plant FMU at {fmu}")
        build_fmu(fmu)
    out.mkdir(parents=True, exist_ok=True)
    todo, rows = [], []
    for i, params in enumerate(points(grid)):
        folder = out / f"p{i:03d}"
        done = _finished(folder, params)
        if done is None:
            todo.append((params, folder))
        else:
            rows.append(done)
    if rows:
        log(f"resuming: {len(rows)} of {len(rows) + len(todo)} points already done")
    bar = Progress(len(todo), "sweep", progress, delay_s=0.0)
    if todo and workers == 0 and not scheduler:  # in this process, one after the other
        for n, (params, folder) in enumerate(todo, start=1):
            rows.append(run_point(str(config.resolve()), overrides, params,
                                  str(folder.resolve()), force))
            write_rows(rows, out / "sweep.csv")
            bar.update(n)
        bar.close()
    elif todo:
        if scheduler:
            client, cluster = Client(scheduler), None
        else:
            # Not daemonic, the workers may start the CSV writer process of their runs.
            # (Forked workers start faster but ran points 2-3x slower here: spawned.)
            with dask.config.set({"distributed.worker.daemon": False}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                       processes=True, dashboard_address=None,
                                       silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            futures = [client.submit(run_point, str(config.resolve()), overrides, params,
                                     str(folder.resolve()), force, pure=False)
                       for params, folder in todo]
            for n, future in enumerate(as_completed(futures), start=1):
                rows.append(future.result())
                write_rows(rows, out / "sweep.csv")
                bar.update(n)
        finally:
            bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    write_rows(rows, out / "sweep.csv")
    from cosim.plots import sweep_figure

    sweep_figure(rows, grid, out / "sweep.png")
    return rows
