"""What a run's figures draw besides its results: the task and the arm
(cosim/figures/plots.py).

Plain data, so that the figures' process (cosim/figures/plotter.py) imports nothing of the
master.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from selfmotion.robot.parameters import ArmParameters


class Zone(NamedTuple):
    """A circle (a sphere, on a spatial arm) of the task: a real obstacle's body (its
    protected zone is `radius` + `margin`) or a protected zone (`margin` 0), m."""

    name: str
    center: tuple[float, ...]
    radius: float
    margin: float = 0.0


@dataclass(frozen=True)
class Scene:
    """What a run's figures draw besides its results: the task and the arm."""

    title: str
    controller: str
    obstacles: tuple[Zone, ...]
    """The real obstacles: body r_b and protected zone r_b + d_s (`margin`), m."""
    circles: tuple[Zone, ...]
    """Every protected zone (the clearance columns are named after them)."""
    link_names: tuple[str, ...]
    arm: ArmParameters
    """The arm drawn (its joint points from its model)."""
    arm_every: int
    """Draw the arm every this many rows."""
    figures: tuple[str, ...] = ("trajectory", "torques", "tracking_error", "clearance")
    """The PNGs to draw (cosim/figures/plots.py `FIGURES`; none: output.plots = false)."""
    report: bool = True
    """Whether to write report.html (cosim/figures/report.py; output.report)."""
    animation: str | None = None
    """"gif" or "mp4": animation.<it> (cosim/figures/animation.py; output.animation)."""
