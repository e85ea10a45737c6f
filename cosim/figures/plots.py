"""Figures of a run, in the style of the paper's Figs. 2 and 5 (PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from selfmotion.cosim.figures.scene import Scene, Zone  # noqa: E402
from selfmotion.cosim.output.results import read_results  # noqa: E402

MARGINS = {"left": 0.12, "right": 0.97, "bottom": 0.12, "top": 0.9}
"""A run's figures' margins, fixed: tight_layout would draw each figure twice."""
from selfmotion.fmu import contract  # noqa: E402
from selfmotion.robot import ArmModel  # noqa: E402


def _circles(ax, scene: Scene) -> None:  # noqa: ANN001
    for o in scene.obstacles:
        ax.add_patch(plt.Circle(o.center, o.radius, color="0.4", alpha=0.6, label=o.name))
        ax.add_patch(plt.Circle(o.center, o.radius + o.margin, fill=False, ls="--",
                                color="0.3", label=f"{o.name}: protected zone"))
    for c in scene.circles:
        if c.name == "virtual":
            ax.add_patch(plt.Circle(c.center, c.radius, fill=False, ls=":", color="tab:red",
                                    label="virtual obstacle"))


def joints(data: dict[str, np.ndarray]) -> int:
    """Joints of the arm whose results these are."""
    return contract.joints_of(set(data))


def trajectory_figure(data: dict[str, np.ndarray], scene: Scene, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 6))
    t = data["time"]
    n = joints(data)
    rows = np.arange(0, len(t), scene.arm_every)
    model = ArmModel(scene.arm)
    q = np.array([data[name][rows] for name in contract.q(n)])  # n × arms
    points = model.joint_points.map(len(rows))(q, model.p0).full()  # 2 × (n+1)·arms
    for P in np.split(points, len(rows), axis=1):
        ax.plot(P[0], P[1], "-o", color="tab:blue", lw=1, ms=2, alpha=0.5)
    ax.plot(data["xd[1]"], data["xd[2]"], "k--", lw=1, label="desired")
    ax.plot(data["x[1]"], data["x[2]"], color="tab:orange", lw=1.5, label="end-effector")
    _circles(ax, scene)
    ax.set_aspect("equal")
    ax.set_xlabel("x1 [m]")
    ax.set_ylabel("x2 [m]")
    ax.set_title(f"{scene.title}\nCartesian trajectory ({scene.controller})", fontsize=10)
    ax.legend(loc="lower left", fontsize=7)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(**MARGINS)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _time_figure(data: dict[str, np.ndarray], names: list[str], labels: list[str],
                 ylabel: str, title: str, path: Path, scale: float = 1.0,
                 zero_line: bool = False) -> None:
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, label in zip(names, labels, strict=True):
        ax.plot(data["time"], scale * data[name], lw=1.2, label=label)
    if zero_line:
        ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if names:
        ax.legend(fontsize=7, ncol=3)
    fig.subplots_adjust(**MARGINS)
    fig.savefig(path, dpi=120)
    plt.close(fig)


FIGURES = ("trajectory", "torques", "tracking_error", "clearance")
"""A run's figures, each <name>.png in its folder."""


def plot_run(out: Path, scene: Scene, figures: tuple[str, ...] = FIGURES) -> None:
    """The run's `figures` (of FIGURES) from its results in `out`."""
    data = read_results(out)
    if not data:
        return
    name = scene.title
    n = joints(data)
    clearance = [f"clearance.{c.name}.{link}" for c in scene.circles for link in scene.link_names]
    draw = {
        "trajectory": lambda path: trajectory_figure(data, scene, path),
        "torques": lambda path: _time_figure(
            data, contract.tau(n), [f"tau{i + 1}" for i in range(n)], "torque [N.m]",
            f"{name}: joint torques", path),
        "tracking_error": lambda path: _time_figure(
            data, ["e[1]", "e[2]"], ["e1 = x1d - x1", "e2 = x2d - x2"], "error [mm]",
            f"{name}: tracking errors", path, scale=1e3),
        "clearance": lambda path: _time_figure(
            data, clearance, [c.removeprefix("clearance.") for c in clearance],
            "clearance [mm]", f"{name}: clearances (< 0: intrusion)", path, scale=1e3,
            zero_line=True)}
    for figure in figures:
        draw[figure](out / f"{figure}.png")


