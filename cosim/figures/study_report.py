"""A comparison's, sweep's or suite's report.html: its table (sortable), success by
controller and failure class, overlays of the variants' paths and clearances, and a link to
each run's own report (cosim/figures/report.py: the same page, Plotly carried gzipped).
"""

from __future__ import annotations

import html
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.cosim.figures.report import (
    COLORS,
    POINTS,
    REPORT,
    page,
    rows_of,
    sphere,
    table,
    zone_shapes,
)
from selfmotion.cosim.figures.scene import Zone
from selfmotion.cosim.output.results import read_results, write_whole

KINDS = {"comparison": "variant", "sweep": "point", "suite": "task"}
"""A study's kind → the column that names its runs' folders (a suite's: task-controller)."""


def _folder(kind: str, row: dict[str, Any]) -> str:
    if kind == "suite":
        return f"{row['task']}-{row['controller']}"
    return str(row[KINDS[kind]])


def _link(out: Path, folder: str) -> tuple[str, str]:
    """(href, label) of a run's report, or of its summary where it has none."""
    if (out / folder / REPORT).exists():
        return f"{folder}/{REPORT}", "report"
    return f"{folder}/summary.json", "summary (selfmotion report " + folder + ")"


def _cell(value: Any) -> str:  # noqa: ANN401
    if value in (None, ""):
        return ""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(number):
        return ""
    return f"{number:.4g}" if not float(number).is_integer() or abs(number) > 1e6 else \
        str(int(number))


def rows_table(out: Path, kind: str, rows: list[dict[str, Any]], columns: list[str]) -> str:
    """The study's rows (`columns` of them) with a link to each run, sortable."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["run", *columns])
    body = []
    for row in rows:
        href, label = _link(out, _folder(kind, row))
        cells = "".join(f'<td data-value="{html.escape(str(row.get(c, "")))}">'
                        f"{html.escape(_cell(row.get(c)))}</td>" for c in columns)
        body.append(f'<tr><td><a href="{html.escape(href)}">{html.escape(label)}</a></td>'
                    f"{cells}</tr>")
    return (f'<div class="wide"><table class="sortable runs"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table></div>")


def _passed(row: dict[str, Any]) -> bool:
    return str(row.get("pass")).lower() == "true"


def _failure(row: dict[str, Any]) -> str:
    """A failed run's class: the suite's, else its status (a completed one failed a
    requirement)."""
    status = str(row.get("status"))
    return str(row.get("failure_class") or ("requirement" if status == "completed"
                                            else status))


def success_table(rows: list[dict[str, Any]], by: str) -> str:
    """Success and failures by class for each value of `by` (the controller)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(str(row.get(by)), []).append(row)
    classes = sorted({_failure(r) for r in rows if not _passed(r)})
    lines = []
    for name, group in groups.items():
        passed = sum(_passed(r) for r in group)
        counts = Counter(_failure(r) for r in group if not _passed(r))
        lines.append([name, f"{passed}/{len(group)} ({100 * passed / len(group):.0f} %)",
                      *(counts.get(c, 0) for c in classes)])
    return table([by, "success", *classes], lines)


def distribution_figure(rows: list[dict[str, Any]], by: str) -> dict[str, Any]:
    """Each group's tracking errors (log) and worst clearances, one point per run."""
    groups = sorted({str(r.get(by)) for r in rows})
    clearance_columns = [c for c in (rows[0] if rows else {}) if c.startswith("min_clearance")]
    traces = []
    for k, group in enumerate(groups):
        mine = [r for r in rows if str(r.get(by)) == group]
        errors = np.array([_float(r.get("max_tracking_error_m")) for r in mine])
        worst = np.array([min((_float(r.get(c)) for c in clearance_columns
                               if not math.isnan(_float(r.get(c)))), default=math.nan)
                          for r in mine])
        style = {"type": "box", "boxpoints": "all", "jitter": 0.4, "name": group,
                 "marker": {"color": COLORS[k % len(COLORS)], "size": 4},
                 "showlegend": False}
        traces.append({**style, "y": errors, "yaxis": "y"})
        traces.append({**style, "y": 1e3 * worst, "yaxis": "y2", "xaxis": "x2"})
    layout = {"height": 420, "margin": {"t": 30},
              "xaxis": {"domain": [0, 0.47]}, "xaxis2": {"domain": [0.53, 1], "anchor": "y2"},
              "yaxis": {"type": "log", "exponentformat": "power",
                        "title": {"text": "max tracking error [m]"}},
              "yaxis2": {"anchor": "x2", "title": {"text": "worst clearance [mm]"}}}
    return {"data": traces, "layout": layout}


