"""Compare controller variants on one task: a run each, a table and overlay plots.

`compare(configs, out)` runs every config into ``out/<name>/`` (the config's name, made
unique with -2, -3, …) and writes ``comparison.csv``, ``comparison.md`` and the overlay
figures ``paths.png``, ``clearance.png`` and ``tracking_error.png``. `out` is locked while
the comparison runs, and cleared of an earlier comparison's files (its tables, figures and
the run folders of variants not run this time). A variant that ends
`aborted` (Ctrl-C, SIGTERM, a failed write) stops the comparison: the table lists what ran
and `Interrupted` is raised.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from selfmotion.cosim.config import RunConfig
from selfmotion.cosim.figures.plots import comparison_figures
from selfmotion.cosim.output.results import read_results, results_file
from selfmotion.cosim.output.run_folder import RunFolder, remove_stale
from selfmotion.cosim.output.summary import RunSummary
from selfmotion.cosim.run.lifetime import Interrupted
from selfmotion.cosim.run.master import run, zones
from selfmotion.cosim.run.task import protected_circles
from selfmotion.cosim.studies.report import study_page

COMPARISON_FILES = ("comparison.csv", "comparison.md", "report.html", "paths.png",
                    "clearance.png", "tracking_error.png", "*.partial")


def task_of(cfg: RunConfig) -> tuple:
    """What must agree for variants to be compared on the same task."""
    return (cfg.robot, cfg.trajectory, cfg.obstacles, cfg.virtual_obstacle, cfg.plant,
            cfg.duration)


def table_row(name: str, summary: dict[str, Any]) -> dict[str, Any]:
    """One variant's row of comparison.csv: its figures in mm (cosim/output/summary.py)."""
    figures = RunSummary.of(summary)
    return {"variant": name, "controller": figures.controller, **figures.row("mm")}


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


def variant_names(configs: list[RunConfig]) -> list[str]:
    """The configs' names, each once: a repeated name gets -2, -3, … (names are folder
    names: cosim/config.py allows no separator in them)."""
    names: list[str] = []
    for cfg in configs:
        name, n = cfg.name, 2
        while name in names:
            name, n = f"{cfg.name}-{n}", n + 1
        names.append(name)
    return names


def compare(configs: list[RunConfig], out: Path, force: bool = False,
            log=print) -> list[dict[str, Any]]:  # noqa: ANN001
    names = variant_names(configs)
    with RunFolder(out, "comparison folder", "comparison", COMPARISON_FILES):
        remove_stale(out, "variant", set(names))
        return _compare(list(zip(names, configs, strict=True)), out, force, log)


def _compare(variants: list[tuple[str, RunConfig]], out: Path, force: bool,
             log) -> list[dict[str, Any]]:  # noqa: ANN001
    notes = []
    if len({task_of(cfg) for _, cfg in variants}) > 1:
        notes.append("**Warning:** the variants do not share one task (trajectory, obstacles, "
                     "plant or duration differ).")
    rows, data = [], {}
    for name, cfg in variants:
        summary = run(cfg, out / name, force=force, log=log, kind="variant")
        log(f"{name}: {summary['status']}")
        rows.append(table_row(name, summary))
        if summary["status"] == "aborted":  # Ctrl-C, SIGTERM, a failed write: stop here
            write_table(rows, out, [*notes, f"Stopped at {name}: {summary['reason']}."])
            raise Interrupted(f"{summary['reason']} ({name})")
        results = results_file(out / name)
        if results is not None:
            data[name] = read_results(results)
    write_table(rows, out, notes)
    cfg = variants[0][1]
    comparison_figures(data, *zones(cfg, protected_circles(cfg)), out)
    study_page(out, log)
    return rows
