"""`selfmotion report DIR`: the report.html of a run, comparison, sweep or suite folder,
from what it wrote (cosim/figures/report.py, study_report.py).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from selfmotion.cosim.config import ConfigError, parse_config
from selfmotion.cosim.config.files import raw_config
from selfmotion.cosim.figures.report import run_report
from selfmotion.cosim.figures.study_report import study_report
from selfmotion.cosim.run.master import scene_of, zones
from selfmotion.cosim.run.task import protected_circles

TABLES = {"comparison.csv": "comparison", "sweep.csv": "sweep", "suite.csv": "suite"}


def _config(folder: Path) -> Any:  # noqa: ANN401 - a RunConfig
    """The config a run folder's summary.json records."""
    try:
        summary = json.loads((folder / "summary.json").read_text())
        return parse_config(raw_config(summary["config"]))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"{folder / 'summary.json'}: not a run's summary ({e})") from None


def report(folder: Path) -> Path:
    """Writes folder/report.html and returns its path: a run's (its summary.json and rows)
    or a study's (its table; a comparison's overlays from its variants' rows)."""
    if (folder / "summary.json").is_file():
        cfg = _config(folder)
        return run_report(folder, scene_of(cfg, protected_circles(cfg), (), True))
    for name, kind in TABLES.items():
        if (folder / name).is_file():
            with (folder / name).open(newline="") as f:
                rows: list[dict[str, Any]] = list(csv.DictReader(f))
            return study_report(folder, kind, rows, overlay(folder, rows)
                                if kind == "comparison" else None)
    raise ConfigError(f"{folder}: not a run, comparison, sweep or suite folder (it has no "
                      f"summary.json, {', '.join(TABLES)})")


def overlay(folder: Path, rows: list[dict[str, Any]]) -> Any:  # noqa: ANN401
    """A comparison's overlay data: its variants' folders, the first one's zones, and
    whether its arm is spatial (None without variants)."""
    runs = {r["variant"]: folder / r["variant"] for r in rows
            if (folder / r["variant"] / "summary.json").is_file()}
    if not runs:
        return None
    cfg = _config(next(iter(runs.values())))
    return (runs, *zones(cfg, protected_circles(cfg)), cfg.plant_parameters.spatial)


def study_page(out: Path, log) -> None:  # noqa: ANN001
    """A study's report.html, written as it ends (its table is on disk already: a page that
    fails is a warning, and the study stands)."""
    try:
        report(out)
    except Exception as e:  # noqa: BLE001
        log(f"warning: {out / 'report.html'} not written: {type(e).__name__}: {e}")
