"""Gradient projection, eqs. (9)–(10), at acceleration level inside computed torque.

q̈ = J⁺ (w − J̇q̇) + (I − J⁺J) (−k_h ∇h / κ − k_d q̇),   τ = A q̈ + Q,

the pseudo-inverse law plus a null-space term that descends h(q) (eq. 20) and damps the
self-motion. k_h (1/s²) and k_d (1/s) set how fast the self-motion follows −∇h.

κ = 1 is eq. (10) as printed (``scaling = "none"``). Near an obstacle the penalties make
h steep: the curvature of h along the self-motion, nᵀ∇²h n (n the unit null vector of
J; with r = n − 2 > 1 null directions, controllers/self_motion.py), reaches 1e4–1e6, the
self-motion's ω² = k_h·nᵀ∇²h n with it, and the sampled loop is unstable at any usual h.
With ``scaling = "curvature"`` (the default), κ = max(nᵀ∇²h n, 1): a Newton step along the
self-motion, so that about a minimum of h its ω² is k_h however steep the penalties (½qᵀq
alone has curvature 1: far from the zones both agree).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from selfmotion.controllers.law import CompiledLaw, Reference, TaskSpace
from selfmotion.controllers.law_fmu import export_law
from selfmotion.controllers.pseudo_inverse import pseudo_inverse
from selfmotion.controllers.registry import ControllerType
from selfmotion.controllers.self_motion import (
    SCALINGS,
    null_basis,
    null_space_descent,
    orthonormal,
)
from selfmotion.controllers.settings import DAMPING, STIFFNESS, nonnegative, one_of
from selfmotion.controllers.tunable import Tunables
from selfmotion.robot import ArmModel
from selfmotion.robot.obstacles import ProtectedCircle, objective


@dataclass(frozen=True)
class GradientProjectionSettings:
    """[gradient_projection]: the self-motion of eq. (10)."""

    null_gain: float = nonnegative(400.0, STIFFNESS, "1/s²")
    """k_h of the null-space descent of h, 1/s²."""
    null_damping: float = nonnegative(40.0, DAMPING, "1/s")
    """k_d of the self-motion damping, 1/s."""
    null_gain_scaling: str = "curvature"
    """``curvature`` divides k_h∇h by the curvature of h along the self-motion (at least 1),
    ``none`` is eq. (10) as printed."""

    def __post_init__(self) -> None:
        one_of(self.null_gain_scaling, SCALINGS, "null_gain_scaling")


class GradientProjection(CompiledLaw):
    controls_self_motion = True
    diagnostic_names: tuple[str, ...] = ("h",)

    def __init__(self, model: ArmModel, reference: Reference, kp: float, kv: float,
                 circles: list[ProtectedCircle], distance: str, null_gain: float,
                 null_damping: float, scaling: str = "curvature",
                 keep_ranges: bool = False) -> None:
        self.model, self.tunables = model, Tunables()
        t = self.tunables
        self.symbols = (t.scalar("controller.kp", kp), t.scalar("controller.kv", kv),
                      t.scalar("gradient_projection.null_gain", null_gain),
                      t.scalar("gradient_projection.null_damping", null_damping))
        self.circles = t.circles(circles)
        self.distance, self.scaling, self.keep_ranges = distance, scaling, keep_ranges
        """`keep_ranges`: h keeps off the joint ranges (robot/obstacles.py `objective`)."""
        super().__init__("gradient_projection_law",
                         (model.params, distance, scaling, keep_ranges), reference)

    def build(self) -> ca.Function:
        model, distance, scaling = self.model, self.distance, self.scaling
        kp, kv, null_gain, null_damping = self.symbols
        task = TaskSpace(model)
        h = objective(model, self.circles, distance,
                      model.params.free_joint_limits if self.keep_ranges else None)
        J_pinv = pseudo_inverse(task.J)
        null = ca.SX.eye(model.n) - J_pinv @ task.J
        N = orthonormal(null_basis(task.J, model.params.redundant()))
        descent = null_space_descent(h, model.q, N, null_gain, scaling)
        z = descent - null_damping * model.qd  # eq. (10)
        qdd = J_pinv @ (task.w(kp, kv) - task.jdot_qdot) + null @ z  # eq. (9)
        return task.function("gradient_projection_law", self.tunables.symbol, task.torque(qdd),
                             h)


def stable_null_gains(h: float, damping: float) -> tuple[float, float]:
    """(largest k_d, largest k_h at that k_d) that keep s̈ = −k_h s − k_d ṡ, sampled at h
    (s) with zero-order hold and the state of the same instant (Gauss-Seidel), stable:
    the closed loop's z² − (2 − k_d h − k_h h²/2) z + 1 − k_d h + k_h h²/2 has its roots in
    the unit circle iff k_d h < 2 and k_h h < 2 k_d (Jury)."""
    return 2 / h, 2 * damping / h


def null_gain_hint(gains: Any, settings: GradientProjectionSettings, h: float) -> str:  # noqa: ANN401
    """For a refused loop: when the null-space gains leave the sampled self-motion unstable
    at the step h (s), which gains would not; else ""."""
    s = settings
    max_damping, max_gain = stable_null_gains(h, s.null_damping)
    if s.null_damping < max_damping and s.null_gain < max_gain:
        return ""
    if s.null_damping >= max_damping:
        return (f"; gradient_projection.null_damping = {s.null_damping:g} 1/s needs h < "
                f"{2 / s.null_damping:.3g} s: below {max_damping:.4g} 1/s it would be "
                "stable")
    scaling = "" if s.null_gain_scaling == "curvature" else \
        " (with gradient_projection.null_gain_scaling = \"curvature\": eq. (10) as " \
        "printed also multiplies it by the curvature of h)"
    return (f"; gradient_projection.null_gain = {s.null_gain:g} 1/s² at h = {h:g} s: below "
            f"{max_gain:.4g} 1/s² (2·null_damping/h) the self-motion would be stable{scaling}")


CONTROLLER = ControllerType(
    "gradient-projection", "the pseudo-inverse law plus a null-space descent of h, eqs. (9)-(10)",
    lambda c: GradientProjection(c.model, c.reference, c.gains.kp, c.gains.damping, c.circles,
                                 c.gains.distance, c.settings.null_gain,
                                 c.settings.null_damping, c.settings.null_gain_scaling,
                                 c.keep_ranges),
    order=2, section="gradient_projection", settings=GradientProjectionSettings,
    formerly={k: k for k in ("null_gain", "null_damping", "null_gain_scaling")},
    hint=null_gain_hint, export=export_law,
)
