"""The laws on arms of more than three joints: what each one promises, at random states."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from selfmotion.controllers.extended_jacobian import (
    ExtendedJacobian,
    extended_task,
    torque_room_scale,
)
from selfmotion.controllers.gradient_projection import GradientProjection
from selfmotion.controllers.pseudo_inverse import pseudo_inverse
from selfmotion.controllers.self_motion import null_basis, orthonormal
from selfmotion.cosim.checks.stability import (
    FrozenLoop,
    Linearisation,
    radius_curve,
    resolve_max_step,
)
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.robot import PRESETS, ArmModel
from selfmotion.robot.obstacles import ProtectedCircle, objective

RNG = np.random.default_rng(20261217)
PATH = HalfCircle(0.2, (0.55, 0.1), 2.0)
CIRCLES = [ProtectedCircle("obstacle", (0.2, 0.25), 0.07, (0.02, 0.07, 0.07, 0.001)),
           ProtectedCircle("virtual", (0.55, 0.1), 0.17, (0.2, 0.1, 0.1, 0.01))]
KP, KV = 12500.0, 111.8


def accelerations(model: ArmModel, tau: np.ndarray, q: np.ndarray, qd: np.ndarray
                  ) -> np.ndarray:
    """q̈ = A⁻¹(τ − Q) with the law's own model: what the law asked for."""
    p = model.p0
    return np.linalg.solve(model.inertia(q, p).full(), tau - model.bias(q, qd, p).full().ravel())


