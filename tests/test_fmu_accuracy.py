"""Co-Simulation (RK4 inside fmi2DoStep) against the same equations at tight tolerance."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from selfmotion.robot import ArmModel

Q0 = np.array([0.4, -0.6, 0.3])
H = 1e-3


def torque(t: float) -> np.ndarray:
    return np.array([30 * np.sin(3 * t) - 20, 10 * np.cos(5 * t), 1.5 * np.sin(7 * t)])


def run_cs(opened, steps: int, h: float, tau=torque, q0=Q0, internal_step=None) -> np.ndarray:
    vr = opened.vr
    start = {f"q[{i + 1}]": q0[i] for i in range(3)}
    if internal_step is not None:
        start["internal_step"] = internal_step
    opened.start(start)
    tau_vr = [vr[f"tau[{i}]"] for i in (1, 2, 3)]
    out_vr = [vr[n] for n in ("q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]")]
    rows = [opened.fmu.getReal(out_vr)]
    for k in range(steps):
        opened.fmu.setReal(tau_vr, list(tau(k * h)))
        opened.fmu.doStep(k * h, h)
        rows.append(opened.fmu.getReal(out_vr))
    return np.array(rows)


def test_cs_matches_tight_reference_after_2s(open_fmu) -> None:
    steps = 2000
    cs = run_cs(open_fmu("cs"), steps, H)
    model = ArmModel()
    f = model.forward_dynamics
    state = np.concatenate([Q0, np.zeros(3)])
    for k in range(steps):  # torque held over each communication step, as in the FMU
        u = torque(k * H)
        sol = solve_ivp(lambda t, x, u=u: np.concatenate([x[3:], f(x[:3], x[3:], u, model.p0)
                                                          .full().ravel()]),
                        (k * H, (k + 1) * H), state, method="DOP853", rtol=1e-12, atol=1e-12)
        state = sol.y[:, -1]
    assert np.ptp(cs[:, :3], axis=0).max() > 0.5  # a non-trivial motion
    np.testing.assert_allclose(cs[-1, :3], state[:3], atol=1e-6)
    assert np.max(np.abs(cs[-1, :3] - state[:3])) < 1e-6


def _energy_drift(opened, internal_step: float) -> float:
    opened.fmu.setupExperiment(startTime=0.0)
    vr = opened.vr
    opened.fmu.setReal([vr["g"], vr["qd[1]"], vr["qd[2]"], vr["qd[3]"]], [0.0, 3.0, -5.0, 8.0])
    opened.fmu.setReal([vr["internal_step"]], [internal_step])
    opened.fmu.enterInitializationMode()
    opened.fmu.exitInitializationMode()
    model = ArmModel()
    p = model.p0.copy()
    p[1] = 0.0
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