def _float(value: Any) -> float:  # noqa: ANN401
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def overlay_figures(runs: dict[str, Path], obstacles: tuple[Zone, ...],
                    circles: tuple[Zone, ...], spatial: bool) -> dict[str, dict[str, Any]]:
    """The variants' tool paths over the zones, and each one's worst clearance over time
    (the least over every link and zone), from their rows."""
    paths: list[dict[str, Any]] = []
    clearances: list[dict[str, Any]] = []
    first = True
    for k, (name, folder) in enumerate(runs.items()):
        try:
            data = read_results(folder)
        except FileNotFoundError:
            continue
        if not data or not len(data.get("time", ())):
            continue
        rows = rows_of(len(data["time"]), [], POINTS)
        color = COLORS[k % len(COLORS)]
        axes = ("x", "y", "z")[:3 if spatial else 2]
        kind = "scatter3d" if spatial else "scatter"
        if first:
            paths.append({"type": kind, "mode": "lines", "name": "desired path",
                          **{a: data[f"xd[{i + 1}]"][rows] for i, a in enumerate(axes)},
                          "line": {"dash": "dash", "color": "black"}})
            first = False
        paths.append({"type": kind, "mode": "lines", "name": name,
                      **{a: data[f"x[{i + 1}]"][rows] for i, a in enumerate(axes)},
                      "line": {"color": color, "width": 3}})
        columns = [c for c in data if c.startswith("clearance.")]
        if columns:
            worst = np.nanmin(np.array([data[c][rows] for c in columns]), axis=0)
            clearances.append({"type": "scatter", "mode": "lines", "name": name,
                               "x": data["time"][rows], "y": 1e3 * worst,
                               "line": {"color": color}})
    layout: dict[str, Any] = {"height": 560, "margin": {"t": 40},
                              "title": {"text": "the tool point's paths"}}
    if spatial:
        paths += [sphere(z, "gray", 0.6, z.name) for z in obstacles]
        paths += [sphere(z, "#c62828", 0.15, z.name) for z in circles]
        layout["scene"] = {"aspectmode": "data"}
    else:
        layout.update(shapes=zone_shapes(obstacles, circles),
                      xaxis={"title": {"text": "x1 [m]"}, "scaleanchor": "y"},
                      yaxis={"title": {"text": "x2 [m]"}})
    figures = {"paths": {"data": paths, "layout": layout}}
    if clearances:
        figures["clearances"] = {"data": clearances, "layout": {
            "height": 380, "margin": {"t": 40},
            "title": {"text": "worst clearance of any link to any zone"},
            "xaxis": {"title": {"text": "time [s]"}},
            "yaxis": {"title": {"text": "clearance [mm]"}},
            "shapes": [{"type": "line", "xref": "paper", "x0": 0, "x1": 1, "y0": 0, "y1": 0,
                        "line": {"color": "#c62828", "dash": "dot"}}]}}
    return figures


SUITE_COLUMNS = ("task", "controller", "status", "pass", "failure_class", "failed",
                 "max_tracking_error_m", "rms_tracking_error_m", "certified_clearance_m",
                 "torque_limit_violations", "wall_time_s")


def study_report(out: Path, kind: str, rows: list[dict[str, Any]],
                 overlay: tuple[dict[str, Path], tuple[Zone, ...], tuple[Zone, ...], bool]
                 | None = None) -> Path:
    """Writes out/report.html for a study of `kind` (comparison, sweep, suite) from its
    table's `rows`; `overlay`: the runs' folders by name, the zones and whether the arm is
    spatial, for a comparison's path and clearance overlays."""
    title = f"{out.name}: {kind}"
    figures: dict[str, dict[str, Any]] = {}
    sections = [f"<h1>{html.escape(title)}</h1>",
                f"<p>{len(rows)} runs; {sum(_passed(r) for r in rows)} passed.</p>"]
    by = "controller" if rows and "controller" in rows[0] else None
    if by and kind != "sweep":
        sections += ["<h2>Success by controller</h2>", success_table(rows, by)]
    if kind == "suite" and rows:
        figures["distribution"] = distribution_figure(rows, by or "controller")
        sections.append('<h2>Errors and clearances</h2><div id="distribution"></div>')
    if overlay is not None:
        figures.update(overlay_figures(*overlay))
        sections.append("<h2>Overlays</h2>" + "".join(
            f'<div id="{name}"></div>' for name in ("paths", "clearances") if name in figures))
    columns = [c for c in SUITE_COLUMNS if rows and c in rows[0]] if kind == "suite" else \
        list(rows[0]) if rows else []
    columns += [c for c in (rows[0] if rows else {}) if kind == "suite"
                and c.startswith("min_clearance")]
    sections += ["<h2>Runs</h2>", rows_table(out, kind, rows, columns)]
    path = out / REPORT
    write_whole(path, page(title, "".join(sections), figures))
    return path
