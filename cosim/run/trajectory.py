"""The desired trajectory, eq. (6): a half-circle run by a bang-bang law α(t)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

SWITCH_TOLERANCE = 1e-9
"""Relative: how far before a switch of the bang-bang law a time counts as past it."""


@dataclass(frozen=True)
class HalfCircle:
    """x_d = c + R·(cos α, sin α), α from π/2 (top) anticlockwise to 3π/2 (bottom).

    α(t) is bang-bang over the duration T: α̈ = +a on [0, T/2), −a on [T/2, T], with
    a = 4π/T², so α̇(0) = α̇(T) = 0 and position, velocity and acceleration are consistent.
    Before 0 and after T the end points are held.
    """

    radius: float
    """R, m."""
    center: tuple[float, float]
    """(x10, x20), m."""
    duration: float
    """T, s."""

    @property
    def angular_acceleration(self) -> float:
        return 4.0 * math.pi / self.duration**2

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_d, ẋ_d, ẍ_d at t, eq. (6): `symbolic` evaluated (one law, in the loop and out)."""
        x, xd, xdd = _numeric(self.radius, tuple(self.center), self.duration)(float(t))
        return x.full().ravel(), xd.full().ravel(), xdd.full().ravel()

    def positions(self, times: np.ndarray) -> np.ndarray:
        """x_d at each of K times (s): K×2, m, in one call of `symbolic` mapped over them."""
        times = np.asarray(times, dtype=float)
        return _numeric(self.radius, tuple(self.center), self.duration).map(len(times))(
            times[None, :])[0].full().T

    def symbolic(self, t: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """x_d, ẋ_d, ẍ_d as CasADi expressions of t (s): m, m/s, m/s².

        ẍ_d switches at T/2 and T; a time within SWITCH_TOLERANCE·T before a switch counts
        as past it, so that a sample at the switch takes the same side however its time was
        rounded (a tool that adds up h, as OMSimulator does, lands a few ulps off k·h)."""
        a, T = self.angular_acceleration, self.duration
        half, end = T / 2 * (1 - SWITCH_TOLERANCE), T * (1 - SWITCH_TOLERANCE)
        s = T - t
        alpha = ca.if_else(t < 0, math.pi / 2, ca.if_else(
            t < half, math.pi / 2 + 0.5 * a * t * t, ca.if_else(
                t < end, 1.5 * math.pi - 0.5 * a * s * s, 1.5 * math.pi)))
        rate = ca.if_else(t < 0, 0, ca.if_else(t < half, a * t, ca.if_else(t < end, a * s, 0)))
        accel = ca.if_else(t < 0, 0, ca.if_else(t < half, a, ca.if_else(t < end, -a, 0)))
        c, sn, R = ca.cos(alpha), ca.sin(alpha), self.radius
        x = ca.vertcat(self.center[0] + R * c, self.center[1] + R * sn)
        xd = ca.vertcat(-rate * R * sn, rate * R * c)
        xdd = ca.vertcat(-accel * R * sn - rate * rate * R * c,
                         accel * R * c - rate * rate * R * sn)
        return x, xd, xdd


@functools.cache
def _numeric(radius: float, center: tuple[float, float], duration: float) -> ca.Function:
    t = ca.SX.sym("t")
    return ca.Function("half_circle", [t], list(HalfCircle(radius, center, duration).symbolic(t)))
