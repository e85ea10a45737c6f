"""FMI behaviours importing tools rely on: FMU state, directional derivatives, reset,
several instances, logging."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from selfmotion.fmu.contract import point_outputs
from selfmotion.robot import PUMA560, ArmModel

from conftest import errors

START = {"q0[1]": 0.4, "q0[2]": -0.6, "q0[3]": 0.3, "qd0[1]": 0.5}
STATES = ("q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]")


def steps(opened, t0: float, n: int, h: float = 1e-3, tau=(3.0, -1.0, 0.5)) -> float:
    vr = opened.vr
    opened.fmu.setReal([vr["tau[1]"], vr["tau[2]"], vr["tau[3]"]], list(tau))
    for k in range(n):
        opened.fmu.doStep(t0 + k * h, h)
    return t0 + n * h


def test_get_set_state_rolls_a_step_back(open_fmu) -> None:
    o = open_fmu("cs").start(START)
    t = steps(o, 0.0, 50)
    saved = o.fmu.getFMUstate()
    before = o.get(*STATES)
    steps(o, t, 30, tau=(50.0, 20.0, 5.0))
    assert o.get(*STATES) != before
    o.fmu.setFMUstate(saved)
    assert o.get(*STATES) == before
    assert o.fmu.getRealStatus(2) == pytest.approx(t)  # fmi2LastSuccessfulTime
    steps(o, t, 10)  # the master carries on from the restored time
    o.fmu.freeFMUstate(saved)


def test_serialized_state_moves_to_another_instance(open_fmu) -> None:
    a = open_fmu("cs", "a").start(START)
    t = steps(a, 0.0, 40)
    state = a.fmu.getFMUstate()
    data = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    b = open_fmu("cs", "b").start()
    restored = b.fmu.deSerializeFMUstate(data)
    b.fmu.setFMUstate(restored)
    b.fmu.freeFMUstate(restored)
    assert b.get(*STATES) == a.get(*STATES)
    steps(a, t, 20)
    steps(b, t, 20)
    assert b.get(*STATES) == a.get(*STATES)


def test_reset_returns_to_start_values(open_fmu) -> None:
    o = open_fmu("cs").start(START)
    first = steps(o, 0.0, 20)
    result = o.get(*STATES)
    o.fmu.reset()
    o.start(START)
    assert steps(o, 0.0, 20) == first
    assert o.get(*STATES) == result


def test_instances_are_independent(open_fmu) -> None:
    a = open_fmu("cs", "a").start(START)
    b = open_fmu("cs", "b").start({"q0[1]": -1.0})
    alone = open_fmu("cs", "alone").start(START)
    for k in range(25):  # interleaved calls must not leak between instances
        steps(a, k * 1e-3, 1)
        steps(b, k * 1e-3, 1, tau=(-40.0, 10.0, 0.0))
    steps(alone, 0.0, 25)
    assert a.get(*STATES) == alone.get(*STATES)
    assert b.get("q[1]") != a.get("q[1]")


def test_parameters_change_the_dynamics(open_fmu) -> None:
    heavy = open_fmu("cs", "heavy")
    heavy.fmu.setupExperiment(startTime=0.0)
    heavy.fmu.setReal([heavy.vr["payload_mass"]], [5.0])
    heavy.fmu.setBoolean([heavy.vr["rotor_inertia"]], [False])
    heavy.fmu.enterInitializationMode()
    heavy.fmu.exitInitializationMode()
    plain = open_fmu("cs", "plain").start()
    assert heavy.fmu.getBoolean([heavy.vr["rotor_inertia"]]) == [False]
    steps(heavy, 0.0, 100, tau=(0, 0, 0))
    steps(plain, 0.0, 100, tau=(0, 0, 0))
    assert heavy.get("q[1]") != plain.get("q[1]")


def _finite_difference(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = [(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(len(x))]
    return np.array(cols).T


def test_directional_derivatives_model_exchange(open_fmu) -> None:
    o = open_fmu("me").start(START)
    x = np.array([0.4, -0.6, 0.3, 0.5, 0.0, 0.0])
    u = np.array([3.0, -1.0, 0.5])
    o.fmu.setReal([o.vr[f"tau[{i}]"] for i in (1, 2, 3)], list(u))
    o.fmu.enterContinuousTimeMode()
    model = ArmModel(PUMA560)
    outputs = point_outputs(model.n, 2)

    def f(z: np.ndarray) -> np.ndarray:
        qdd = model.forward_dynamics(z[:3], z[3:6], z[6:], model.p0).full().ravel()
        points = model.frame_points(z[:3], model.p0).full()
        return np.concatenate([z[3:6], qdd, [points[r, c] for _, r, c in outputs]])

    numeric = _finite_difference(f, np.concatenate([x, u]))
    unknowns = [o.vr[f"der({s})"] for s in STATES] + [o.vr[name] for name, _, _ in outputs]
    knowns = [o.vr[s] for s in STATES] + [o.vr[f"tau[{i}]"] for i in (1, 2, 3)]
    for j, known in enumerate(knowns):
        column = o.fmu.getDirectionalDerivative(unknowns, [known], [1.0])
        np.testing.assert_allclose(column, numeric[:, j], rtol=1e-6, atol=1e-7)
    seed = np.array([0.3, -1.0, 2.0, 0.1, 0.0, 0.5, 1.0, -2.0, 0.25])
    combined = o.fmu.getDirectionalDerivative(unknowns, knowns, list(seed))
    np.testing.assert_allclose(combined, numeric @ seed, rtol=1e-6, atol=1e-6)


def test_directional_derivative_co_simulation(open_fmu) -> None:
    o = open_fmu("cs").start(START)
    dx = o.fmu.getDirectionalDerivative([o.vr["x[1]"], o.vr["x[2]"]], [o.vr["q[1]"]], [1.0])
    model = ArmModel(PUMA560)
    J = model.jacobian([0.4, -0.6, 0.3], model.p0).full()
    np.testing.assert_allclose(dx, J[:, 0], rtol=1e-12)
    assert o.fmu.getDirectionalDerivative([o.vr["x[1]"]], [o.vr["tau[1]"]], [1.0]) == [0.0]


def test_logging_categories(open_fmu) -> None:
    o = open_fmu("cs")
    o.fmu.setDebugLogging(True, ["logEvents"])
    o.start()
    events = [m for _, c, m in o.log.messages if c == "logEvents"]
    assert any("initialized" in m for m in events)
    assert not any(c == "logCalls" for _, c, _ in o.log.messages)
    o.fmu.setDebugLogging(True, ["logCalls"])
    steps(o, 0.0, 1)
    assert any(c == "logCalls" and m == "fmi2DoStep" for _, c, m in o.log.messages)
    o.fmu.setDebugLogging(False, [])
    o.log.messages.clear()
    steps(o, 1e-3, 1)
    assert o.log.messages == []
    with pytest.raises(FMICallException):
        o.fmu.setDebugLogging(True, ["logNoSuchThing"])
    assert "logNoSuchThing" in errors(o.log)[-1]
