"""The stability check's batched computations against straightforward per-point ones, on
random loops, and its import without python-control (cosim/checks/stability.py)."""

from __future__ import annotations

import math
import subprocess
import sys

import control
import numpy as np
import pytest
import scipy.linalg

from selfmotion.cosim.checks.stability import (
    BISECTIONS,
    INJECTIONS,
    SLOW_RATE,
    UPPER_STEP,
    FrozenLoop,
    Linearisation,
    feedback_linearised_max_step,
    finite_horizon_gain,
    radius_curve,
    resolve_max_step,
    task_coordinates,
)

N_JOINTS = 3


def test_importing_the_check_does_not_import_python_control() -> None:
    """python-control pulls scipy.signal and matplotlib (~0.9 s): only the check imports it."""
    code = ("import sys, selfmotion.cosim.checks.stability; print(sorted(m for m in "
            "('control', 'matplotlib', 'scipy.signal') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def random_loop(rng: np.random.Generator, count: int, gaps: bool = False,
                burst: bool = False) -> Linearisation:
    """A computed-torque-like loop q̈ ≈ −Kp q − Kv q̇ per joint, perturbed at random, at
    `count` points (steps apart at random when `gaps`; with `burst`, points 38–42 left
    uncontrolled with q̈ = 2.5e7 q: e^5 a step at 1 ms, across the injection at point 42
    of 300 points)."""
    n = N_JOINTS
    kp, kv = rng.uniform(2e3, 2e4), rng.uniform(50.0, 150.0)
    A = np.zeros((count, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :] = rng.normal(0.0, 20.0, (count, n, 2 * n))
    B = np.zeros((count, 2 * n, n))
    B[:, n:, :] = np.eye(n) + rng.normal(0.0, 0.05, (count, n, n))
    K = -np.concatenate([kp * np.eye(n), kv * np.eye(n)], axis=1) \
        + rng.normal(0.0, 5.0, (count, n, 2 * n))
    if burst:
        A[38:43, n:, :] = np.concatenate([2.5e7 * np.eye(n), np.zeros((n, n))], axis=1)
        K[38:43] = 0.0
    step = np.cumsum(rng.integers(1, 4, count)) - 1 if gaps else np.arange(count)
    J = rng.normal(0.0, 1.0, (count, 2, n))
    return Linearisation(step, step * 1e-3, np.zeros((count, 2 * n)), A, B, K, J)


def closed_loop(lin: Linearisation, i: int, h: float, coupling: str,
                K: np.ndarray | None = None) -> np.ndarray:
    """Point i's sampled loop, from its own zero-order hold e^{[[A, B], [0, 0]] h}."""
    n = lin.B.shape[2]
    aug = np.zeros((3 * n, 3 * n))
    aug[:2 * n, :2 * n], aug[:2 * n, 2 * n:] = lin.A[i], lin.B[i]
    E = scipy.linalg.expm(aug * h)
    Phi, Gamma = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    closed = Gamma @ (lin.K[i] if K is None else K)
    if coupling == "gauss-seidel":
        return Phi + closed
    return np.block([[Phi, closed], [np.eye(2 * n), np.zeros((2 * n, 2 * n))]])


def radius(lin: Linearisation, i: int, h: float, coupling: str) -> float:
    """ρ at point i of a law that controls every mode: the largest |λ| but slow ones."""
    lam = np.linalg.eig(closed_loop(lin, i, h, coupling))[0]
    fast = np.abs(np.log(lam.astype(complex))) / h >= SLOW_RATE
    return float(np.max(np.abs(lam[fast])))


def bisected(lin: Linearisation, i: int, coupling: str) -> float:
    if radius(lin, i, UPPER_STEP, coupling) < 1:
        return UPPER_STEP
    lo, hi = 0.0, UPPER_STEP
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(lin, i, mid, coupling) < 1 else (lo, mid)
    return lo


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_max_step_and_radius_curve_match_each_point_on_its_own(coupling: str) -> None:
    lin = random_loop(np.random.default_rng(7), 12)
    limits = [bisected(lin, i, coupling) for i in range(len(lin))]
    h_max, _, worst = resolve_max_step(FrozenLoop(lin, coupling, True), 3)
    assert h_max == pytest.approx(min(limits), rel=1e-12) and worst == int(np.argmin(limits))
    steps = np.array([1e-3, 0.3 * h_max, 0.9 * h_max, 1.1 * h_max])
    expected = [max(radius(lin, i, h, coupling) for i in range(len(lin))) for h in steps]
    np.testing.assert_allclose(radius_curve(lin, steps, coupling, True), expected, rtol=1e-12)


def gain_reference(lin: Linearisation, h: float, coupling: str, controls_self_motion: bool,
                   omega: float) -> tuple[float, int]:
    """The finite-horizon gain one step at a time: every injected perturbation's transition
    matrix multiplied on, its 2-norm taken at each checked point."""
    count, n = len(lin), N_JOINTS
    steps = int(lin.step[-1]) + 1
    ends = np.append(lin.step[1:], steps)
    copies = 1 if coupling == "gauss-seidel" else 2
    T = [task_coordinates(lin.J[i:i + 1], copies, omega)[0] for i in range(count)]
    task = np.arange(2 * n * copies) % n < 2
    rows = slice(None) if controls_self_motion else task
    inject = set(np.linspace(0, count - 1, min(INJECTIONS, count)).astype(int).tolist())
    products: list[np.ndarray] = []
    gain, where = 1.0, 0
    for i in range(count):
        if i in inject:
            products.append(np.eye(2 * n * copies))
        K = lin.K[max(i - 1, 0)] if coupling == "jacobi" else lin.K[i]
        stretch = np.linalg.matrix_power(closed_loop(lin, i, h, coupling, K),
                                         int(ends[i] - lin.step[i]))
        G = T[min(i + 1, count - 1)] @ stretch @ np.linalg.inv(T[i])
        products = [G @ P for P in products]
        if i % max(1, count // 256) == 0 or i == count - 1:
            value = max(np.linalg.norm(P[rows], 2) for P in products)
            if value > gain:
                gain, where = value, int(ends[i])
    return gain, where


@pytest.mark.parametrize(("coupling", "controls_self_motion", "count", "h", "burst"), [
    ("gauss-seidel", True, 300, 1e-3, False), ("gauss-seidel", False, 600, 2e-3, False),
    ("jacobi", True, 300, 1e-3, False), ("jacobi", False, 90, 1e-3, False),
    ("gauss-seidel", True, 300, 0.016, False),  # beyond h_max: a 2e24 growth, rescaled
    ("gauss-seidel", True, 300, 1e-3, True), ("jacobi", False, 300, 1e-3, True)])
def test_finite_horizon_gain_matches_the_step_by_step_products(
        coupling: str, controls_self_motion: bool, count: int, h: float, burst: bool) -> None:
    lin = random_loop(np.random.default_rng(count), count, gaps=count == 600, burst=burst)
    omega = math.sqrt(12500.0)
    expected = gain_reference(lin, h, coupling, controls_self_motion, omega)
    gain, where = finite_horizon_gain(lin, int(lin.step[-1]) + 1, h, coupling,
                                      controls_self_motion, omega)
    assert gain == pytest.approx(expected[0], rel=1e-12) and where == expected[1]


def max_step_one_call_a_level(kp: float, kv: float, coupling: str) -> float:
    """feedback_linearised_max_step one python-control call per bisection."""
    K = np.array([[-kp, -kv]])
    plant = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), np.zeros((2, 1)))
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d = control.c2d(plant, mid, method="zoh")
        Phi, Gamma = np.asarray(d.A), np.asarray(d.B)
        M = Phi + Gamma @ K if coupling == "gauss-seidel" else np.block(
            [[Phi, Gamma @ K], [np.eye(2), np.zeros((2, 2))]])
        lo, hi = (mid, hi) if max(abs(np.linalg.eigvals(M))) < 1 else (lo, mid)
    return lo


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize(("kp", "kv"), [(12500.0, math.sqrt(12500.0)), (400.0, 3.0),
                                        (1e6, 1e4), (12500.0, 0.0)])
def test_feedback_linearised_max_step_matches_one_level_at_a_time(
        kp: float, kv: float, coupling: str) -> None:
    expected = max_step_one_call_a_level(kp, kv, coupling)
    assert feedback_linearised_max_step(kp, kv, coupling) == pytest.approx(expected,
                                                                           rel=1e-12)
