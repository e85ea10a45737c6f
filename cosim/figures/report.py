"""A run's report.html: the arm animated along the run, its clearances, errors, torques and
self-motion over time, the verdict, the stability report and what ran (docs/report.md).

One file that opens offline: the tables are HTML, readable without JavaScript; the plots
are Plotly figures (plain JSON here: building them with plotly's Python classes would
import and validate for a second), drawn by Plotly's JavaScript, which the page carries
gzipped (1.7 MB of its 4.8; the browser's DecompressionStream unpacks it). Plotly, not
Bokeh: the spatial arms need 3-D scenes, which Bokeh has not.
"""

from __future__ import annotations

import base64
import functools
import gzip
import html
import importlib.resources
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.cosim.figures.arm import arm_points
from selfmotion.cosim.figures.scene import Scene, Zone
from selfmotion.cosim.output.results import read_results, write_whole
from selfmotion.fmu import contract

FRAMES = 150
"""At most this many frames of the arm's animation (besides those a button jumps to)."""
POINTS = 2000
"""At most this many points of each plot over time (every k-th row, and the extremes')."""
REPORT = "report.html"
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
          "#7f7f7f", "#bcbd22", "#17becf")


@functools.cache
def plotly_bundle() -> str:
    """Plotly's JavaScript, gzipped and base64-encoded (level 1: 0.05 s, 1.7 MB)."""
    js = (importlib.resources.files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    return base64.b64encode(gzip.compress(js, compresslevel=1, mtime=0)).decode("ascii")


def _numbers(value: Any) -> Any:  # noqa: ANN401
    """`value` with arrays as lists of 6 significant digits (the JSON's size), NaN as null."""
    if isinstance(value, np.ndarray):
        return [None if not math.isfinite(v) else float(f"{v:.6g}") for v in value.tolist()]
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_numbers(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def page(title: str, body: str, figures: dict[str, dict[str, Any]]) -> str:
    """The whole page: `body` (HTML) with a <div id=NAME> per figure, and the script that
    loads Plotly and draws `figures` (name → {data, layout, frames}) into them. A script
    error is shown at the top of the page (and left in #errors for tests)."""
    specs = json.dumps(_numbers(figures), separators=(",", ":"), allow_nan=False).replace(
        "<", "\\u003c")  # no "</script>" of a name can end the script: JSON reads it back
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px;
       padding: 0 1em; color: #222; }}
h1 {{ font-size: 1.5em; }} h2 {{ font-size: 1.15em; margin-top: 1.6em; }}
table {{ border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }}
th {{ background: #f3f3f3; }} th.sortable {{ cursor: pointer; }}
.pass {{ color: #1a7f37; font-weight: bold; }} .fail {{ color: #c62828; font-weight: bold; }}
.figure {{ width: 100%; }} #errors {{ color: #c62828; white-space: pre-wrap; }}
.muted {{ color: #666; }} .wide {{ overflow-x: auto; }}
table.runs td {{ white-space: nowrap; }}
</style></head><body>
<pre id="errors"></pre>
{body}
<script id="plotly-gz" type="application/octet-stream">{plotly_bundle()}</script>
<script>
window.addEventListener("error", e => {{
  document.getElementById("errors").textContent += "error: " + e.message + "\\n"; }});
const figures = {specs};
async function draw() {{
  const text = document.getElementById("plotly-gz").textContent;
  const bytes = Uint8Array.from(atob(text), c => c.charCodeAt(0));
  const js = await new Response(new Blob([bytes]).stream()
    .pipeThrough(new DecompressionStream("gzip"))).text();
  (0, eval)(js);
  for (const [name, figure] of Object.entries(figures)) {{
    const div = document.getElementById(name);
    await Plotly.newPlot(div, figure.data, figure.layout, {{responsive: true}});
    if (figure.frames) await Plotly.addFrames(div, figure.frames);
    div.dataset.frames = ((div._transitionData || {{}})._frames || []).length;
  }}
  document.body.dataset.drawnMs = Math.round(performance.now());
  document.body.dataset.drawn = Object.keys(figures).length;
}}
draw().catch(e => {{ document.getElementById("errors").textContent += "error: " + e + "\\n"; }});
for (const table of document.querySelectorAll("table.sortable")) {{
  table.querySelectorAll("th").forEach((th, k) => {{
    th.classList.add("sortable");
    th.addEventListener("click", () => {{
      const rows = Array.from(table.tBodies[0].rows);
      const up = th.dataset.order !== "up"; th.dataset.order = up ? "up" : "down";
      const key = r => {{ const t = r.cells[k].dataset.value ?? r.cells[k].textContent;
                         const v = parseFloat(t); return isNaN(v) ? t : v; }};
      rows.sort((a, b) => {{ const x = key(a), y = key(b);
                             return (x > y ? 1 : x < y ? -1 : 0) * (up ? 1 : -1); }});
      rows.forEach(r => table.tBodies[0].appendChild(r));
    }});
  }});
}}
</script></body></html>
"""


def table(header: list[str], rows: list[list[Any]], sortable: bool = False) -> str:
    """An HTML table; a cell is text, or (text, css class), escaped."""
    def cell(value: Any) -> str:  # noqa: ANN401
        text, css = value if isinstance(value, tuple) else (value, "")
        attribute = f' class="{css}"' if css else ""
        return f"<td{attribute}>{html.escape(str(text))}</td>"

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(cell(v) for v in row) + "</tr>" for row in rows)
    kind = ' class="sortable"' if sortable else ""
    thead = f"<thead><tr>{head}</tr></thead>" if header else ""
    return f"<table{kind}>{thead}<tbody>{body}</tbody></table>"


def _value(value: Any) -> str:  # noqa: ANN401
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_value(v) for v in value)
    return "—" if value is None else str(value)


def rows_of(n: int, keep: list[int], limit: int) -> np.ndarray:
    """Every k-th of n rows (at most `limit`), the last, and `keep`."""
    stride = max(1, math.ceil(n / limit))
    return np.unique(np.concatenate([np.arange(0, n, stride), [n - 1], keep])).astype(int)


def zone_shapes(obstacles: tuple[Zone, ...], circles: tuple[Zone, ...]) -> list[dict]:
    """A planar scene's circles: the obstacles' bodies filled, the protected zones dashed."""
    shapes = []
    body: dict[str, Any] = {"fillcolor": "rgba(120,120,120,0.5)", "line": {"width": 0}}
    zone_line: dict[str, Any] = {"line": {"dash": "dash", "color": "#c62828", "width": 1}}
    for zone, style in [*((o, body) for o in obstacles), *((c, zone_line) for c in circles)]:
        (x, y), r = zone.center[:2], zone.radius
        shapes.append({"type": "circle", "xref": "x", "yref": "y", "x0": x - r, "x1": x + r,
                       "y0": y - r, "y1": y + r, **style})
    return shapes


def sphere(zone: Zone, color: str, opacity: float, name: str) -> dict:
    """A sphere as a Plotly mesh (its convex hull), for a spatial scene."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, np.pi, 10))
    c, r = np.asarray(zone.center), zone.radius
    points = [c[k] + r * p for k, p in enumerate(
        (np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)))]
    return {"type": "mesh3d", "x": points[0].ravel(), "y": points[1].ravel(),
            "z": points[2].ravel(), "alphahull": 0, "color": color, "opacity": opacity,
            "name": name, "hoverinfo": "name", "showlegend": False}


def moments(data: dict[str, np.ndarray], scene: Scene, summary: dict[str, Any]
            ) -> dict[str, float]:
    """The instants a button jumps to: the worst clearance and each failed requirement's."""
    found: dict[str, float] = {}
    columns = [c for c in data if c.startswith("clearance.")]
    if columns:
        values = np.array([data[c] for c in columns])
        worst = np.min(values, axis=0, initial=np.inf, where=np.isfinite(values))
        if np.isfinite(worst).any():
            k = int(np.argmin(worst))
            found[f"worst clearance ({worst[k] * 1e3:.1f} mm)"] = float(data["time"][k])
    for failure in (summary.get("verdict") or {}).get("failed", []):
        if failure.get("time_s") is not None:
            found[f"fails {failure['requirement']}"] = float(failure["time_s"])
    return found


def arm_figure(data: dict[str, np.ndarray], scene: Scene, summary: dict[str, Any]) -> dict:
    """The arm along the run: the zones, the desired path, the tool point's trace so far and
    the arm, with play, pause, a time slider and a button per `moments`."""
    time = data["time"]
    jumps = moments(data, scene, summary)
    keep = [int(np.searchsorted(time, t)) for t in jumps.values()]
    rows = rows_of(len(time), [min(k, len(time) - 1) for k in keep], FRAMES)
    arms = arm_points(data, scene, rows)
    spatial = scene.arm.spatial
    axes = ("x", "y", "z")[:3 if spatial else 2]
    kind = "scatter3d" if spatial else "scatter"
    desired = {a: data[f"xd[{k + 1}]"] for k, a in enumerate(axes)}
    actual = {a: data[f"x[{k + 1}]"] for k, a in enumerate(axes)}

    def arm(i: int) -> dict:
        points = arms[i]
        if spatial:  # the base column up to the first link point
            points = np.column_stack([np.zeros(3), points])
        return {a: points[k] for k, a in enumerate(axes)}

    def trace(i: int) -> dict:  # at the frames' rows: the frames hold it again and again
        return {a: actual[a][rows[:i + 1]] for a in axes}

    traces = [
        {"type": kind, "mode": "lines", "name": "desired path", **desired,
         "line": {"dash": "dash", "color": "black", "width": 2}},
        {"type": kind, "mode": "lines", "name": "tool point", **trace(0),
         "line": {"color": COLORS[1], "width": 3}},
        {"type": kind, "mode": "lines+markers", "name": "arm", **arm(0),
         "line": {"color": COLORS[0], "width": 6}, "marker": {"size": 4 if spatial else 7}}]
    layout: dict[str, Any] = {"title": {"text": f"{scene.title}: the arm along the run "
                                                f"({scene.controller})"},
                              "height": 640, "margin": {"t": 60}, "legend": {"x": 0, "y": 1}}
    if spatial:
        for zone in scene.obstacles:
            traces.append(sphere(zone, "gray", 0.6, zone.name))
        for zone in scene.circles:
            traces.append(sphere(zone, "#c62828", 0.15, f"{zone.name} (protected)"))
        layout["height"] = 760
        layout["scene"] = {"aspectmode": "data", "camera": {"eye": {"x": 1.1, "y": 1.1,
                                                                    "z": 0.7}},
                           "xaxis": {"title": {"text": "x1 [m]"}},
                           "yaxis": {"title": {"text": "x2 [m]"}},
                           "zaxis": {"title": {"text": "x3 [m]"}}}
    else:
        layout["shapes"] = zone_shapes(scene.obstacles, scene.circles)
        layout["xaxis"] = {"title": {"text": "x1 [m]"}, "scaleanchor": "y"}
        layout["yaxis"] = {"title": {"text": "x2 [m]"}}
    names = [str(i) for i in range(len(rows))]  # unique, whatever the step
    frames = [{"name": names[i], "data": [trace(i), arm(i)], "traces": [1, 2]}
              for i in range(len(rows))]
    now = {"mode": "immediate", "frame": {"duration": 0, "redraw": spatial},
           "transition": {"duration": 0}}
    play = {"frame": {"duration": 40, "redraw": spatial}, "fromcurrent": True,
            "transition": {"duration": 0}}
    buttons = [{"label": "play", "method": "animate", "args": [None, play]},
               {"label": "pause", "method": "animate", "args": [[None], now]}]
    for label, t in jumps.items():
        i = int(np.argmin(np.abs(time[rows] - t)))
        buttons.append({"label": f"{label}: t = {time[rows[i]]:.3f} s", "method": "animate",
                        "args": [[names[i]], now]})
    layout["updatemenus"] = [{"type": "buttons", "direction": "left", "x": 0, "y": -0.05,
                              "xanchor": "left", "yanchor": "top", "buttons": buttons}]
    layout["sliders"] = [{"active": 0, "y": -0.12, "currentvalue": {"prefix": "t = ",
                                                                     "suffix": " s"},
                          "steps": [{"label": f"{time[r]:.3f}", "method": "animate",
                                     "args": [[name], now]} for name, r in zip(names, rows,
                                                                                strict=True)]}]
    return {"data": traces, "layout": layout, "frames": frames}


STANDARD = ("time", "q[", "qd[", "tau[", "x[", "xd[", "e[", "error_energy", "clearance.",
            "orientation_error", "R[", "joint[")
"""The columns every run has; the others are its controller's diagnostics."""


def time_figure(data: dict[str, np.ndarray], scene: Scene, summary: dict[str, Any]) -> dict:
    """Over time: every link's clearance to every zone with the required minimum, the
    tracking error (log), each torque as a share of its limit, the controller's
    diagnostics (the self-motion: y = Vᵀ∇h, the margin, h, ...)."""
    time = data["time"]
    clearances = [c for c in data if c.startswith("clearance.")]
    worst = [int(np.nanargmin(data[c])) for c in clearances if np.isfinite(data[c]).any()]
    rows = rows_of(len(time), worst, POINTS)
    t = time[rows]
    n = contract.joints_of(set(data))
    errors = np.sqrt(sum(data[c][rows] ** 2 for c in data if c.startswith("e[")))
    limits = scene.arm.free_torque_limits
    diagnostics = [c for c in data if not c.startswith(STANDARD)]
    traces: list[dict] = []

    def line(y: np.ndarray, name: str, axis: int, color: str, **extra: Any) -> None:  # noqa: ANN401
        traces.append({"type": "scatter", "mode": "lines", "x": t, "y": y, "name": name,
                       "xaxis": "x", "yaxis": f"y{axis if axis > 1 else ''}",
                       "line": {"color": color, "width": 1.5}, "legendgroup": str(axis),
                       **extra})

    for k, c in enumerate(clearances):
        line(1e3 * data[c][rows], c.removeprefix("clearance."), 1, COLORS[k % len(COLORS)])
    line(errors, "|e|", 2, COLORS[0])
    for i in range(n):
        tau = data[f"tau[{i + 1}]"][rows]
        line(100 * tau / limits[i] if math.isfinite(limits[i]) else tau * 0, f"tau{i + 1}", 3,
             COLORS[i % len(COLORS)], customdata=tau,
             hovertemplate=f"tau{i + 1} = %{{customdata:.4g}} N·m (%{{y:.1f}} %)")
    for k, c in enumerate(diagnostics):
        line(data[c][rows], c, 4, COLORS[k % len(COLORS)])
    requirements = (summary.get("config") or {}).get("requirements") or {}
    minimum = requirements.get("min_clearance_m") or 0.0
    domain = [(0.78, 1.0), (0.53, 0.73), (0.28, 0.48), (0.0, 0.23)]
    titles = ["clearance [mm]", "tracking error |e| [m]", "torque [% of limit]",
              "diagnostics"]
    layout: dict[str, Any] = {
        "height": 900, "margin": {"t": 40}, "hovermode": "x unified",
        "xaxis": {"anchor": "y4", "title": {"text": "time [s]"}},
        "shapes": [{"type": "line", "xref": "paper", "x0": 0, "x1": 1, "yref": "y",
                    "y0": 1e3 * minimum, "y1": 1e3 * minimum,
                    "line": {"color": "#c62828", "dash": "dot"}},
                   *({"type": "line", "xref": "paper", "x0": 0, "x1": 1, "yref": "y3",
                      "y0": v, "y1": v, "line": {"color": "#c62828", "dash": "dot"}}
                     for v in (-100, 100))]}
    for k, (low, high) in enumerate(domain):
        layout[f"yaxis{k + 1 if k else ''}"] = {
            "domain": [low, high], "title": {"text": titles[k]},
            **({"type": "log", "exponentformat": "power"} if k == 1 else {})}
    return {"data": traces, "layout": layout}


def _verdict_html(summary: dict[str, Any]) -> str:
    verdict = summary.get("verdict") or {}
    passed = bool(verdict.get("pass"))
    status = summary.get("status", "?")
    head = (f'<p>Status <b>{html.escape(status)}</b>, verdict '
            f'<span class="{"pass" if passed else "fail"}">'
            f'{"pass" if passed else "FAIL"}</span>'
            + (f": {html.escape(str(summary['reason']))}" if summary.get("reason") else "")
            + "</p>")
    failed = {f["requirement"]: f for f in verdict.get("failed", [])}
    requirements = (summary.get("config") or {}).get("requirements") or {}
    measured = {"max_tracking_error_m": summary.get("max_tracking_error_m"),
                "min_clearance_m": min((v for v in (summary.get("min_clearance_m") or {})
                                        .values() if v is not None), default=None),
                "torque_limits": summary.get("peak_torque_Nm"),
                "max_orientation_error_rad": summary.get("max_orientation_error_rad"),
                "max_abs_y": summary.get("max_abs_y"),
                "joint_range": "kept" if summary.get("q_range_rad") else None}
    rows: list[list[Any]] = []
    shown: set[str] = set()
    for key, limit in requirements.items():
        if key == "enabled" or limit is None or limit is False:
            continue  # off (0.0 is a limit: `limit in (None, False)` would take it for off)
        fails = [name for name in failed if name.split(".")[0] == key]
        for name in fails:
            f = failed[name]
            rows.append([name, _value(f.get("value")), _value(f.get("limit")),
                         _value(f.get("time_s")), ("FAIL", "fail")])
        shown.update(fails)
        value = measured.get(key)
        if not fails and value is not None:  # else nothing of the run's to judge
            rows.append([key, _value(value), _value("kept" if limit is True else limit),
                         "—", ("pass", "pass")])
    rows += [[name, _value(f.get("value")), _value(f.get("limit")), _value(f.get("time_s")),
              ("FAIL", "fail")] for name, f in failed.items() if name not in shown]
    return head + table(["requirement", "value", "limit", "time [s]", ""], rows)


def _stability_html(summary: dict[str, Any]) -> str:
    report = summary.get("stability")
    if not report:
        return '<p class="muted">The stability check did not run (stability.check = false, ' \
               "or the run ended before it).</p>"
    h, dh = report.get("max_stable_step_s"), report.get("max_stable_step_uncertainty_s")
    rows: list[list[Any]] = [
            ["coupling, step h", f"{report.get('coupling')}, {_value(report.get('step_s'))} s"],
            ["verdict", ("stable", "pass") if report.get("stable") else
             (f"UNSTABLE ({', '.join(report.get('refused_by') or [])})", "fail")],
            ["largest stable step h_max", "—" if h is None else
             f"{h * 1e3:.4g} ± {(dh or 0) * 1e3:.2g} ms"],
            ["spectral radius ρ(h) (worst, at t)",
             f"{_value(report.get('spectral_radius'))} at "
             f"{_value(report.get('worst_time_s'))} s"],
            ["finite-horizon gain (bound)", f"{_value(report.get('finite_horizon_gain'))} "
                                            f"({_value(report.get('gain_bound'))})"],
            ["points linearised", _value(report.get("points"))]]
    modes = report.get("uncontrolled_modes") or []
    rows += [[f"left out: {m.get('mode')} mode",
              f"|λ| up to {_value(m.get('max_abs_lambda'))} at {_value(m.get('time_s'))} s "
              f"(×{_value(m.get('growth_over_run'))} over the run): slow, not a divergence"]
             for m in modes]
    warnings = "".join(f"<li>{html.escape(w)}</li>" for w in report.get("warnings") or [])
    return table([], rows) + (f"<ul>{warnings}</ul>" if warnings else "")


def _ran_html(summary: dict[str, Any]) -> str:
    config = summary.get("config") or {}
    fmu = summary.get("fmu") or {}
    cosim = config.get("cosim") or {}
    rows = [["controller", summary.get("controller", "?")],
            ["arm", (config.get("robot") or {}).get("preset", "?")],
            ["coupling, step", f"{cosim.get('coupling')}, {_value(cosim.get('step'))} s"],
            ["loop", {"compiled": "compiled (C, the FMU and the law in one loop)",
                      "python": "Python (a step at a time through fmpy)"}.get(
                          summary.get("loop", ""), _value(summary.get("loop")))],
            ["plant FMU", fmu.get("path", "—")], ["its SHA-256", fmu.get("sha256", "—")],
            ["steps, simulated, wall", f"{summary.get('steps')}, "
                                       f"{_value(summary.get('sim_time_s'))} s, "
                                       f"{_value(summary.get('wall_time_s'))} s"],
            ["started", summary.get("started", "—")]]
    events = "".join(f"<li>{html.escape(e)}</li>" for e in summary.get("events") or [])
    warnings = "".join(f"<li>{html.escape(w)}</li>" for w in summary.get("warnings") or [])
    return (table([], rows) + (f"<h3>Events</h3><ul>{events}</ul>" if events else "")
            + (f"<h3>Warnings</h3><ul>{warnings}</ul>" if warnings else ""))


def run_report(out: Path, scene: Scene) -> Path:
    """Writes out/report.html from the run's summary.json and rows (none: the tables
    alone) and returns its path."""
    summary = json.loads((out / "summary.json").read_text())
    try:
        data = read_results(out)
    except FileNotFoundError:
        data = {}
    figures: dict[str, dict[str, Any]] = {}
    if data and len(data.get("time", ())) > 0:
        figures = {"arm": arm_figure(data, scene, summary),
                   "time": time_figure(data, scene, summary)}
    plots = "".join(f'<div id="{name}" class="figure"></div>' for name in figures) or \
        '<p class="muted">No rows: the run ended before its first step.</p>'
    body = (f"<h1>{html.escape(scene.title)}</h1>"
            f"<h2>Verdict</h2>{_verdict_html(summary)}"
            f"<h2>The run</h2>{plots}"
            f"<h2>Stability check</h2>{_stability_html(summary)}"
            f"<h2>What ran</h2>{_ran_html(summary)}")
    path = out / REPORT
    write_whole(path, page(f"{scene.title}: selfmotion report", body, figures))
    return path
