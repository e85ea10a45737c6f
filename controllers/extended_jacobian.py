"""The extended Jacobian, eqs. (11)–(17), and control law (14).

The extended task is y(q) = Vᵀ∇h (r = n − m equations, eq. 12) with desired y = ẏ = ÿ = 0;
the r columns of V span the null space of J, eq. (15) (controllers/self_motion.py
`null_basis`). With J_a = ∂y/∂q (r×n, eq. 13):

    J_e = [J; J_a],   q̈ = J_e⁻¹ (w_e − J̇_e q̇),   τ = A q̈ + Q            (14)
    w_e = [ẍ_d + Kv (ẋ_d − J q̇) + Kp (x_d − x);  −Kv J_a q̇ − Kp y]

J_a is the exact AD derivative (``exact``) or the paper's eqs. (16)–(17) (``paper``):
J_a = Vᵀ H(h) − μ, μ_i = ∇hᵀ J⁺ (∂J/∂q_i) V, equal to the exact one only where y = 0.

Algorithmic singularity: J_e is singular when J_a lies in the row space of J. The margin
is the sine of the angle between J_a and that row space, s = |J_a·n|/‖J_a‖ with n = V/‖V‖
(0 at a singularity, 1 when J_a is along the null space). Below the threshold s0 the law
fades the extended task out in favour of damping the self-motion: with β = (s/s0)²,
σ = sign(J_a·n) and ĵ_a = J_a/‖J_a‖, the third row of J_e and of the demand become

    β ĵ_a + (1 − β) σ nᵀ,    β (−Kv ẏ − Kp y − J̇_a q̇)/‖J_a‖ + (1 − β) σ (−Kv nᵀq̇),

so J_e stays invertible (its component along n is β s + 1 − β ≥ min(s, 1)), the law is
continuous at s0, and at s = 0 it is the pseudo-inverse law with damped self-motion.

With r > 1 the law is (14) written in null-space coordinates: q̈ = J⁺(w − J̇q̇) + N a, N
the orthonormal null basis; the r extra rows, each scaled to unit length (Ĵ_a), ask
M a = e with M = Ĵ_a N (r×r; J_e is singular exactly when M is) and e their demand less
what the task part gives. The margin is s = |det M|^(1/r), the geometric mean of M's
singular values (≤ 1; 0 exactly at a singularity; for r = 1 the sine above),
β = min(1, s/s0)², and a solves the damped least squares

    (MᵀM + (1 − β) I) a = Mᵀ e + (1 − β) a_g,   a_g = Nᵀ(−k_h ∇h/κ − k_d q̇),

so that above s0 it is (14) exactly, and toward s = 0 it blends into gradient projection's
curvature-scaled descent of h (`null_gain`, `null_damping`), invertible throughout: the
self-motion still avoids the zones while the extended task is near a singularity (with
pure damping there, on random 4R and 7R tasks links drifted into the virtual zone).

Folds (docs/method.md): where the minimum of h that y = 0 tracks merges with a maximum and
vanishes, the self-motion acceleration the law asks for, a_e = nᵀq̈, grows without bound
before the sine margin is small. Beyond |a_e| = a_max the self-motion is handed over to
the curvature-scaled descent of h of gradient projection, a_g = Nᵀ(−k_d q̇ − k_h ∇h/κ),
κ = max(J_a·n/‖V‖, 1) (h″ along the self-motion; r > 1: controllers/self_motion.py), held
within ±a_max (near a fold h″ ≈ 0, so κ = 1 and the Newton step is long):

    q̈ = J⁺(w − J̇q̇) + N (γ a_e + (1 − γ) a_g),   γ = clip(2 − ‖a_e‖/a_max, 0, 1),

with a_e = Nᵀq̈ and N the orthonormal null basis (n when r = 1),
the task rows untouched (both laws meet them). The descent carries the arm to the minimum
that survives; the law comes back as |a_e| falls, which, with −Kp y in a_e, is only near
y = 0. The diagnostic `fallback` is 1 − βγ (0 while the law is the paper's).

The descent is held within the torque the task leaves: with τ_t = A J⁺(w − J̇q̇) + Q the
torque of the task part and u = A N a_g that of the descent, a_g is scaled by

    min(1, min_i max(α τ_max,i − |τ_t,i|, 0) / |u_i|),   α = `hand_over_torque`,

so that while the law is handed over no joint's torque passes α of its limit on the
descent's account (on the Panda an unscaled descent of ±a_max asked 90 to 160 N·m of the
shoulder, whose limit is 87). Where the limits are infinite (the paper's arm) the scale is 1.

Anchored to the plan: on an arm the planner plans for (more than three joints, or spatial;
not the paper's arm, whose law is the paper's), the run's start is on a self-motion planned
collision-free over the whole path (robot/planner.py), and the extended task is that of

    h_w(q, t) = h(q) + ½ w ‖q − q_plan(t)‖²,   w = `plan_weight`,

y = Vᵀ∇h_w, with ẏ = J_a q̇ − w Vᵀ q̇_plan (the plan's acceleration left out of ÿ). Its
minimum stays near the plan where h's own minimum folds away into a zone or a joint's
bound (docs/robots.md: the Panda's suite); the hand-over's descent is of h_w too.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca

from selfmotion.controllers.law import (
    CompiledLaw,
    Reference,
    TaskSpace,
    shared_subexpressions,
    with_time,
)
from selfmotion.controllers.law_fmu import export_law
from selfmotion.controllers.pseudo_inverse import pseudo_inverse
from selfmotion.controllers.registry import (
    Context,
    ControllerType,
    Event,
    Failure,
    Statistics,
)
from selfmotion.controllers.self_motion import (
    PlannedSelfMotion,
    null_basis,
    null_space_descent,
    orthonormal,
)
from selfmotion.controllers.settings import (
    DAMPING,
    STIFFNESS,
    nonnegative,
    one_of,
    positive,
)
from selfmotion.controllers.tunable import Tunables
from selfmotion.robot import ArmModel
from selfmotion.robot.obstacles import ProtectedCircle, objective
from selfmotion.robot.parameters import ArmParameters

JACOBIAN_A = ("exact", "paper")


@dataclass(frozen=True)
class ExtendedJacobianSettings:
    """[extended_jacobian]: the extended task, its fade-out and its hand-over."""

    jacobian_a: str = "exact"
    """J_a = ∂(Vᵀ∇h)/∂q by AD (``exact``) or eqs. (16)–(17) (``paper``)."""
    singularity_threshold: float = positive(0.02, 1.0)
    """Below this sine margin the extended task fades out (fallback)."""
    max_self_motion_acceleration: float = positive(50.0, 1e9, "rad/s²")
    """Beyond this |nᵀq̈|, rad/s², the self-motion is handed over to the descent of h
    (`null_gain`, `null_damping`) until the law asks for less (a fold of h:
    docs/method.md); the runs that work ask for at most 18."""
    null_gain: float = nonnegative(400.0, STIFFNESS, "1/s²")
    """k_h of the hand-over's (and the fade-out's) descent of h, 1/s²."""
    null_damping: float = nonnegative(40.0, DAMPING, "1/s")
    """k_d of the hand-over's self-motion damping, 1/s."""
    hand_over_torque: float = positive(0.9, 1.0)
    """α: the hand-over's descent is scaled down where it would take a joint's torque
    beyond this fraction of its limit (module docstring)."""
    plan_weight: float = nonnegative(10.0, 1e6)
    """w: on an arm the planner plans for (more than three joints, or spatial), the
    extended task tracks the minimum of h + ½ w ‖q − q_plan(t)‖², anchored to the
    self-motion planned collision-free over the path (module docstring); 0: of h alone,
    as on the paper's arm."""

    def __post_init__(self) -> None:
        one_of(self.jacobian_a, JACOBIAN_A, "jacobian_a")


