"""What a run's figures draw besides its results: the task and the arm (cosim/plots.py)."""

from __future__ import annotations

from dataclasses import dataclass

from selfmotion.cosim.config import ObstacleConfig
from selfmotion.robot import ArmParameters
from selfmotion.robot.obstacles import ProtectedCircle


@dataclass(frozen=True)
class Scene:
    """What a run's figures draw besides its results: the task and the arm."""

    title: str
    controller: str
    obstacles: tuple[ObstacleConfig, ...]
    """The real obstacles: body r_b and protected zone r_b + d_s, m."""
    circles: list[ProtectedCircle]
    """Every protected zone (the clearance columns are named after them)."""
    link_names: tuple[str, ...]
    arm: ArmParameters
    """The arm drawn (its joint points from its model)."""
    arm_every: int
    """Draw the arm every this many rows."""
