"""Figures of a run, in the style of the paper's Figs. 2 and 5 (PNG), drawn with
matplotlib's objects (not pyplot: a notebook's backend is left alone)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from selfmotion.cosim.figures.arm import arm_points
from selfmotion.cosim.figures.scene import Scene, Zone
from selfmotion.cosim.output.results import SELF, read_results
from selfmotion.fmu import contract

MARGINS = {"left": 0.12, "right": 0.97, "bottom": 0.12, "top": 0.9}
"""A run's figures' margins, fixed: tight_layout would draw each figure twice."""


def _subplots(*grid: int, figsize: tuple[float, float], **options: Any  # noqa: ANN401
              ) -> tuple[Figure, Any]:
    """A figure of its own and its axes, as pyplot's subplots gives them, without pyplot: a
    notebook's backend (its inline figures) is left as it was, and nothing is held in
    pyplot's registry of open figures."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*grid, **options)


def _plane(center: tuple[float, ...]) -> tuple[float, float]:
    x1, x2 = center
    return x1, x2


def _circles(ax, obstacles: tuple[Zone, ...], circles: tuple[Zone, ...],  # noqa: ANN001
             labels: bool = True) -> None:
    for o in obstacles:
        ax.add_patch(Circle(_plane(o.center), o.radius, color="0.4", alpha=0.6,
                                label=o.name if labels else None))
        ax.add_patch(Circle(_plane(o.center), o.radius + o.margin, fill=False, ls="--",
                                color="0.3", label=f"{o.name}: protected zone" if labels
                                else None))
    for c in circles:
        if c.name == "virtual":
            ax.add_patch(Circle(_plane(c.center), c.radius, fill=False, ls=":",
                                    color="tab:red", label="virtual obstacle" if labels
                                    else None))


VIEWS = ((20.0, -60.0), (89.0, -90.0))
"""(elevation, azimuth) of a spatial arm's two views, degrees: oblique, and from above."""


def _sphere(ax, center: tuple[float, ...], radius: float, **style: object) -> None:  # noqa: ANN001
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    ax.plot_wireframe(center[0] + radius * np.cos(u) * np.sin(v),
                      center[1] + radius * np.sin(u) * np.sin(v),
                      center[2] + radius * np.cos(v), **style)


def _spheres(ax, obstacles: tuple[Zone, ...], circles: tuple[Zone, ...],  # noqa: ANN001
             labels: bool = True) -> None:
    for o in obstacles:
        _sphere(ax, o.center, o.radius, color="0.3", lw=0.6, label=o.name if labels else None)
        _sphere(ax, o.center, o.radius + o.margin, color="0.6", lw=0.3, ls="--",
                label=f"{o.name}: protected zone" if labels else None)
    for c in circles:
        if c.name == "virtual":
            _sphere(ax, c.center, c.radius, color="tab:red", lw=0.3, ls=":",
                    label="virtual obstacle" if labels else None)


def _extent(obstacles: tuple[Zone, ...], circles: tuple[Zone, ...], dimension: int = 3
            ) -> np.ndarray:
    """The corners of the zones' bounding boxes (dimension×2Z, m), for `_equal_axes`."""
    zones = [(np.array(z.center), z.radius + z.margin) for z in (*obstacles, *circles)]
    return np.array([c + s * r for c, r in zones for s in (-1, 1)]).reshape(-1, dimension).T


