"""The CasADi model against Corke's Robotics Toolbox (an independent implementation)."""

from __future__ import annotations

import numpy as np
import pytest
import roboticstoolbox as rtb

from selfmotion.robot import ArmModel, ArmParameters
from selfmotion.robot.parameters import FREE_JOINTS

RNG = np.random.default_rng(20261213)
SAMPLES = [RNG.uniform(-np.pi, np.pi, (3, 3)) * [[1], [1.5], [4]] for _ in range(25)]


def toolbox(params: ArmParameters) -> rtb.DHRobot:
    """rtb's Puma560 without friction, with our rotor inertia, payload and tool."""
    robot = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
    for link in robot.links:
        if not params.rotor_inertia:
            link.Jm = 0.0
    last = robot.links[5]
    if params.payload_mass:
        m0, mp = last.m, params.payload_mass
        r0, rp = np.array(last.r), np.array([0.0, 0.0, params.tool_length])
        r = (m0 * r0 + mp * rp) / (m0 + mp)
        inertia = np.array(last.I)
        for mass, point in ((m0, r0), (mp, rp)):  # parallel-axis theorem about the new COM
            d = point - r
            inertia = inertia + mass * (d @ d * np.eye(3) - np.outer(d, d))
        last.m, last.r, last.I = m0 + mp, r, inertia
    return robot


def full(q: np.ndarray) -> np.ndarray:
    """Our q (3) → the toolbox's θ (6): θ[2,3,5] = −q, the others 0."""
    theta = np.zeros(6)
    theta[list(FREE_JOINTS)] = -np.asarray(q)
    return theta


CASES = {
    "rotor inertia on": ArmParameters(),
    "rotor inertia off": ArmParameters(rotor_inertia=False),
    "payload 2.5 kg": ArmParameters(payload_mass=2.5, tool_length=0.25),
}


@pytest.mark.parametrize("case", CASES)
def test_inverse_dynamics_matches_toolbox(case: str) -> None:
    params = CASES[case]
    model, robot = ArmModel(params), toolbox(params)
    free = list(FREE_JOINTS)
    worst = 0.0
    for q, qd, qdd in SAMPLES:
        expected = -robot.rne(full(q), full(qd), full(qdd))[free]
        got = model.inverse_dynamics(q, qd, qdd, model.p0).full().ravel()
        worst = max(worst, np.max(np.abs(got - expected)) / np.max(np.abs(expected)))
        inertia = robot.inertia(full(q))[np.ix_(free, free)]
        np.testing.assert_allclose(model.inertia(q, model.p0).full(), inertia, rtol=1e-9,
                                   atol=1e-12)
        gravity = -robot.gravload(full(q))[free]
        np.testing.assert_allclose(model.gravity_torque(q, model.p0).full().ravel(), gravity,
                                   rtol=1e-9, atol=1e-12)
    assert worst < 1e-9


def test_forward_dynamics_inverts_inverse_dynamics() -> None:
    model = ArmModel()
    for q, qd, qdd in SAMPLES:
        tau = model.inverse_dynamics(q, qd, qdd, model.p0)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, tau, model.p0).full().ravel(),
                                   qdd, rtol=1e-9, atol=1e-9)


def test_kinematics_match_toolbox_and_eq2() -> None:
    params = ArmParameters(tool_length=0.2)
    model = ArmModel(params)
    robot = rtb.models.DH.Puma560()
    d1 = params.d[0]
    a2, a3, d4, L = params.a[1], params.a[2], params.d[3], params.tool_length
    for q, _, _ in SAMPLES:
        T = robot.fkine(full(q)).A
        tool = T[:3, 3] + L * T[:3, 2]
        x = model.fk(q, model.p0).full().ravel()
        np.testing.assert_allclose(x, [tool[0], tool[2] - d1], atol=1e-12)
        q1, q2, q3 = q
        eq2 = [a2 * np.cos(q1) + a3 * np.cos(q1 + q2) + d4 * np.sin(q1 + q2)
               + L * np.sin(q1 + q2 + q3),
               -a2 * np.sin(q1) - a3 * np.sin(q1 + q2) + d4 * np.cos(q1 + q2)
               + L * np.cos(q1 + q2 + q3)]
        np.testing.assert_allclose(x, eq2, atol=1e-12)
        # Jacobian: the toolbox's base-frame geometric Jacobian of the flange, shifted to the
        # tool point, rows x and z, columns of the free joints with the sign of q = −θ.
        J0 = robot.jacob0(full(q))
        r = L * T[:3, 2]
        Jv = J0[:3] + np.cross(J0[3:].T, r).T
        expected = -Jv[[0, 2]][:, list(FREE_JOINTS)]
        np.testing.assert_allclose(model.jacobian(q, model.p0).full(), expected, atol=1e-12)


def test_jdot_qdot_by_finite_differences() -> None:
    model = ArmModel()
    for q, qd, _ in SAMPLES[:5]:
        eps = 1e-6
        forward = model.jacobian(q + eps * qd, model.p0).full()
        backward = model.jacobian(q - eps * qd, model.p0).full()
        numeric = (forward - backward) / (2 * eps) @ qd
        np.testing.assert_allclose(model.jdot_qdot(q, qd, model.p0).full().ravel(), numeric,
                                   rtol=1e-6, atol=1e-8)


def test_joint_points_are_the_link_segments() -> None:
    params = ArmParameters()
    model = ArmModel(params)
    q = np.array([0.4, -0.3, 0.9])
    P = model.joint_points(q, model.p0).full()
    np.testing.assert_allclose(P[:, 0], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(P[:, 3], model.fk(q, model.p0).full().ravel(), atol=1e-15)
    lengths = np.linalg.norm(np.diff(P, axis=1), axis=0)
    expected = [params.a[1], np.hypot(params.a[2], params.d[3]), params.tool_length]
    np.testing.assert_allclose(lengths, expected, atol=1e-12)


def test_energy_is_consistent_with_inertia() -> None:
    model = ArmModel()
    q, qd, _ = SAMPLES[0]
    kinetic, potential = model.energy(q, qd, model.p0).full().ravel()
    A = model.inertia(q, model.p0).full()
    assert kinetic == pytest.approx(0.5 * qd @ A @ qd, rel=1e-12)
    assert np.isfinite(potential)


def test_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match="payload_mass"):
        ArmParameters(payload_mass=-1.0)
    with pytest.raises(ValueError, match="tool_length"):
        ArmParameters(tool_length=float("nan"))
