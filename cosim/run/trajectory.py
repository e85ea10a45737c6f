"""The desired trajectory, eq. (6): a half-circle run by a bang-bang law α(t), in the plane
of a planar arm or in any plane in 3-D."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

SWITCH_TOLERANCE = 1e-9
"""Relative: how far before a switch of the bang-bang law a time counts as past it."""


@dataclass(frozen=True)
class HalfCircle:
    """x_d = c + R·(cos α, sin α), α from π/2 (top) anticlockwise to 3π/2 (bottom).

    In 3-D (a centre of three coordinates): x_d = c + R·(cos α·u + sin α·v), v the unit
    `start` direction (made orthogonal to the normal), u = v × n̂: from c + R·v through
    c − R·u to c − R·v, anticlockwise about n̂. The planar case is n̂ = e3, v = e2.

    α(t) is bang-bang over the duration T: α̈ = +a on [0, T/2), −a on [T/2, T], with
    a = 4π/T², so α̇(0) = α̇(T) = 0 and position, velocity and acceleration are consistent.
    Before 0 and after T the end points are held.
    """

    radius: float
    """R, m."""
    center: tuple[float, ...]
    """(x10, x20) of a planar task, (x, y, z) of a spatial one, m."""
    duration: float
    """T, s."""
    normal: tuple[float, ...] = ()
    """A 3-D circle's plane normal n (any length; none in 2-D)."""
    start: tuple[float, ...] = ()
    """A 3-D circle's direction from its centre to its start point (any length, not along
    n; none in 2-D)."""

    def __post_init__(self) -> None:
        if len(self.center) == 3 and (len(self.normal), len(self.start)) != (3, 3):
            raise ValueError("a half-circle in 3-D needs its plane's normal and its start "
                             "direction (three coordinates each)")
        if len(self.center) == 2 and (self.normal or self.start):
            raise ValueError("a planar half-circle has no normal or start direction")

    @classmethod
    def of(cls, section: Any, spatial: bool) -> HalfCircle:  # noqa: ANN401
        """The half-circle of a config's [trajectory] (cosim/config), in 3-D in its plane."""
        normal, start = section.plane if spatial else ((), ())
        return cls(section.radius, tuple(section.center), section.duration, tuple(normal),
                   tuple(start))

    @property
    def dimension(self) -> int:
        """Coordinates of x_d: 2 or 3."""
        return len(self.center)

    def point(self, alpha: float) -> np.ndarray:
        """The circle's point at the angle α (rad), m."""
        if len(self.center) == 2:
            return np.array([self.center[0] + self.radius * math.cos(alpha),
                             self.center[1] + self.radius * math.sin(alpha)])
        u, v = (np.asarray(w, dtype=float).ravel() for w in self.axes())
        return np.asarray(self.center) + self.radius * (math.cos(alpha) * u
                                                        + math.sin(alpha) * v)

    @property
    def angular_acceleration(self) -> float:
        return 4.0 * math.pi / self.duration**2

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_d, ẋ_d, ẍ_d at t, eq. (6): `symbolic` evaluated (one law, in the loop and out)."""
        x, xd, xdd = _numeric(self)(float(t))
        return x.full().ravel(), xd.full().ravel(), xdd.full().ravel()

    def positions(self, times: np.ndarray) -> np.ndarray:
        """x_d at each of K times (s): K×k, m, in one call of `symbolic` mapped over them."""
        times = np.asarray(times, dtype=float)
        return _numeric(self).map(len(times))(times[None, :])[0].full().T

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
        if len(self.center) == 2:
            x = ca.vertcat(self.center[0] + R * c, self.center[1] + R * sn)
            xd = ca.vertcat(-rate * R * sn, rate * R * c)
            xdd = ca.vertcat(-accel * R * sn - rate * rate * R * c,
                             accel * R * c - rate * rate * R * sn)
            return x, xd, xdd
        u, v = self.axes()
        center = ca.vertcat(*self.center)
        return (center + R * c * u + R * sn * v, -rate * R * sn * u + rate * R * c * v,
                (-accel * R * sn - rate * rate * R * c) * u
                + (accel * R * c - rate * rate * R * sn) * v)

    def axes(self) -> tuple[Any, Any]:
        """u, v of a 3-D circle (the class docstring), of its numbers or their symbols."""
        normal, start = ca.vertcat(*self.normal), ca.vertcat(*self.start)
        normal = normal / ca.norm_2(normal)
        v = start - ca.dot(start, normal) * normal
        v = v / ca.norm_2(v)
        return ca.cross(v, normal), v


@functools.cache
def _numeric(path: HalfCircle) -> ca.Function:
    t = ca.SX.sym("t")
    return ca.Function("half_circle", [t], list(path.symbolic(t)))
