"""Co-Simulation (RK4 inside fmi2DoStep) against the same equations at tight tolerance."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from selfmotion.robot import PUMA560, ArmModel

H = 1e-3
START_PATTERN = (0.4, -0.6, 0.3)
"""rad: the start angles, repeating over the joints (as tests/c/run_fmu.c has them)."""


def start_angles(n: int) -> np.ndarray:
    return np.array([START_PATTERN[i % 3] for i in range(n)])


def torque(t: float, n: int = 3) -> np.ndarray:
    """N.m: the torque profile of run_fmu.c, repeating with period 3 over the joints."""
    pattern = (30 * np.sin(3 * t) - 20, 10 * np.cos(5 * t), 1.5 * np.sin(7 * t))
    return np.array([pattern[i % 3] for i in range(n)])


def run_cs(opened, steps: int, h: float, tau: Callable[[float, int], np.ndarray] = torque,
           q0: np.ndarray | None = None, internal_step: float | None = None) -> np.ndarray:
    """Rows [q; qd] at t = 0, h, ..., steps·h, the torque `tau(t, n)` held over each step."""
    n, vr = opened.n, opened.vr
    q0 = start_angles(n) if q0 is None else q0
    start = {f"q0[{i + 1}]": q0[i] for i in range(n)}
    if internal_step is not None:
        start["internal_step"] = internal_step
    opened.start(start)
    tau_vr = [vr[f"tau[{i + 1}]"] for i in range(n)]
    out_vr = [vr[f"{b}[{i + 1}]"] for b in ("q", "qd") for i in range(n)]
    rows = [opened.fmu.getReal(out_vr)]
    for k in range(steps):
        opened.fmu.setReal(tau_vr, list(tau(k * h, n)))
        opened.fmu.doStep(k * h, h)
        rows.append(opened.fmu.getReal(out_vr))
    return np.array(rows)


def integrate(model: ArmModel, state: np.ndarray, t0: float, t1: float,
              tau: np.ndarray) -> np.ndarray:
    """[q; qd] at t1 from `state` at t0 with the torque held: DOP853 at rtol = atol = 1e-12."""
    n, f = model.n, model.forward_dynamics

    def rhs(_: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], f(x[:n], x[n:], tau, model.p0).full().ravel()])

    return solve_ivp(rhs, (t0, t1), state, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]


def test_cs_matches_tight_reference_after_2s(open_fmu) -> None:
    steps = 2000
    cs = run_cs(open_fmu("cs"), steps, H)
    model = ArmModel(PUMA560)
    n = model.n
    state = np.concatenate([start_angles(n), np.zeros(n)])
    for k in range(steps):  # torque held over each communication step, as in the FMU
        state = integrate(model, state, k * H, (k + 1) * H, torque(k * H, n))
    assert np.ptp(cs[:, :n], axis=0).max() > 0.5  # a non-trivial motion
    np.testing.assert_allclose(cs[-1, :n], state[:n], atol=1e-6)


def _energy_drift(opened, internal_step: float) -> float:
    opened.fmu.setupExperiment(startTime=0.0)
    vr = opened.vr
    opened.fmu.setReal([vr["g"], vr["qd0[1]"], vr["qd0[2]"], vr["qd0[3]"]], [0.0, 3.0, -5.0, 8.0])
    opened.fmu.setReal([vr["internal_step"]], [internal_step])
    opened.fmu.enterInitializationMode()
    opened.fmu.exitInitializationMode()
    model = ArmModel(PUMA560)
    p = PUMA560.with_(gravity=0.0).runtime_vector()
    names = [vr[n] for n in ("q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]")]

    def energy() -> float:
        x = np.array(opened.fmu.getReal(names))
        return float(np.sum(model.energy(x[:3], x[3:], p).full()))

    e0 = energy()
    drift = 0.0
    for k in range(100):  # 2 s in steps of 20 ms, each made of sub-steps of internal_step
        opened.fmu.doStep(k * 20e-3, 20e-3)
        drift = max(drift, abs(energy() - e0) / e0)
    return drift


def test_energy_is_conserved_to_fourth_order(open_fmu) -> None:
    coarse = _energy_drift(open_fmu("cs", "coarse"), 10e-3)
    fine = _energy_drift(open_fmu("cs", "fine"), 5e-3)
    default = _energy_drift(open_fmu("cs", "default"), 1e-3)
    assert default < 1e-10
    assert 12 < coarse / fine < 20  # RK4: halving the step divides the error by 2⁴ = 16
