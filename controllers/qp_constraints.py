"""The QP controller's constraints: each a small class whose `rows(model)` contributes
lower ≤ G q̈ ≤ upper rows in q̈ (rad/s²), soft (with a named slack) or hard.

- `ObstacleBarrier`: D̈ + k1 Ḋ + k0 D ≤ 0 for every link and one protected circle, the
  second-order barrier of D_ij ≤ 0 (eq. 28), normalised by ‖∇D_ij‖ (soft);
- `SelfCollisionBarrier`: the same barrier for each of the arm's self-collision pairs
  (robot/obstacles.py `self_collision`; soft);
- `JointLimits`: the joint position and rate barriers (soft);
- `TorqueLimits`: τ_min ≤ A q̈ + Q ≤ τ_max (hard).

A new limit is one more such class, added to the list the controller hands its `QPProblem`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

from selfmotion.robot import ArmModel
from selfmotion.robot.obstacles import (
    ProtectedCircle,
    anti_collision,
    pair_distance,
    self_collision,
)


@dataclass
class Rows:
    """lower ≤ G q̈ (+ slack) ≤ upper; `lower` is None for rows bounded above only.
    `slack` names the slack of soft rows (rows of one name share one slack column, which
    the QP's assembly allocates in the order the names come), None for hard rows."""

    G: ca.SX
    lower: ca.SX | None
    upper: ca.SX
    slack: str | None


class Constraint(Protocol):
    """What the QP's assembly takes: a class that contributes rows."""

    def rows(self, model: ArmModel) -> Rows: ...


def barrier(model: ArmModel, D: ca.SX, k0: float | ca.SX, k1: float | ca.SX) -> Rows:
    """D̈ + k1 Ḋ + k0 D ≤ 0 in q̈ for each entry of D(q) (soft, slack "obstacles"), each row
    normalised by ‖∇D_i‖."""
    q, qd = model.q, model.qd
    grad = ca.jacobian(D, q)  # row i = ∇D_i
    curvature = ca.jtimes(grad @ qd, q, qd)  # q̇ᵀ∇²D_i q̇
    rhs = -curvature - k1 * (grad @ qd) - k0 * D
    scale = 1 / (ca.sqrt(ca.sum2(grad * grad)) + 1e-9)
    return Rows(scale * grad, None, scale * rhs, "obstacles")


class ObstacleBarrier:
    """D̈ + k1 Ḋ + k0 D ≤ 0 for every link and one protected circle (soft), the circle
    grown by `margin` (m) so that sampling and solver tolerance stay on the safe side."""

    def __init__(self, circle: ProtectedCircle, distance: str, k0: float, k1: float,
                 margin: float = 0.0) -> None:
        self.circle = dataclasses.replace(circle, radius=circle.radius + margin)
        self.distance, self.k0, self.k1 = distance, k0, k1

    def rows(self, model: ArmModel) -> Rows:
        return barrier(model, anti_collision(model, self.circle, self.distance), self.k0,
                       self.k1)


class SelfCollisionBarrier:
    """D̈ + k1 Ḋ + k0 D ≤ 0 for each of the arm's self-collision pairs (soft), each pair's
    gap grown by `margin` (m), as `ObstacleBarrier`'s zones."""

    def __init__(self, distance: str, k0: float, k1: float, margin: float = 0.0) -> None:
        self.distance, self.k0, self.k1, self.margin = pair_distance(distance), k0, k1, margin

    def rows(self, model: ArmModel) -> Rows:
        return barrier(model, self_collision(model, self.distance, self.margin), self.k0,
                       self.k1)


class JointLimits:
    """Position barriers q̈ + k1 q̇ + k0 (q − q_max) ≤ 0 (and the lower one) and rate
    barriers q̈ ≤ g (q̇_max − q̇) (and the lower one), combined per joint (soft)."""

    def __init__(self, limits: np.ndarray, max_rate: float, k0: float, k1: float,
                 gain: float) -> None:
        self.limits, self.max_rate, self.k0, self.k1, self.gain = limits, max_rate, k0, k1, gain

    def rows(self, model: ArmModel) -> Rows:
        q, qd = model.q, model.qd
        lo, hi = ca.DM(self.limits[:, 0]), ca.DM(self.limits[:, 1])
        upper = ca.fmin(-self.k1 * qd - self.k0 * (q - hi), self.gain * (self.max_rate - qd))
        lower = ca.fmax(-self.k1 * qd - self.k0 * (q - lo), self.gain * (-self.max_rate - qd))
        return Rows(ca.SX.eye(model.n), lower, upper, "joints")


class TorqueLimits:
    """τ_min ≤ A q̈ + Q ≤ τ_max (hard), τ_max shrunk by `margin` (relative) so that the
    solver's tolerance cannot take the applied torque past the limit."""

    def __init__(self, tau_max: ca.SX, margin: float = 1e-5) -> None:
        self.tau_max = tau_max * (1 - margin)

    def rows(self, model: ArmModel) -> Rows:
        p = ca.DM(model.p0)
        A, Q = model.inertia(model.q, p), model.bias(model.q, model.qd, p)
        return Rows(A, -self.tau_max - Q, self.tau_max - Q, None)
