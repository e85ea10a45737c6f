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

Self-collision (`ArmParameters.self_collision`): two link segments' capsules, of radii r_i
and r_j, are kept apart like a link and a zone, by

    D_ij(q) = (r_i + r_j + d_self)² − d_ij(q)²    (D_ij ≤ 0 ⇔ the capsules are d_self apart)

d_ij the distance between the two segments (`segment_squared_distance`: both projection
parameters clamped, smoothly for ``smooth-segment``), d_self = SELF_SAFETY; h adds
SELF_RHO · P(D_ij) for each pair.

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
SELF_SAFETY = 0.01
"""d_self, m: the gap kept between two capsules of the same arm (the clearance reported is
the gap's excess over it)."""
TINY = 1e-18
"""m²: a segment's squared length below which it is a point."""
SELF_RHO = 1e-3
"""ρ of each self-collision pair in h(q), the paper's ρ1 of its hand link (§IV)."""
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


def _clamp(t: ca.SX, distance: str) -> ca.SX:
    """A segment's projection parameter clamped to [0, 1] (smoothly for smooth-segment)."""
    if distance == "smooth-segment":
        return (_softplus(SMOOTHING * t) - _softplus(SMOOTHING * (t - 1))) / SMOOTHING
    return ca.fmin(ca.fmax(t, 0), 1)


def segment_squared_distance(a1: ca.SX | ca.DM, b1: ca.SX | ca.DM, a2: ca.SX | ca.DM,
                             b2: ca.SX | ca.DM, distance: str = "smooth-segment") -> ca.SX:
    """d² between the segments a1–b1 and a2–b2, m² (``segment``: exact; ``smooth-segment``:
    the same steps with the smooth clamp). The closest points' parameters s (on the first)
    and t: s from the lines' closest points, clamped; t the best for that s, clamped; s the
    best for that t, clamped (C. Ericson, Real-Time Collision Detection, 2005, §5.1.9; exact
    with hard clamps). Parallel segments take s from the start of the first; a segment of
    no length is its point."""
    if distance not in ("smooth-segment", "segment"):
        raise ValueError(f"a segment pair's distance is 'smooth-segment' or 'segment', got "
                         f"{distance!r}")
    u, v, w = b1 - a1, b2 - a2, a1 - a2
    a, b, c = ca.dot(u, u), ca.dot(u, v), ca.dot(v, v)
    d, e = ca.dot(u, w), ca.dot(v, w)
    denominator = a * c - b * b  # ≥ 0, 0 for parallel segments
    parallel = denominator <= 1e-12 * a * c
    s = _clamp(ca.if_else(parallel, 0, (b * e - c * d) / ca.if_else(parallel, 1, denominator)),
               distance)
    t = _clamp((b * s + e) / ca.fmax(c, TINY), distance)  # c = 0: v = 0, b = e = 0, t = 0
    s = _clamp((b * t - d) / ca.fmax(a, TINY), distance)
    r = w + s * u - t * v
    return ca.dot(r, r)


def self_collision(model: ArmModel, distance: str = "smooth-segment", margin: float = 0.0,
                   p: ca.DM | None = None) -> ca.SX:
    """[D_ij](q) of the arm's self-collision pairs (module docstring), each pair's gap grown
    by `margin`, m² (empty when the arm has none)."""
    points = model.joint_points(model.q, model.p0 if p is None else p)
    radii = model.params.radii
    return ca.vertcat(*[(radii[i] + radii[j] + SELF_SAFETY + margin)**2
                        - segment_squared_distance(points[:, i], points[:, i + 1],
                                                   points[:, j], points[:, j + 1], distance)
                        for i, j in model.params.self_collision])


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
    """h(q) = ½qᵀq + Σ_j Σ_i ρ_ji · P(D_ji)  (eqs. 18–20), P as in `penalty`; + SELF_RHO ·
    Σ P(D_ij) over the arm's self-collision pairs; with `joint_ranges` (n×2, rad: a run that
    must keep them), + `joint_range_penalty`."""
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
    pairs = model.params.self_collision
    if pairs:
        radii = model.params.radii
        eps = ca.vertcat(*[2 * (radii[i] + radii[j] + SELF_SAFETY) * BARRIER_MARGIN
                           for i, j in pairs])
        h += SELF_RHO * ca.sum1(penalty(self_collision(model, pair_distance(distance)), eps))
    if joint_ranges is not None:
        h += joint_range_penalty(q, joint_ranges)
    return h


def pair_distance(distance: str) -> str:
    """A segment pair's distance for h's `distance` (``line``: the paper's lines meet only
    in the plane; between two links the segments' distance is the one that means contact)."""
    return "segment" if distance == "line" else distance