def stability_figure(steps: np.ndarray, radii: dict[str, np.ndarray], h: float,
                     path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for coupling, rho in radii.items():
        ax.plot(steps * 1e3, rho, label=coupling)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axvline(h * 1e3, color="0.5", ls="--", lw=0.8, label=f"h = {h * 1e3:g} ms")
    ax.set_xscale("log")
    ax.set_ylim(0.0, 2.0)  # the crossing of 1 is what matters; larger ρ are clipped
    ax.set_xlabel("communication step h [ms]")
    ax.set_ylabel("spectral radius of the tracking error")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def comparison_figures(data: dict[str, dict[str, np.ndarray]], obstacles: tuple[Zone, ...],
                       circles: tuple[Zone, ...], out: Path) -> None:
    """Overlays of every variant: end-effector paths, clearance and tracking error; the
    obstacles (with their safety distances) and the protected circles of the task."""
    fig, ax = plt.subplots(figsize=(6.5, 6))
    first = next(iter(data.values()), None)
    if first is not None and "xd[1]" in first:
        ax.plot(first["xd[1]"], first["xd[2]"], "k--", lw=1, label="desired")
    for name, d in data.items():
        if "x[1]" in d:
            ax.plot(d["x[1]"], d["x[2]"], lw=1.3, label=name)
    for o in obstacles:
        ax.add_patch(plt.Circle(o.center, o.radius, color="0.4", alpha=0.6))
        ax.add_patch(plt.Circle(o.center, o.radius + o.margin, fill=False, ls="--",
                                color="0.3"))
    for c in circles:
        if c.name == "virtual":
            ax.add_patch(plt.Circle(c.center, c.radius, fill=False, ls=":", color="tab:red"))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x1 [m]")
    ax.set_ylabel("x2 [m]")
    ax.set_title("end-effector paths")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out / "paths.png", dpi=120)
    plt.close(fig)

    names = [c.name for c in circles]
    fig, axes = plt.subplots(len(names) or 1, 1, figsize=(7, 2.6 * max(len(names), 1)),
                             sharex=True, squeeze=False)
    for ax, obstacle in zip(axes[:, 0], names, strict=False):
        for name, d in data.items():
            cols = [k for k in d if k.startswith(f"clearance.{obstacle}.")]
            if cols:
                ax.plot(d["time"], 1e3 * np.min([d[k] for k in cols], axis=0), lw=1.2,
                        label=name)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(f"{obstacle} [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_title("min clearance over the links (< 0: intrusion)")
    axes[0, 0].legend(fontsize=7, ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / "clearance.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, d in data.items():
        if "e[1]" in d:
            ax.semilogy(d["time"], np.maximum(np.hypot(d["e[1]"], d["e[2]"]), 1e-12), lw=1.2,
                        label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|x_d - x| [m]")
    ax.set_title("tracking error")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(out / "tracking_error.png", dpi=120)
    plt.close(fig)


def _number(value: str) -> float | None:
    try:
        return float(value)
    except ValueError:
        return None


def sweep_figure(rows: list[dict], grid: list[tuple[str, list[str]]], path: Path) -> None:
    """1-D grid: figures against the parameter; 2-D: maps over both parameters."""
    metrics = ["max_tracking_error_m"] + sorted(k for k in (rows[0] if rows else {})
                                                if k.startswith("min_clearance_"))
    metrics += ["spectral_radius"]
    if len(grid) == 1:
        key, values = grid[0]
        fig, axes = plt.subplots(len(metrics), 1, figsize=(6.5, 2.2 * len(metrics)),
                                 sharex=True, squeeze=False)
        by_value = {r[key]: r for r in rows}
        numeric = all(_number(v) is not None for v in values)
        xs = [_number(v) if numeric else i for i, v in enumerate(values)]
        for ax, metric in zip(axes[:, 0], metrics, strict=True):
            ys = [by_value.get(v, {}).get(metric) for v in values]
            ys = [np.nan if y is None else float(y) for y in ys]
            ax.plot(xs, ys, "o-")
            ax.set_ylabel(metric.replace("_", " "), fontsize=8)
            ax.grid(alpha=0.3)
            if metric.startswith("min_clearance"):
                ax.axhline(0.0, color="k", lw=0.8)
            if metric == "spectral_radius":
                ax.axhline(1.0, color="k", lw=0.8)
        if not numeric:
            axes[-1, 0].set_xticks(xs, values)
        axes[-1, 0].set_xlabel(key)
    elif len(grid) == 2:
        (kx, vx), (ky, vy) = grid
        fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.8),
                                 squeeze=False)
        cell = {(r[kx], r[ky]): r for r in rows}
        for ax, metric in zip(axes[0], metrics, strict=True):
            grid_values = np.array([[np.nan if cell.get((x, y), {}).get(metric) is None
                                     else float(cell[(x, y)][metric]) for x in vx] for y in vy])
            image = ax.imshow(grid_values, origin="lower", aspect="auto", cmap="viridis")
            fig.colorbar(image, ax=ax, shrink=0.8)
            ax.set_xticks(range(len(vx)), vx, fontsize=7, rotation=45)
            ax.set_yticks(range(len(vy)), vy, fontsize=7)
            ax.set_xlabel(kx, fontsize=8)
            ax.set_ylabel(ky, fontsize=8)
            ax.set_title(metric.replace("_", " "), fontsize=8)
            for (j, i), value in np.ndenumerate(grid_values):
                if not np.isnan(value):
                    ax.text(i, j, f"{value:.3g}", ha="center", va="center", fontsize=6,
                            color="w")
    else:
        return
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
