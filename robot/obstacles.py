"""Obstacles and the anti-collision functions D_i(q), eqs. (18)–(32), in CasADi.

A protected circle (a sphere, for a spatial arm) has centre c and protected radius r
(r_b + d_s for a real obstacle, R − d_s2 for the virtual one). For link segment i from joint
point a to b, a capsule of radius r_i (0: the paper's line links),

    D_i(q) = (r + r_i)² − d_i(q)²    (eq. 28: D_i ≤ 0 ⇔ the link is outside the circle)

with d_i one of three distances (docs/method.md):

- ``smooth-segment`` (default): the segment distance with the projection parameter t clamped
  smoothly, t_s = [softplus(k·t) − softplus(k·(t − 1))]/k, k = 20: smooth Hessian;
- ``segment``: the exact distance to the segment (clamped t: the Hessian jumps);
- ``line``: the paper's eq. (27), the distance to the infinite line through the link.

The penalty P(D) = −1/D (eq. 19) is a barrier only from outside and singular at D = 0. We
use it for D ≤ −ε and continue it beyond by its second-order Taylor polynomial at −ε:

    P(D) = 1/ε + u/ε² + u²/ε³,  u = D + ε,    for D > −ε,

finite everywhere, C², increasing and convex, so inside a protected zone ∇h still points
out of it (no attraction, no division by zero). ε = 2·(r + r_i)·δ with δ = 1 mm: the barrier
is the paper's down to about 1 mm from the zone's boundary.

The clearance reported everywhere is the exact segment distance minus the protected radius
(``segment`` here; cosim/loop/recorder.py computes it every step).

A run that must keep the joint ranges adds to h a term that grows within a band next to
either bound (`joint_range_penalty`): h's minimum, which the extended Jacobian tracks and
gradient projection and the QP descend, then keeps off the bounds. The paper's task has no
ranges, and h is eq. (20) itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from selfmotion.robot.model import ArmModel

DISTANCES = ("smooth-segment", "segment", "line")
SMOOTHING = 20.0
"""k of the smooth clamp, 1 (t is dimensionless)."""
BARRIER_MARGIN = 1e-3
"""δ, m: P(D) = −1/D holds while the link is more than about δ outside the zone."""
JOINT_BAND, JOINT_WEIGHT = 0.35, 10.0
"""rad and 1: with the joint ranges kept, h grows within 20° of a bound (to 10 at it)."""


@dataclass(frozen=True)
class ProtectedCircle:
    """A protected zone; its numbers may be CasADi symbols (the elements of a compiled
    function's p, controllers/tunable.py) where expressions are built from it."""

    name: str
    center: tuple[float, ...]
    """m: two coordinates for a planar arm, three for a spatial one."""
    radius: float
    """Protected radius r, m."""
    rho: tuple[float, ...] = ()
    """Penalty weights ρ_i of the links in h(q), eq. (20), one per link (none: 0)."""


def _softplus(z: ca.SX) -> ca.SX:
    # log(1 + e^z) without overflow for large z.
    return ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z)))


def squared_distance(c: ca.SX | ca.DM, a: ca.SX | ca.DM, b: ca.SX | ca.DM,
                     distance: str = "smooth-segment") -> ca.SX:
    """d² from point c to the link from a to b, m²."""
    if distance not in DISTANCES:
        raise ValueError(f"unknown distance {distance!r}; one of {', '.join(DISTANCES)}")
    ab = b - a
    t = ca.dot(c - a, ab) / ca.dot(ab, ab)
    if distance == "segment":
        t = ca.fmin(ca.fmax(t, 0), 1)
    elif distance == "smooth-segment":
        t = (_softplus(SMOOTHING * t) - _softplus(SMOOTHING * (t - 1))) / SMOOTHING
    r = c - (a + t * ab)
    return ca.dot(r, r)


def anti_collision(model: ArmModel, circle: ProtectedCircle, distance: str = "smooth-segment",
                   p: ca.DM | None = None) -> ca.SX:
    """[D_1, …, D_s](q) for the s link segments, eq. (28), m²."""
    points = model.joint_points(model.q, model.p0 if p is None else p)
    c = ca.vertcat(*circle.center)
    radii = model.params.radii
    return ca.vertcat(*[(circle.radius + radii[i] if radii[i] else circle.radius)**2
                        - squared_distance(c, points[:, i], points[:, i + 1], distance)
                        for i in range(model.params.segments)])


def penalty(D: ca.SX, eps: float | ca.SX) -> ca.SX:
    """P(D) = −1/D for D ≤ −ε, its C² Taylor continuation beyond (module docstring)."""
    u = D + eps
    outside = -1 / ca.fmin(D, -eps)
    inside = 1 / eps + u / eps**2 + u**2 / eps**3
    return ca.if_else(D < -eps, outside, inside)


def joint_range_penalty(q: ca.SX, limits: np.ndarray, band: float = JOINT_BAND,
                        weight: float = JOINT_WEIGHT) -> ca.SX:
    """Σ_i weight·(depth_i/band)², depth_i how far q_i is inside the band (rad) next to
    either bound of its range (`limits`, n×2, rad); 0 elsewhere."""
    lo, hi = ca.DM(limits[:, 0] + band), ca.DM(limits[:, 1] - band)
    depth = ca.fmax(q - hi, 0) + ca.fmax(lo - q, 0)
    return weight * ca.sumsqr(depth / band)


def objective(model: ArmModel, circles: list[ProtectedCircle],
              distance: str = "smooth-segment", joint_ranges: np.ndarray | None = None
              ) -> ca.SX:
    """h(q) = ½qᵀq + Σ_j Σ_i ρ_ji · P(D_ji)  (eqs. 18–20), P as in `penalty`; with
    `joint_ranges` (n×2, rad: a run that must keep them), + `joint_range_penalty`."""
    q = model.q
    h = 0.5 * ca.dot(q, q)
    for circle in circles:
        D = anti_collision(model, circle, distance)
        if not circle.rho:
            continue
        if len(circle.rho) != model.params.segments:
            raise ValueError(f"zone '{circle.name}': rho has {len(circle.rho)} entries, the "
                             f"arm has {model.params.segments} links")
        radii = model.params.radii
        eps = (2 * circle.radius * BARRIER_MARGIN if not radii.any() else
               ca.vertcat(*[2 * (circle.radius + r) * BARRIER_MARGIN for r in radii]))
        h += ca.dot(ca.vertcat(*circle.rho), penalty(D, eps))
    if joint_ranges is not None:
        h += joint_range_penalty(q, joint_ranges)
    return h