@dataclass(frozen=True)
class ExtendedJacobianRequirements:
    """What the extended Jacobian adds to [requirements]."""

    max_abs_y: float | None = positive(None, 1e9)
    """|y| = |Vᵀ∇h| at most this over the run (off unless set)."""


def extended_task(model: ArmModel, circles: list[ProtectedCircle], distance: str,
                  jacobian_a: str = "exact", keep_ranges: bool = False,
                  anchor: tuple[ca.SX, ca.SX] | None = None
                  ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(h, V, y, J_a) as expressions of model.q: V n×r, y r, J_a r×n; with `keep_ranges`,
    h keeps off the arm's joint ranges; with `anchor` (q_ref, w), h + ½ w ‖q − q_ref‖²
    (q_ref a symbol held fixed in q's derivatives)."""
    if jacobian_a not in JACOBIAN_A:
        raise ValueError(f"unknown jacobian_a {jacobian_a!r}; one of {', '.join(JACOBIAN_A)}")
    q, p = model.q, ca.DM(model.p0)
    J = model.jacobian(q, p)
    h = objective(model, circles, distance,
                  model.params.free_joint_limits if keep_ranges else None)
    if anchor is not None:
        q_ref, weight = anchor
        h += 0.5 * weight * ca.sumsqr(q - q_ref)
    grad = ca.gradient(h, q)
    V = null_basis(J, model.params.redundant())
    y = V.T @ grad  # eq. (12)
    if jacobian_a == "exact":
        J_a = ca.jacobian(y, q)  # eq. (13)
    else:
        H = ca.hessian(h, q)[0]
        J_pinv = pseudo_inverse(J)
        dJ = ca.jacobian(ca.vec(J), q)  # column i: ∂J/∂q_i, stacked column by column
        mu = ca.vertcat(*[grad.T @ J_pinv @ ca.reshape(dJ[:, i], J.shape[0], J.shape[1]) @ V
                          for i in range(model.n)])  # eq. (17), row i = μ_i (1×r)
        J_a = V.T @ H - mu.T  # eq. (16)
    return h, V, y, J_a


class ExtendedJacobian(CompiledLaw):
    controls_self_motion = True
    diagnostic_names: tuple[str, ...] = ("y", "ydot", "singularity_margin", "fallback")

    def __init__(self, model: ArmModel, reference: Reference, kp: float, kv: float,
                 circles: list[ProtectedCircle], distance: str, jacobian_a: str = "exact",
                 singularity_threshold: float = 0.02, max_self_motion_acceleration: float =
                 math.inf, null_gain: float = 400.0, null_damping: float = 40.0,
                 hand_over_torque: float = 0.9, keep_ranges: bool = False,
                 plan: PlannedSelfMotion | None = None, plan_weight: float = 10.0) -> None:
        self.model, self.tunables = model, Tunables()
        t = self.tunables
        self.symbols = (t.scalar("controller.kp", kp), t.scalar("controller.kv", kv),
                      t.scalar("extended_jacobian.singularity_threshold", singularity_threshold),
                      t.scalar("extended_jacobian.null_gain", null_gain),
                      t.scalar("extended_jacobian.null_damping", null_damping))
        self.fold = math.isfinite(max_self_motion_acceleration)
        """Whether the law hands over at folds (its acceleration is then an element of p)."""
        if self.fold:
            self.max_self_motion_acceleration = t.scalar(
                "extended_jacobian.max_self_motion_acceleration", max_self_motion_acceleration)
            self.hand_over_torque = t.scalar("extended_jacobian.hand_over_torque",
                                             hand_over_torque)
        self.circles = t.circles(circles)
        self.planned = None if plan is None else plan.tunable(t)
        """t ↦ (q_plan(t), q̇_plan(t)) in p's elements, if the law is anchored to a plan."""
        if self.planned is not None:
            self.plan_weight = t.scalar("extended_jacobian.plan_weight", plan_weight)
        self.distance, self.jacobian_a, self.keep_ranges = distance, jacobian_a, keep_ranges
        """`keep_ranges`: h keeps off the joint ranges (robot/obstacles.py `objective`)."""
        # The self-motion's dimension: the null space of the m×n J.
        r = model.n - model.params.task_dimension
        if r > 1:
            self.diagnostic_names = (*[f"y[{k + 1}]" for k in range(r)],
                                     *[f"ydot[{k + 1}]" for k in range(r)],
                                     "singularity_margin", "fallback")
        super().__init__("extended_jacobian_law",
                         (model.params, distance, jacobian_a, self.fold, keep_ranges,
                          self.planned is not None), reference)

    def build(self) -> ca.Function:
        model, circles, distance, jacobian_a = (self.model, self.circles, self.distance,
                                                self.jacobian_a)
        kp, kv, singularity_threshold, null_gain, null_damping = self.symbols
        task = TaskSpace(model)
        q, qd = model.q, model.qd
        anchor = None
        if self.planned is not None:  # q_plan, q̇_plan as symbols, substituted at the end
            q_ref, qd_ref = ca.SX.sym("q_plan", model.n), ca.SX.sym("qd_plan", model.n)
            anchor = (q_ref, self.plan_weight)
        h, V, y, J_a = extended_task(model, circles, distance, jacobian_a, self.keep_ranges,
                                     anchor)
        ydot = J_a @ qd
        if anchor is not None:  # y's own rate: the plan moves (its acceleration left out)
            ydot -= self.plan_weight * (V.T @ qd_ref)
        ja_dot_qdot = ca.jtimes(ydot, q, qd)
        r = V.shape[1]
        b = task.w(kp, kv) - task.jdot_qdot
        N = orthonormal(V)
        if r == 1:  # the extra row fades toward damping the self-motion (module docstring)
            norm_a = ca.norm_2(J_a) + 1e-300
            n = V / ca.norm_2(V)
            along_n = (J_a @ n) / norm_a
            margin = ca.fabs(along_n)
            beta = ca.fmin(1, margin / singularity_threshold) ** 2
            sigma = ca.if_else(along_n >= 0, 1, -1)
            row = beta * J_a / norm_a + (1 - beta) * sigma * n.T
            demand = (beta * (-kv * ydot - kp * y - ja_dot_qdot) / norm_a
                      + (1 - beta) * sigma * (-kv * ca.dot(n, qd)))
            J_e = ca.vertcat(task.J, row)  # eq. (11)
            qdd = ca.solve(J_e, ca.vertcat(b, demand))  # eq. (14)
        else:  # (14) in null-space coordinates, damped as the margin falls (module docstring)
            norms = ca.sqrt(ca.sum2(J_a * J_a)) + 1e-300
            unit = J_a / ca.repmat(norms, 1, model.n)
            M = unit @ N  # r×r: J_e is singular exactly when M is
            margin = ca.fabs(ca.det(M)) ** (1 / r)  # the geometric mean of M's singular values
            beta = ca.fmin(1, margin / singularity_threshold) ** 2
            qdd_task = pseudo_inverse(task.J) @ b
            error = (-kv * ydot - kp * y - ja_dot_qdot) / norms - unit @ qdd_task
            damping = (1 - beta) * ca.SX.eye(r)
            descent = N.T @ (null_space_descent(h, q, N, null_gain, "curvature")
                             - null_damping * qd)  # gradient projection's self-motion
            a = ca.solve(M.T @ M + damping, M.T @ error + damping @ descent)
            qdd = qdd_task + N @ a
        if self.fold:
            a_e = N.T @ qdd
            a_max = self.max_self_motion_acceleration
            # r = 1: h″ along the self-motion, dy/ds = J_a·n with y = Vᵀ∇h = ‖V‖ dh/ds.
            curvature = (J_a @ N) / ca.norm_2(V) if r == 1 else None
            a_g = ca.fmin(a_max, ca.fmax(-a_max, N.T @ (null_space_descent(
                h, q, N, null_gain, "curvature", curvature) - null_damping * qd)))
            a_g = a_g * self._torque_scale(task, b, N @ a_g)
            gamma = ca.fmin(1, ca.fmax(0, 2 - ca.norm_2(a_e) / a_max))
            qdd = pseudo_inverse(task.J) @ b + N @ (gamma * a_e + (1 - gamma) * a_g)
            beta = beta * gamma
        diagnostics = ca.vertcat(y, ydot, margin, 1 - beta)
        tau = task.torque(qdd)
        if anchor is None or self.planned is None:
            return task.function("extended_jacobian_law", self.tunables.symbol, tau,
                                 diagnostics)
        t_plan = ca.SX.sym("t_plan")
        plan_q, plan_qd = self.planned(t_plan)
        tau, diagnostics = (ca.substitute(e, ca.vertcat(q_ref, qd_ref),
                                          ca.vertcat(plan_q, plan_qd)) for e in (tau, diagnostics))
        m = self.model
        outputs = shared_subexpressions([tau, diagnostics])
        return ca.Function("extended_jacobian_law",
                           [m.q, m.qd, task.xd, task.xd_dot, task.xd_ddot, t_plan,
                            self.tunables.symbol], outputs,
                           ["q", "qd", "xd", "xd_dot", "xd_ddot", "t_plan", "p"],
                           ["tau", "diagnostics"])

    @functools.cached_property
    def timed(self) -> ca.Function:
        """``law(t, q, q̇, p) → (τ, diagnostics)``; anchored to a plan, the plan's time is
        t too."""
        if self.planned is None:
            return super().timed
        t_plan = ca.SX.sym("t_plan")
        f = with_time(self.law, self._reference, [t_plan, self.tunables.symbol])
        t, q, qd, p = (ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in (0, 1, 2, 4))
        return ca.Function(f.name(), [t, q, qd, p], f.call([t, q, qd, t, p]),
                           ["t", f.name_in(1), f.name_in(2), "p"],
                           [f.name_out(j) for j in range(f.n_out())])

    def _torque_scale(self, task: TaskSpace, b: ca.SX, descent: ca.SX) -> ca.SX:
        """The scale of the hand-over's descent q̈ = `descent` beside the task part's,
        b = w − J̇q̇ (`torque_room_scale`)."""
        model = self.model
        A = model.inertia(model.q, task.p)
        tau_task = A @ (pseudo_inverse(task.J) @ b) + model.bias(model.q, model.qd, task.p)
        return torque_room_scale(tau_task, A @ descent,
                                 ca.DM(model.params.free_torque_limits), self.hand_over_torque)


def torque_room_scale(tau_task: ca.SX, tau_descent: ca.SX, limits: ca.DM,
                      alpha: float | ca.SX) -> ca.SX:
    """min(1, min_i max(α τ_max,i − |τ_t,i|, 0)/|u_i|) for the task's torque τ_t and the
    descent's u (N·m) and the limits τ_max (module docstring): the largest scale of u that
    keeps every joint within α of its limit beside the task's own torque."""
    room = ca.fmax(alpha * limits - ca.fabs(tau_task), 0)
    u = ca.fabs(tau_descent)
    return ca.mmin(ca.if_else(u > room, room / (u + 1e-300), 1))


def _build(c: Context) -> ExtendedJacobian:
    g, s = c.gains, c.settings
    return ExtendedJacobian(c.model, c.reference, g.kp, g.damping, c.circles, g.distance,
                            s.jacobian_a, s.singularity_threshold,
                            s.max_self_motion_acceleration, s.null_gain, s.null_damping,
                            s.hand_over_torque, c.keep_ranges,
                            _anchor(c.plan()) if _plans(s, c.model.params) else None,
                            s.plan_weight)


def _anchor(plan: PlannedSelfMotion | None) -> PlannedSelfMotion | None:
    """The plan the law is anchored to: the smoothed plan, moved to begin at the run's start
    (`PlannedSelfMotion.from_start`): else y(0) = −w Vᵀ(q_plan(0) − q0) ≠ 0, which the law
    asks Kp to close at once, and handed over at t = 0 on 10 of its 13 completed failures
    of the Panda's suite of seed 2029."""
    return None if plan is None else plan.from_start()


def _plans(settings: ExtendedJacobianSettings, arm: ArmParameters) -> bool:
    """Anchored to the plan on an arm the planner plans for (not the 3-joint arms of the
    self-motion grid: the paper's law tracks h alone, as the paper's)."""
    return settings.plan_weight > 0 and not arm.gridded


def _judge(requirements: Any, summary: dict[str, Any]) -> list[Failure]:  # noqa: ANN401
    limit, value = requirements.max_abs_y, summary.get("max_abs_y")
    if limit is None or value is None or value <= limit:
        return []
    return [Failure("max_abs_y", value, limit)]


def _figures(stats: Statistics, settings: ExtendedJacobianSettings) -> dict:
    y = [v for name, v in stats.max_abs.items() if name == "y" or name.startswith("y[")]
    return {"max_abs_y": max(y), "min_singularity_margin": stats.minimum["singularity_margin"],
            "singularity_fallback_steps": stats.positive_steps["fallback"]}


def _fallback_event(t: float, entering: bool, diagnostics: dict[str, float],
                    settings: ExtendedJacobianSettings) -> str:
    """The hand-over's sentence, naming its cause: the sine margin below its threshold (an
    algorithmic singularity of J_e: β < 1), or the self-motion asked for beyond a_max (a
    fold of h: γ < 1), from fallback = 1 − βγ (module docstring)."""
    margin, s0 = diagnostics["singularity_margin"], settings.singularity_threshold
    if not entering:
        return f"t = {t:.4f} s: sine margin {margin:.3g}: full extended Jacobian"
    beta = min(1.0, margin / s0) ** 2
    gamma = (1.0 - diagnostics["fallback"]) / beta if beta > 0 else 1.0
    causes = []
    if beta < 1:
        causes.append(f"the sine margin {margin:.3g} is below {s0:g} (an algorithmic "
                      "singularity of J_e is near): the extended task fades toward damping the "
                      "self-motion")
    if gamma < 1 - 1e-12:
        causes.append(f"the self-motion asked for exceeds max_self_motion_acceleration = "
                      f"{settings.max_self_motion_acceleration:g} rad/s² (a fold of h is near; "
                      f"sine margin {margin:.3g}): it is handed over to descending h")
    return f"t = {t:.4f} s: " + "; ".join(causes or [
        f"the extended task hands over (sine margin {margin:.3g})"])


CONTROLLER = ControllerType(
    "extended-jacobian", "the extended Jacobian, eqs. (11)-(17), and control law (14)",
    _build, order=3, section="extended_jacobian", settings=ExtendedJacobianSettings,
    formerly={k: k for k in ("jacobian_a", "singularity_threshold",
                             "max_self_motion_acceleration", "null_gain", "null_damping")},
    requirements=ExtendedJacobianRequirements, judge=_judge, figures=_figures,
    event=Event("fallback", _fallback_event), export=export_law, plans=_plans,
)