def _equal_axes(ax, points: np.ndarray) -> None:  # noqa: ANN001
    """Equal scales on the three axes about the points (3×N, m)."""
    low, high = np.nanmin(points, axis=1), np.nanmax(points, axis=1)
    middle, half = (low + high) / 2, max(float(np.max(high - low)) / 2, 1e-3)
    ax.set_xlim(middle[0] - half, middle[0] + half)
    ax.set_ylim(middle[1] - half, middle[1] + half)
    ax.set_zlim(middle[2] - half, middle[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _views(title: str) -> tuple[Figure, list]:
    """A figure of the two VIEWS, 3-D axes each, base coordinates."""
    fig = Figure(figsize=(11, 5.5))
    axes = []
    for k, (elevation, azimuth) in enumerate(VIEWS):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.view_init(elevation, azimuth)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        if elevation < 80:
            ax.set_zlabel("z [m]")
        else:  # seen from above: z would be a stack of labels
            ax.set_zticks([])
        axes.append(ax)
    fig.suptitle(title, fontsize=10)
    return fig, axes


def joints(data: dict[str, np.ndarray]) -> int:
    """Joints of the arm whose results these are."""
    return contract.joints_of(set(data))


def _arms(data: dict[str, np.ndarray], scene: Scene) -> list[np.ndarray]:
    """The arm's link points (k×(s+1)) every `scene.arm_every` rows."""
    return list(arm_points(data, scene, np.arange(0, len(data["time"]), scene.arm_every)))


def spatial_trajectory_figure(data: dict[str, np.ndarray], scene: Scene, path: Path) -> None:
    """A spatial arm's trajectory.png: the arm, the spheres and the paths from two views."""
    fig, axes = _views(f"{scene.title}\nCartesian trajectory ({scene.controller})")
    arms = _arms(data, scene)
    desired = np.array([data[f"xd[{k}]"] for k in (1, 2, 3)])
    actual = np.array([data[f"x[{k}]"] for k in (1, 2, 3)])
    base = np.zeros(3)  # the base frame's origin: the column up to the first link point
    for k, ax in enumerate(axes):
        for P in arms:
            ax.plot(*np.column_stack([base, P[:, 0]]), color="0.5", lw=1.5)
            ax.plot(P[0], P[1], P[2], "-o", color="tab:blue", lw=1, ms=2, alpha=0.5)
        ax.plot(*desired, "k--", lw=1, label="desired")
        ax.plot(*actual, color="tab:orange", lw=1.5, label="end-effector")
        _spheres(ax, scene.obstacles, scene.circles, labels=k == 0)
        _equal_axes(ax, np.hstack([base[:, None], *arms, desired,
                                   _extent(scene.obstacles, scene.circles)]))
    axes[0].legend(loc="upper left", fontsize=7)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.05, top=0.9, wspace=0.05)
    fig.savefig(path, dpi=120)


def trajectory_figure(data: dict[str, np.ndarray], scene: Scene, path: Path) -> None:
    if scene.arm.spatial:
        spatial_trajectory_figure(data, scene, path)
        return
    fig, ax = _subplots(figsize=(6.5, 6))
    for P in _arms(data, scene):
        ax.plot(P[0], P[1], "-o", color="tab:blue", lw=1, ms=2, alpha=0.5)
    ax.plot(data["xd[1]"], data["xd[2]"], "k--", lw=1, label="desired")
    ax.plot(data["x[1]"], data["x[2]"], color="tab:orange", lw=1.5, label="end-effector")
    _circles(ax, scene.obstacles, scene.circles)
    ax.set_aspect("equal")
    ax.set_xlabel("x1 [m]")
    ax.set_ylabel("x2 [m]")
    ax.set_title(f"{scene.title}\nCartesian trajectory ({scene.controller})", fontsize=10)
    ax.legend(loc="lower left", fontsize=7)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(**MARGINS)
    fig.savefig(path, dpi=120)


def _time_figure(data: dict[str, np.ndarray], names: list[str], labels: list[str],
                 ylabel: str, title: str, path: Path, scale: float = 1.0,
                 zero_line: bool = False) -> None:
    fig, ax = _subplots(figsize=(7, 3.5))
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


FIGURES = Scene.figures
"""A run's figures, each <name>.png in its folder."""


def plot_run(out: Path, scene: Scene, figures: tuple[str, ...] | None = None) -> None:
    """The run's `figures` (of FIGURES; default the scene's) from its results in `out`."""
    figures = scene.figures if figures is None else figures
    data = read_results(out)
    if not data:
        return
    name = scene.title
    n = joints(data)
    axes = range(1, contract.dimension_of(set(data)) + 1)
    clearance = [f"clearance.{c.name}.{link}" for c in scene.circles for link in scene.link_names]
    clearance += [c for c in data if c.startswith(f"clearance.{SELF}.")]
    draw = {
        "trajectory": lambda path: trajectory_figure(data, scene, path),
        "torques": lambda path: _time_figure(
            data, contract.tau(n), [f"tau{i + 1}" for i in range(n)], "torque [N.m]",
            f"{name}: joint torques", path),
        "tracking_error": lambda path: _time_figure(
            data, [f"e[{k}]" for k in axes], [f"e{k} = x{k}d - x{k}" for k in axes], "error [mm]",
            f"{name}: tracking errors", path, scale=1e3),
        "clearance": lambda path: _time_figure(
            data, clearance, [c.removeprefix("clearance.") for c in clearance],
            "clearance [mm]", f"{name}: clearances (< 0: intrusion)", path, scale=1e3,
            zero_line=True)}
    for figure in figures:
        draw[figure](out / f"{figure}.png")


def stability_figure(steps: np.ndarray, radii: dict[str, np.ndarray], h: float,
                     path: Path) -> None:
    fig, ax = _subplots(figsize=(6.5, 3.8))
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


def comparison_figures(data: dict[str, dict[str, np.ndarray]], obstacles: tuple[Zone, ...],
                       circles: tuple[Zone, ...], out: Path) -> None:
    """Overlays of every variant: end-effector paths, clearance and tracking error; the
    obstacles (with their safety distances) and the protected circles of the task."""
    first = next(iter(data.values()), None)
    spatial = "x[3]" in first if first else any(len(z.center) == 3
                                                for z in (*obstacles, *circles))
    k = 3 if spatial else 2
    paths = {name: np.array([d[f"x[{i}]"] for i in range(1, k + 1)])
             for name, d in data.items() if "x[1]" in d}
    desired = np.array([first[f"xd[{i}]"] for i in range(1, k + 1)]) \
        if first is not None and "xd[1]" in first else None
    if spatial:
        fig, views = _views("end-effector paths")
        for v, ax in enumerate(views):
            if desired is not None:
                ax.plot(*desired, "k--", lw=1, label="desired")
            for name, x in paths.items():
                ax.plot(*x, lw=1.3, label=name)
            _spheres(ax, obstacles, circles, labels=False)
            _equal_axes(ax, np.hstack([*paths.values(), *([] if desired is None
                                                           else [desired]),
                                       _extent(obstacles, circles)]))
            if v == 0:
                ax.legend(fontsize=7, loc="upper left")
        fig.subplots_adjust(left=0.02, right=0.98, bottom=0.05, top=0.9, wspace=0.05)
    else:
        fig, ax = _subplots(figsize=(6.5, 6))
        if desired is not None:
            ax.plot(*desired, "k--", lw=1, label="desired")
        for name, x in paths.items():
            ax.plot(*x, lw=1.3, label=name)
        _circles(ax, obstacles, circles, labels=False)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x1 [m]")
        ax.set_ylabel("x2 [m]")
        ax.set_title("end-effector paths")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
        fig.tight_layout()
    fig.savefig(out / "paths.png", dpi=120)

    names = [c.name for c in circles]
    if any(k.startswith(f"clearance.{SELF}.") for d in data.values() for k in d):
        names.append(SELF)
    fig, axes = _subplots(len(names) or 1, 1, figsize=(7, 2.6 * max(len(names), 1)),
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

    fig, ax = _subplots(figsize=(7, 3.5))
    for name, d in data.items():
        if "e[1]" in d:
            error = np.hypot.reduce([d[f"e[{i}]"] for i in range(1, k + 1)], axis=0)
            ax.semilogy(d["time"], np.maximum(error, 1e-12), lw=1.2, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|x_d - x| [m]")
    ax.set_title("tracking error")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(out / "tracking_error.png", dpi=120)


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
        fig, axes = _subplots(len(metrics), 1, figsize=(6.5, 2.2 * len(metrics)),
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
        fig, axes = _subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.8),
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
