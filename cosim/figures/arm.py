"""The arm's link points at rows of a run, from its joint angles and the arm's model: what
the figures, the report and the animation draw of the arm."""

from __future__ import annotations

import numpy as np

from selfmotion.cosim.figures.scene import Scene
from selfmotion.fmu import contract
from selfmotion.robot import ArmModel


def arm_points(data: dict[str, np.ndarray], scene: Scene, rows: np.ndarray) -> np.ndarray:
    """The link points at `rows`: rows × dimension × (segments + 1), m."""
    n = contract.joints_of(set(data))
    model = ArmModel(scene.arm)
    q = np.array([data[name][rows] for name in contract.q(n)])
    points = model.joint_points.map(len(rows))(q, model.p0).full()
    return np.stack(np.split(points, len(rows), axis=1))