def task_demand(model: ArmModel, t: float, q: np.ndarray, qd: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(J, w − J̇q̇) of eq. (7) at (t, q, q̇)."""
    p = model.p0
    xd, xd_dot, xd_ddot = PATH(t)
    J = model.jacobian(q, p).full()
    x = model.fk(q, p).full().ravel()
    w = xd_ddot + KV * (xd_dot - J @ qd) + KP * (xd - x)
    return J, w - model.jdot_qdot(q, qd, p).full().ravel()


def test_extended_jacobian_meets_its_r_extra_rows_on_a_4r_arm() -> None:
    """With the margin above s0, (14) holds: the task rows J q̈ = w − J̇q̇ and the r = 2
    extra rows J_a q̈ + J̇_a q̇ = −Kv ẏ − Kp y; the margin is |det(Ĵ_a N)|^(1/r)."""
    model = ArmModel(PRESETS["planar-4r"])
    law = ExtendedJacobian(model, PATH, KP, KV, CIRCLES, "smooth-segment",
                           singularity_threshold=0.02)
    assert law.diagnostic_names == ("y[1]", "y[2]", "ydot[1]", "ydot[2]",
                                    "singularity_margin", "fallback")
    _, V, y, J_a = extended_task(model, CIRCLES, "smooth-segment")
    q, qd = model.q, model.qd
    ydot = J_a @ qd
    extra = ca.Function("extra", [q, qd], [y, J_a, ca.jtimes(ydot, q, qd), orthonormal(V)])
    checked = 0
    for _ in range(20):
        t = float(RNG.uniform(0, 2))
        q0, qd0 = RNG.uniform(-1.5, 1.5, 4), RNG.normal(0, 0.3, 4)
        tau = law.torque(t, q0, qd0)
        margin = law.diagnostics()[4]
        y0, Ja, Ja_dot_qd, N = (np.array(v).reshape(-1) if i in (0, 2) else np.array(v)
                                for i, v in enumerate(extra(q0, qd0)))
        unit = Ja / np.linalg.norm(Ja, axis=1, keepdims=True)
        assert margin == pytest.approx(abs(np.linalg.det(unit @ N)) ** 0.5, rel=1e-9)
        if margin < 0.02:
            continue
        qdd = accelerations(model, tau, q0, qd0)
        J, b = task_demand(model, t, q0, qd0)
        np.testing.assert_allclose(J @ qdd, b, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(Ja @ qdd + Ja_dot_qd, -KV * (Ja @ qd0) - KP * y0,
                                   rtol=1e-7, atol=1e-6 * np.max(np.abs(Ja)))
        checked += 1
    assert checked >= 10


def test_the_extended_jacobian_anchored_to_a_plan_tracks_the_minimum_of_h_w() -> None:
    """Anchored to a planned self-motion, y = Vᵀ∇(h + ½w‖q − q_plan(t)‖²) (computed here
    from h and the plan's samples) and (14) holds with ẏ = J_a q̇ − w Vᵀ q̇_plan: the task
    rows and J_a q̈ + ∂ẏ/∂q q̇ = −Kv ẏ − Kp y; on the paper's 3-joint arm the law is never
    anchored."""
    from selfmotion.controllers.extended_jacobian import ExtendedJacobianSettings, _plans
    from selfmotion.controllers.self_motion import PlannedSelfMotion

    model = ArmModel(PRESETS["planar-4r"])
    times = np.linspace(0.0, 2.0, 41)
    plan_q = np.column_stack([0.3 * np.sin(times + k) + 0.2 * k for k in range(4)])
    plan = PlannedSelfMotion(times, plan_q)
    weight = 10.0
    law = ExtendedJacobian(model, PATH, KP, KV, CIRCLES, "smooth-segment",
                           singularity_threshold=0.02, plan=plan, plan_weight=weight)
    assert "extended_jacobian.plan_weight" in law.tunables.names
    q, qd = model.q, model.qd
    q_ref, qd_ref = ca.SX.sym("q_ref", 4), ca.SX.sym("qd_ref", 4)
    h = objective(model, CIRCLES, "smooth-segment") + 0.5 * weight * ca.sumsqr(q - q_ref)
    V = null_basis(model.jacobian(q, model.p0), model.params.redundant())
    y = V.T @ ca.gradient(h, q)
    J_a = ca.jacobian(y, q)
    ydot = J_a @ qd - weight * (V.T @ qd_ref)
    extra = ca.Function("extra", [q, qd, q_ref, qd_ref],
                        [y, ydot, J_a, ca.jtimes(ydot, q, qd)])
    rates = np.gradient(plan_q, times, axis=0)
    rates[[0, -1]] = 0.0
    checked = 0
    for _ in range(20):
        t = float(RNG.uniform(0.1, 1.9))
        q0, qd0 = RNG.uniform(-1.5, 1.5, 4), RNG.normal(0, 0.3, 4)
        ref = [np.interp(t, times, plan_q[:, k]) for k in range(4)]
        ref_rate = [np.interp(t, times, rates[:, k]) for k in range(4)]
        tau = law.torque(t, q0, qd0)
        y0, ydot0, Ja, rest = (np.array(v) for v in extra(q0, qd0, ref, ref_rate))
        np.testing.assert_allclose(law.diagnostics()[:4], [*y0.ravel(), *ydot0.ravel()],
                                   rtol=1e-9, atol=1e-9)
        if law.diagnostics()[4] < 0.02:
            continue
        qdd = accelerations(model, tau, q0, qd0)
        J, b = task_demand(model, t, q0, qd0)
        np.testing.assert_allclose(J @ qdd, b, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(Ja @ qdd + rest.ravel(), -KV * ydot0.ravel()
                                   - KP * y0.ravel(), rtol=1e-7, atol=1e-6 * np.abs(Ja).max())
        checked += 1
    assert checked >= 10
    settings = ExtendedJacobianSettings()
    assert _plans(settings, PRESETS["planar-4r"]) and _plans(settings, PRESETS["panda"])
    assert not _plans(settings, PRESETS["puma560"])
    assert not _plans(ExtendedJacobianSettings(plan_weight=0.0), PRESETS["planar-4r"])


def test_the_anchor_begins_at_the_runs_start() -> None:
    """The moving average starts a plan that moves at once off its own first configuration
    (the run's start); the anchor is moved back onto it, the offset fading over START_FADE
    with no jump of q_ref or of its rate, and is the smoothed plan after."""
    from selfmotion.controllers.self_motion import START_FADE, PlannedSelfMotion

    times = np.linspace(0.0, 2.5, 201)
    raw = np.column_stack([0.4 * np.sin(3 * times + k) + 0.2 * k for k in range(4)])
    plan = PlannedSelfMotion.smoothed(times, raw)
    assert np.max(np.abs(plan.q[0] - raw[0])) > 5e-3  # the offset the anchor removes
    anchor = plan.from_start()
    np.testing.assert_array_equal(anchor.q[0], raw[0])
    after = times >= START_FADE
    np.testing.assert_array_equal(anchor.q[after], plan.q[after])
    # The offset's rate is at most 1.5|offset|/fade and its acceleration bounded: no jump.
    rate = np.gradient(anchor.q - plan.q, times, axis=0)
    offset = np.abs(raw[0] - plan.q[0])
    assert np.all(np.abs(rate) <= 1.5 * offset / START_FADE * (1 + 1e-2) + 1e-12)
    step = np.diff(rate, axis=0)
    assert np.max(np.abs(step)) <= 6 * offset.max() / START_FADE**2 * (times[1] - times[0]) * 1.1
    unknown = PlannedSelfMotion(times, plan.q)  # no start: the plan itself
    assert unknown.from_start() is unknown


@pytest.mark.parametrize("arm", ["planar-4r", "planar-7r"])
def test_gradient_projection_tracks_and_moves_only_in_the_null_space(arm: str) -> None:
    """The task rows hold exactly; what the law adds to the pseudo-inverse's q̈ is in the
    null space of J (J times it is 0), and it descends h (eq. 9–10)."""
    model = ArmModel(PRESETS[arm])
    n = model.n
    circles = [ProtectedCircle(c.name, c.center, c.radius, (0.02,) * n) for c in CIRCLES]
    law = GradientProjection(model, PATH, KP, KV, circles, "smooth-segment", 400.0, 40.0)
    J_sym = model.jacobian(model.q, model.p0)
    h = objective(model, circles, "smooth-segment")
    basis = ca.Function("N", [model.q], [orthonormal(null_basis(J_sym)),
                                         pseudo_inverse(J_sym), ca.gradient(h, model.q)])
    for _ in range(10):
        t = float(RNG.uniform(0, 2))
        q0, qd0 = RNG.uniform(-1.2, 1.2, n), np.zeros(n)
        qdd = accelerations(model, law.torque(t, q0, qd0), q0, qd0)
        J, b = task_demand(model, t, q0, qd0)
        np.testing.assert_allclose(J @ qdd, b, rtol=1e-8, atol=1e-7)
        N, J_pinv, grad = (np.array(v) for v in basis(q0))
        np.testing.assert_allclose(J @ N, 0, atol=1e-10)
        np.testing.assert_allclose(N.T @ N, np.eye(n - 2), atol=1e-10)
        self_motion = qdd - J_pinv @ b
        np.testing.assert_allclose(J @ self_motion, 0, atol=1e-7 * max(1, np.abs(qdd).max()))
        assert float(grad.ravel() @ self_motion) < 0  # at rest, the self-motion descends h


def test_a_loop_whose_discretisation_overflows_is_unstable_not_an_error() -> None:
    """A mode fast enough that e^{Ah} overflows at the step (a diverging nominal gives
    such linearisations) counts as unstable: ρ = ∞ and no stable step, not a LinAlgError
    (found on a random planar-4r task with gradient projection)."""
    n = 4
    A = np.zeros((1, 2 * n, 2 * n))
    A[0, :n, n:] = np.eye(n)
    A[0, n:, :n] = 1e6 * np.eye(n)  # q̈ = 1e6 q: e^{1e3 t}, beyond double range at h = 1 s
    lin = Linearisation(np.array([0]), np.array([0.0]), np.zeros((1, 2 * n)), A,
                        np.zeros((1, 2 * n, n)), np.zeros((1, n, 2 * n)),
                        np.eye(2, n)[None])
    assert radius_curve(lin, np.array([1e-3, 1.0]), "gauss-seidel", True)[1] == np.inf
    assert resolve_max_step(FrozenLoop(lin, "gauss-seidel", True), 3)[0] < 1e-2


def test_the_hand_overs_descent_keeps_within_the_torque_the_task_leaves() -> None:
    """The scale s of the hand-over's descent (controllers/extended_jacobian.py): every
    joint whose task torque τ_t is within α τ_max stays there with the descent's s·u added,
    s = 1 when the whole descent fits, and s is the largest scale that fits (to round-off)."""
    alpha = 0.9
    for _ in range(200):
        limits = RNG.uniform(5.0, 90.0, 7)
        tau_task = RNG.uniform(-1.0, 1.0, 7) * limits * RNG.choice([0.5, 1.0])
        u = RNG.normal(0.0, 1.0, 7) * limits * RNG.choice([0.01, 1.0, 10.0])
        s = float(torque_room_scale(ca.DM(tau_task), ca.DM(u), ca.DM(limits), alpha))
        assert 0.0 <= s <= 1.0
        within = np.abs(tau_task) <= alpha * limits
        assert np.all(np.abs(tau_task + s * u)[within] <= alpha * limits[within] * (1 + 1e-12))
        room = np.maximum(alpha * limits - np.abs(tau_task), 0.0)
        assert s == (1.0 if np.all(np.abs(u) <= room) else pytest.approx(
            np.min(room[np.abs(u) > room] / np.abs(u[np.abs(u) > room]))))
    # Infinite limits (an arm with none): the descent is never scaled.
    assert float(torque_room_scale(ca.DM([1e3, -2e3]), ca.DM([1e9, 1e9]),
                                   ca.DM([np.inf, np.inf]), alpha)) == 1.0
