"""Compare controller variants on one task: a run each, a table and overlay plots.

`compare(variants, out)` runs every (name, config) into ``out/<name>/`` and writes
``comparison.csv``, ``comparison.md`` and the overlay figures ``paths.png``,
``clearance.png`` and ``tracking_error.png``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from cosim.config import RunConfig
from cosim.master import run
from cosim.plots import comparison_figures
from cosim.requirements import verdict_cells
from cosim.results import read_results


def task_of(cfg: RunConfig) -> tuple:
    """What must agree for variants to be compared on the same task."""
    return (cfg.trajectory, cfg.obstacles, cfg.virtual_obstacle, cfg.plant, cfg.duration)


def table_row(name: str, summary: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "variant": name,
        "controller": summary["controller"],
        "status": summary["status"],
        **verdict_cells(summary),
        "max_tracking_error_mm": _scaled(summary.get("max_tracking_error_m"), 1e3),
        "rms_tracking_error_mm": _scaled(summary.get("rms_tracking_error_m"), 1e3),
    }
    for obstacle, value in (summary.get("min_clearance_m") or {}).items():
        row[f"min_clearance_{obstacle}_mm"] = _scaled(value, 1e3)
    row["intrusion_steps"] = summary.get("intrusion_steps")
    for i, value in enumerate(summary.get("peak_torque_Nm") or [None] * 3):
        row[f"peak_torque_{i + 1}_Nm"] = value
    row["torque_limit_violations"] = summary.get("torque_limit_violations")
    row["spectral_radius"] = (summary.get("stability") or {}).get("spectral_radius")
    row["wall_time_s"] = summary.get("wall_time_s")
    row["controller_median_us"] = summary.get("controller_median_us")
    return row


def _scaled(value: float | None, factor: float) -> float | None:
    return None if value is None else value * factor


def _cell(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.5g}"
    return str(value)


def write_table(rows: list[dict[str, Any]], out: Path, notes: list[str]) -> None:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with (out / "comparison.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, keys)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["# Comparison", "", "| " + " | ".join(keys) + " |",
             "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(_cell(row.get(k)) for k in keys) + " |" for row in rows]
    lines += ["", *notes, "", "![paths](paths.png)", "", "![clearance](clearance.png)", "",
              "![tracking error](tracking_error.png)", ""]
    (out / "comparison.md").write_text("\n".join(lines))


def compare(variants: list[tuple[str, RunConfig]], out: Path, force: bool = False,
            log=print) -> list[dict[str, Any]]:  # noqa: ANN001
    out.mkdir(parents=True, exist_ok=True)
    notes = []
    if len({task_of(cfg) for _, cfg in variants}) > 1:
        notes.append("**Warning:** the variants do not share one task (trajectory, obstacles, "
                     "plant or duration differ).")
    rows, data = [], {}
    for name, cfg in variants:
        summary = run(cfg, out / name, force=force, log=log)
        log(f"{name}: {summary['status']}")
        rows.append(table_row(name, summary))
        results = out / name / "results.csv"
        if results.exists():
            data[name] = read_results(results)
    write_table(rows, out, notes)
    comparison_figures(data, variants[0][1], out)
    return rows
