"""The self-motion of an m×n Jacobian: its null basis (eqs. 12, 15) and a descent of h in it.

For an arm with an m-dimensional task (m = 2 planar, 3 for a spatial tool point), J has an
r = n − m dimensional null space spanned by the columns of V (`null_basis`);
N = `orthonormal(V)` (n = V/‖V‖ when r = 1). Gradient projection, the QP's objective and
the extended Jacobian's fold hand-over all descend h(q) (eq. 20) in the null space:

    −k_h ∇h / κ,   κ = max(c, 1) (``curvature``) or κ = 1 (``none``, eq. 10),

c the curvature of h along the self-motion, nᵀ∇²h n: a Newton step along the self-motion,
so that about a minimum of h its ω² is k_h however steep the penalties (docs/method.md,
"The null gain and the step"). For r > 1 each column n_k of N is scaled by its own
curvature (a diagonal Newton step in the null space): −k_h Σ_k n_k (n_kᵀ∇h) / κ_k; only
this null-space part of the descent acts.

`PlannedSelfMotion` is the other target: a collision-free self-motion planned over the
whole path before the run (robot/self_motion.py `plan`), which the QP follows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from selfmotion.controllers.tunable import Tunables


def null_basis(J: ca.SX, redundant: tuple[int, ...] = ()) -> ca.SX:
    """V (n×r) of eq. (12) for an m×n J, column k eq. (15) generalised on J's m columns of
    the other joints and the column of redundant joint k (`redundant`, r of them; default
    m, …, n − 1): v_i = (−1)^i det(J_i) there, J_i those m + 1 columns without the i-th of
    them, 0 elsewhere (m = 2, n = 3: eq. 15 itself; its J v = 0 is the expansion of a
    determinant with a repeated row). The columns are independent where the m×m minor of
    the other joints is not singular; where it is without J being singular (for m = 2,
    n ≥ 4: the tool point on the line through the shoulder and the elbow) they degenerate
    (the extended Jacobian's margin falls there; the QP and gradient projection project
    with I − J⁺J). `ArmParameters.redundant_joints` picks the joints so that the others
    position the tool by themselves (the Panda's joint 3, its elbow's swing, first)."""
    m, n = J.shape
    redundant = redundant or tuple(range(m, n))
    others = [j for j in range(n) if j not in redundant]
    columns = []
    for k in redundant:
        chosen = [*others, k]
        v = ca.SX.zeros(n)
        for i, drop in enumerate(chosen):
            v[drop] = (-1) ** i * ca.det(J[:, [c for c in chosen if c != drop]])
        columns.append(v)
    return ca.horzcat(*columns)


def orthonormal(V: ca.SX) -> ca.SX:
    """The columns of V made orthonormal by Gram–Schmidt (r = 1: V/‖V‖)."""
    columns: list[ca.SX] = []
    for k in range(V.shape[1]):
        v = V[:, k]
        for u in columns:
            v = v - ca.dot(u, v) * u
        columns.append(v / ca.norm_2(v))
    return ca.horzcat(*columns)


SCALINGS = ("curvature", "none")


def null_space_descent(h: ca.SX, q: ca.SX, N: ca.SX, gain: float | ca.SX, scaling: str,
                       curvature: ca.SX | None = None) -> ca.SX:
    """−k_h ∇h / κ (module docstring), rad/s²; N (n×r) is an orthonormal null basis;
    `curvature`, if given, replaces c (the extended Jacobian has h″ along the self-motion
    at hand)."""
    if scaling not in SCALINGS:
        raise ValueError(f"unknown scaling {scaling!r}; one of {', '.join(SCALINGS)}")
    grad = ca.gradient(h, q)
    if scaling == "none":
        return -gain * grad
    if N.shape[1] > 1:  # each direction of the null basis scaled by its own curvature
        H = ca.hessian(h, q)[0]
        steps = [ca.dot(N[:, k], grad) / ca.fmax(N[:, k].T @ H @ N[:, k], 1)
                 for k in range(N.shape[1])]
        return -gain * N @ ca.vertcat(*steps)
    if curvature is None:
        curvature = N.T @ ca.hessian(h, q)[0] @ N
    return -gain * grad / ca.fmax(curvature, 1)


START_FADE = 0.3
"""s: the offset between a smoothed plan's start and the run's fades over this (twice the
moving average's half width on a plan of 201 samples over 2.5 s)."""
SMOOTHING_SAMPLES = 25
"""Path samples of the moving average that smooths a planned self-motion."""


PLAN_PARAMETERS = {"plan.t": ("s", "time of sample {k} of the planned self-motion"),
                   "plan.q": ("rad", "q{j} at sample {k} of the planned self-motion"),
                   "plan.qd": ("rad/s", "rate of q{j} at sample {k} of the planned self-motion")}
"""The plan's elements of p (`PlannedSelfMotion.tunable`): (unit, description)."""


def plan_parameter(name: str) -> tuple[str, str] | None:
    """(unit, description) of an element of the plan in p, e.g. ``plan.q[12,3]`` (None:
    not the plan's): an FMU parameter, fixed, planned from the exported task (a tool that
    moves a zone does not plan again)."""
    prefix, _, index = name.partition("[")
    if prefix not in PLAN_PARAMETERS:
        return None
    unit, what = PLAN_PARAMETERS[prefix]
    k, _, j = index.rstrip("]").partition(",")
    return unit, what.format(k=k, j=j) + " (planned from the exported task)"


@dataclass(frozen=True)
class PlannedSelfMotion:
    """q_ref(t), piecewise linear through a plan smoothed over SMOOTHING_SAMPLES, held
    before its first and after its last time."""

    times: np.ndarray
    """s, uniform."""
    q: np.ndarray
    """rad, len(times)×n, continuous (unwrapped)."""
    start: np.ndarray | None = None
    """rad: the plan's own first configuration, before smoothing (the run's start)."""

    @classmethod
    def smoothed(cls, times: np.ndarray, q: np.ndarray) -> PlannedSelfMotion:
        half = SMOOTHING_SAMPLES // 2
        padded = np.pad(q, ((half, half), (0, 0)), mode="edge")
        kernel = np.ones(SMOOTHING_SAMPLES) / SMOOTHING_SAMPLES
        smooth = np.column_stack([np.convolve(padded[:, i], kernel, mode="valid")
                                  for i in range(q.shape[1])])
        return cls(np.asarray(times, dtype=float), smooth, np.array(q[0], dtype=float))

    def from_start(self, fade: float = START_FADE) -> PlannedSelfMotion:
        """The plan moved to begin where the run does: q_ref(t) + (q_start − q_ref(0))·
        b(t/fade), b(τ) = 1 − 3τ² + 2τ³ for τ ≤ 1 (0 beyond), so that the offset (the
        moving average's at the start, where the plan already moves) fades with no jump of
        q_ref nor of its rate (s). Without a `start`, the plan itself."""
        if self.start is None:
            return self
        tau = np.clip((self.times - self.times[0]) / fade, 0.0, 1.0)
        blend = 1.0 - tau**2 * (3.0 - 2.0 * tau)
        return dataclasses.replace(self, q=self.q + np.outer(blend, self.start - self.q[0]))

    def tunable(self, tunables: Tunables) -> Callable[[ca.SX], tuple[ca.SX, ca.SX]]:
        """The plan's samples as elements of p (`plan.t[k]`, `plan.q[k,j]`, `plan.qd[k,j]`;
        their number is structure), and t ↦ (q_ref(t) (rad), its rate (rad/s)) in them as
        CasADi expressions of t (s): both piecewise linear, the rate through the plan's
        central differences at its samples (0 at its ends), so that neither jumps: a rate
        that jumped at every sample made the torque jump there, and a time a rounding off
        either side of a sample (a tool that adds up h) a different run."""
        rates = np.gradient(self.q, self.times, axis=0)
        rates[[0, -1]] = 0.0
        times = tunables.vector("plan.t", self.times).T
        q, qd = tunables.matrix("plan.q", self.q), tunables.matrix("plan.qd", rates)

        def symbolic(t: ca.SX) -> tuple[ca.SX, ca.SX]:
            first, last = times[0], times[-1]
            held = ca.fmin(ca.fmax(t, first), last)
            inside = ca.logic_and(t > first, t < last)
            q_ref = ca.vertcat(*[ca.pw_lin(held, times, q[:, i].T) for i in range(q.shape[1])])
            qd_ref = ca.vertcat(*[ca.pw_lin(held, times, qd[:, i].T)
                                  for i in range(q.shape[1])])
            return q_ref, ca.if_else(inside, qd_ref, 0)

        return symbolic
