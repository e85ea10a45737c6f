"""animation.gif (or animation.mp4): the arm, the zones and the path along the run at a
fixed frame rate, for slides and READMEs (`output.animation`), written by matplotlib's
animation writers: Pillow's GIF, or ffmpeg's MP4 where ffmpeg is on the PATH.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from matplotlib.animation import FFMpegWriter, PillowWriter

from selfmotion.cosim.figures.arm import arm_points
from selfmotion.cosim.figures.plots import (
    _circles,
    _equal_axes,
    _extent,
    _spheres,
    _subplots,
    _views,
)
from selfmotion.cosim.figures.scene import Scene
from selfmotion.cosim.output.results import read_results

FPS = 25
"""Frames per second of the file, one per 1/FPS s of simulated time: real time."""
MAX_FRAMES = 250
"""A longer run is shown faster (10 s of file at most)."""
FORMATS = ("gif", "mp4")


def animate_run(out: Path, scene: Scene) -> Path:
    """Writes out/animation.<scene.animation> from the run's rows; returns its path."""
    kind = scene.animation
    if kind not in FORMATS:
        raise ValueError(f"output.animation: {kind!r}, one of {', '.join(FORMATS)}")
    if kind == "mp4" and shutil.which("ffmpeg") is None:
        raise RuntimeError("output.animation = \"mp4\" needs ffmpeg on the PATH (none here); "
                           "\"gif\" needs nothing")
    data = read_results(out)
    columns = [c for c in data if c.startswith(("q[", "x[", "xd["))]
    finite = np.all(np.isfinite(np.array([data[c] for c in columns])), axis=0)
    last = int(np.argmin(finite)) - 1 if not finite.all() else len(finite) - 1
    if last < 0:
        raise ValueError("no row of finite joint angles to draw")
    time = data["time"][:last + 1]  # a diverged run: up to its last finite row
    count = min(MAX_FRAMES, max(2, int(time[-1] * FPS) + 1))
    rows = np.unique(np.searchsorted(time, np.linspace(time[0], time[-1], count)).clip(
        0, len(time) - 1))
    arms = arm_points(data, scene, rows)
    spatial = scene.arm.spatial
    dims = 3 if spatial else 2
    desired = np.array([data[f"xd[{k + 1}]"][:last + 1] for k in range(dims)])
    actual = np.array([data[f"x[{k + 1}]"][:last + 1] for k in range(dims)])
    if spatial:
        fig, axes = _views(f"{scene.title} ({scene.controller})")
        for k, ax in enumerate(axes):
            _spheres(ax, scene.obstacles, scene.circles, labels=k == 0)
            _equal_axes(ax, np.hstack([np.zeros((3, 1)), *arms, desired,
                                       _extent(scene.obstacles, scene.circles)]))
    else:
        fig, ax = _subplots(figsize=(6, 5.5))
        axes = [ax]
        _circles(ax, scene.obstacles, scene.circles)
        points = np.hstack([*arms, desired, _extent(scene.obstacles, scene.circles, 2)])
        ax.set_xlim(points[0].min() - 0.05, points[0].max() + 0.05)
        ax.set_ylim(points[1].min() - 0.05, points[1].max() + 0.05)
        ax.set_aspect("equal")
        ax.set_title(f"{scene.title} ({scene.controller})", fontsize=10)
    lines = []
    for ax in axes:
        ax.plot(*desired, "k--", lw=1)
        trace, = ax.plot(*actual[:, :1], color="tab:orange", lw=1.5)
        arm, = ax.plot(*arms[0], "-o", color="tab:blue", lw=2.5, ms=4)
        lines.append((trace, arm))
    stamp = fig.text(0.02, 0.02, "", fontsize=9)
    writer = PillowWriter(fps=FPS) if kind == "gif" else FFMpegWriter(fps=FPS)
    path = out / f"animation.{kind}"
    with writer.saving(fig, str(path), dpi=80):
        for i, row in enumerate(rows):
            for trace, arm in lines:
                points = arms[i]
                so_far = actual[:, :row + 1]
                if spatial:
                    trace.set_data_3d(*so_far)
                    arm.set_data_3d(*points)
                else:
                    trace.set_data(*so_far)
                    arm.set_data(*points)
            stamp.set_text(f"t = {time[row]:.2f} s")
            writer.grab_frame()
    return path
