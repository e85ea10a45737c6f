"""The self-motion of a 2×3 Jacobian: its null vector (eq. 15) and a descent of h along it.

For the planar arm with a 2-D task, J has a one-dimensional null space spanned by V; n =
V/‖V‖. Gradient projection, the QP's objective and the extended Jacobian's fold hand-over
all descend h(q) (eq. 20) along n:

    −k_h ∇h / κ,   κ = max(nᵀ∇²h n, 1) (``curvature``) or κ = 1 (``none``, eq. 10),

the first a Newton step along the self-motion, so that about a minimum of h its ω² is k_h
however steep the penalties (docs/method.md, "The null gain and the step").

`PlannedSelfMotion` is the other target: a collision-free self-motion planned over the
whole path before the run (robot/self_motion.py `plan`), which the QP follows.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


def null_vector(J: ca.SX) -> ca.SX:
    """V of eq. (15) for a 2×3 J: v_i = (−1)^{i+1} det(J_i), J_i = J without column i."""
    cols = [[1, 2], [0, 2], [0, 1]]
    return ca.vertcat(*[(-1) ** i * ca.det(J[:, c]) for i, c in enumerate(cols)])


SCALINGS = ("curvature", "none")


def null_space_descent(h: ca.SX, q: ca.SX, n: ca.SX, gain: float, scaling: str,
                       curvature: ca.SX | None = None) -> ca.SX:
    """−k_h ∇h / κ (module docstring), rad/s²; n is the unit null vector; `curvature`, if
    given, replaces nᵀ∇²h n (the extended Jacobian has h″ along the self-motion at hand)."""
    if scaling not in SCALINGS:
        raise ValueError(f"unknown scaling {scaling!r}; one of {', '.join(SCALINGS)}")
    grad = ca.gradient(h, q)
    if scaling == "none":
        return -gain * grad
    if curvature is None:
        curvature = n.T @ ca.hessian(h, q)[0] @ n
    return -gain * grad / ca.fmax(curvature, 1)


SMOOTHING_SAMPLES = 25
"""Path samples of the moving average that smooths a planned self-motion."""


@dataclass(frozen=True)
class PlannedSelfMotion:
    """q_ref(t), piecewise linear through a plan smoothed over SMOOTHING_SAMPLES, held
    before its first and after its last time."""

    times: np.ndarray
    """s, uniform."""
    q: np.ndarray
    """rad, len(times)×3, continuous (unwrapped)."""

    @classmethod
    def smoothed(cls, times: np.ndarray, q: np.ndarray) -> PlannedSelfMotion:
        half = SMOOTHING_SAMPLES // 2
        padded = np.pad(q, ((half, half), (0, 0)), mode="edge")
        kernel = np.ones(SMOOTHING_SAMPLES) / SMOOTHING_SAMPLES
        smooth = np.column_stack([np.convolve(padded[:, i], kernel, mode="valid")
                                  for i in range(q.shape[1])])
        return cls(np.asarray(times, dtype=float), smooth)

    def symbolic(self, t: ca.SX) -> tuple[ca.SX, ca.SX]:
        """q_ref(t) (rad) and its rate (rad/s) as CasADi expressions of t (s)."""
        held = ca.fmin(ca.fmax(t, self.times[0]), self.times[-1])
        tv = ca.DM(self.times).T
        q_ref = ca.vertcat(*[ca.pw_lin(held, tv, ca.DM(self.q[:, i]).T) for i in range(3)])
        return q_ref, ca.jacobian(q_ref, t)
