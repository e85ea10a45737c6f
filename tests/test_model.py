"""The CasADi model against Corke's Robotics Toolbox (an independent implementation), and
against the physics it must obey (energy conservation, V' = G), for every preset."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import roboticstoolbox as rtb
from scipy.integrate import solve_ivp

from selfmotion.robot import PRESETS, PUMA560, ArmModel, ArmParameters
from selfmotion.robot.presets import static_torques

PLANAR = ("planar-4r", "planar-7r")
RTOL = 1e-9
"""Agreement with the toolbox: round-off of two different formulations."""


@cache
def model_of(params: ArmParameters) -> ArmModel:
    return ArmModel(params)


def samples(n: int, count: int = 25, seed: int = 20261213) -> list[np.ndarray]:
    """(q, q̇, q̈) triples, each n: q in ±π, q̇ in ±1.5π rad/s, q̈ in ±4π rad/s²."""
    rng = np.random.default_rng(seed + n)
    return [rng.uniform(-np.pi, np.pi, (3, n)) * [[1], [1.5], [4]] for _ in range(count)]


def relative(got: np.ndarray, expected: np.ndarray) -> float:
    """Largest error relative to the largest entry of `expected`."""
    return float(np.max(np.abs(got - expected)) / np.max(np.abs(expected)))


def with_payload(link: rtb.DHLink, mass: float, point: np.ndarray) -> None:
    """Folds a point mass at `point` (link frame) into `link`: the mass, COM and inertia
    about the new COM (parallel-axis theorem)."""
    m0, r0 = link.m, np.array(link.r, dtype=float)
    r = (m0 * r0 + mass * point) / (m0 + mass)
    inertia = np.array(link.I, dtype=float)
    for m, p in ((m0, r0), (mass, point)):
        d = p - r
        inertia = inertia + m * (d @ d * np.eye(3) - np.outer(d, d))
    link.m, link.r, link.I = m0 + mass, r, inertia


def toolbox(params: ArmParameters) -> rtb.DHRobot:
    """The toolbox's robot of `params`: for the PUMA its own Puma560 without friction; for
    a planar arm a DHRobot built from the same DH table and link data. Rotor inertia off is
    Jm = 0; the payload is folded into the last link at the tool point."""
    if params.name == "puma560":
        robot = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
    else:
        robot = rtb.DHRobot([
            rtb.RevoluteDH(d=d, a=a, alpha=alpha, m=link.mass, r=link.com, I=link.inertia,
                           Jm=link.motor_inertia, G=link.gear_ratio)
            for d, a, alpha, link in zip(params.d, params.a, params.alpha, params.links,
                                         strict=True)],
            gravity=[0.0, -params.gravity, 0.0], name=params.name)
    return adjusted(robot, params)


def adjusted(robot: rtb.DHRobot, params: ArmParameters) -> rtb.DHRobot:
    """The toolbox's `robot` with `params`' runtime parameters: rotor inertia off is
    Jm = 0; the payload is folded into the last link at the tool point."""
    if not params.rotor_inertia:
        for link in robot.links:
            link.Jm = 0.0
    if params.payload_mass:
        point = np.zeros(3)
        point[params.tool_axis] = params.tool_length
        with_payload(robot.links[-1], params.payload_mass, point)
    return robot


def full(params: ArmParameters, q: np.ndarray) -> np.ndarray:
    """Our q (n) → the toolbox's θ: θ[free_joints] = s·q, the others 0."""
    theta = np.zeros(len(params.d))
    theta[list(params.free_joints)] = params.joint_sign * np.asarray(q)
    return theta


CASES = {}
for _name in (name for name, params in PRESETS.items() if not params.spatial):
    # The spatial presets: tests/test_spatial_model.py.
    _p = PRESETS[_name]
    CASES[f"{_name}, rotor inertia on"] = _p.with_(rotor_inertia=True)
    CASES[f"{_name}, rotor inertia off"] = _p.with_(rotor_inertia=False)
    CASES[f"{_name}, payload"] = _p.with_(payload_mass=2.5 if _p is PUMA560 else 0.8,
                                          tool_length=0.25 if _p is PUMA560 else 0.1)
WORST: dict[str, float] = {}
"""Largest error per check (printed with -s): against the toolbox, relative to the largest
entry (fkine: m); the energy drift relative to the largest kinetic energy."""


def note(check: str, error: float) -> None:
    WORST[check] = max(WORST.get(check, 0.0), error)


@pytest.fixture(scope="module", autouse=True)
def report_worst():
    yield
    for check, error in sorted(WORST.items()):
        print(f"\n  worst error, {check}: {error:.2e}", end="")


@pytest.mark.parametrize("case", CASES)
def test_dynamics_match_toolbox(case: str) -> None:
    """τ (rne), A (inertia) and G (gravload) on the free joints, with the sign of q = s·θ
    (τ_q = s·τ_θ)."""
    params = CASES[case]
    model, robot = model_of(params), toolbox(params)
    p, s, free = params.runtime_vector(), params.joint_sign, list(params.free_joints)
    for q, qd, qdd in samples(params.n):
        th, thd, thdd = full(params, q), full(params, qd), full(params, qdd)
        expected = s * robot.rne(th, thd, thdd)[free]
        error = relative(model.inverse_dynamics(q, qd, qdd, p).full().ravel(), expected)
        note("rne", error)
        assert error < RTOL
        inertia = robot.inertia(th)[np.ix_(free, free)]
        error = relative(model.inertia(q, p).full(), inertia)
        note("inertia", error)
        assert error < RTOL
        gravity = s * robot.gravload(th)[free]
        error = relative(model.gravity_torque(q, p).full().ravel(), gravity)
        note("gravload", error)
        assert error < RTOL


@pytest.mark.parametrize("case", CASES)
def test_forward_dynamics_match_toolbox(case: str) -> None:
    """q̈ of forward_dynamics against the toolbox's: `accel` for the planar arms (all joints
    free); for the PUMA, whose locked joints the toolbox cannot model, the constrained
    q̈ = A_ff⁻¹(τ − h_f) from its inertia and rne (h = rne(θ, θ̇, 0))."""
    params = CASES[case]
    model, robot = model_of(params), toolbox(params)
    p, s, free = params.runtime_vector(), params.joint_sign, list(params.free_joints)
    rng = np.random.default_rng(7 + params.n)
    for q, qd, _ in samples(params.n, 10):
        tau = rng.uniform(-1, 1, params.n) * params.free_torque_limits
        th, thd = full(params, q), full(params, qd)
        if params.name == "puma560":
            bias = robot.rne(th, thd, np.zeros_like(th))[free]
            M = robot.inertia(th)[np.ix_(free, free)]
            expected = s * np.linalg.solve(M, s * tau - bias)
        else:
            expected = robot.accel(th, thd, tau)
        got = model.forward_dynamics(q, qd, tau, p).full().ravel()
        error = relative(got, expected)
        note("accel", error)
        assert error < RTOL


@pytest.mark.parametrize("name", PLANAR)
def test_planar_kinematics_match_toolbox(name: str) -> None:
    """The tool point (x, y of fkine, plus L along the last frame's x) and its Jacobian
    (jacob0 shifted to the tool point, rows x and y)."""
    params = PRESETS[name].with_(tool_length=0.12)
    model, robot = model_of(params), toolbox(params)
    p, L = params.runtime_vector(), params.tool_length
    for q, _, _ in samples(params.n):
        T = robot.fkine(q).A
        tool = T[:3, 3] + L * T[:3, 0]
        x = model.fk(q, p).full().ravel()
        note("fkine (m)", float(np.max(np.abs(x - tool[:2]))))
        np.testing.assert_allclose(x, tool[:2], rtol=RTOL, atol=1e-12)
        J0 = robot.jacob0(q)
        Jv = J0[:3] + np.cross(J0[3:].T, L * T[:3, 0]).T
        np.testing.assert_allclose(model.jacobian(q, p).full(), Jv[:2], rtol=RTOL, atol=1e-12)


def test_puma_kinematics_match_toolbox_and_eq2() -> None:
    params = PUMA560.with_(tool_length=0.2)
    model = model_of(params)
    robot = rtb.models.DH.Puma560()
    p, free = params.runtime_vector(), list(params.free_joints)
    d1 = params.d[0]
    a2, a3, d4, L = params.a[1], params.a[2], params.d[3], params.tool_length
    for q, _, _ in samples(3):
        T = robot.fkine(full(params, q)).A
        tool = T[:3, 3] + L * T[:3, 2]
        x = model.fk(q, p).full().ravel()
        note("fkine (m)", float(np.max(np.abs(x - [tool[0], tool[2] - d1]))))
        np.testing.assert_allclose(x, [tool[0], tool[2] - d1], atol=1e-12)
        q1, q2, q3 = q
        eq2 = [a2 * np.cos(q1) + a3 * np.cos(q1 + q2) + d4 * np.sin(q1 + q2)
               + L * np.sin(q1 + q2 + q3),
               -a2 * np.sin(q1) - a3 * np.sin(q1 + q2) + d4 * np.cos(q1 + q2)
               + L * np.cos(q1 + q2 + q3)]
        np.testing.assert_allclose(x, eq2, atol=1e-12)
        # Jacobian: the toolbox's base-frame geometric Jacobian of the flange, shifted to the
        # tool point, rows x and z, columns of the free joints with the sign of q = −θ.
        J0 = robot.jacob0(full(params, q))
        Jv = J0[:3] + np.cross(J0[3:].T, L * T[:3, 2]).T
        expected = -Jv[[0, 2]][:, free]
        np.testing.assert_allclose(model.jacobian(q, p).full(), expected, atol=1e-12)


ENERGY_CASES = {name: PRESETS[name] for name in PRESETS}
ENERGY_CASES["planar-4r, payload"] = PRESETS["planar-4r"].with_(payload_mass=0.8,
                                                                 tool_length=0.1)


@pytest.mark.parametrize("case", ENERGY_CASES)
def test_zero_torque_motion_conserves_energy(case: str) -> None:
    """q̈ = forward_dynamics(q, q̇, 0) for 0.5 s from a random state keeps T + V (`energy`)
    constant: A, Q and the potential agree (a wrong Coriolis or gravity term, or a
    potential of other masses than A's, makes the energy drift)."""
    params = ENERGY_CASES[case]
    model, p, n = model_of(params), params.runtime_vector(), params.n
    rng = np.random.default_rng(99 + n)
    state = np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n)])
    zero = np.zeros(n)

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[n:], model.forward_dynamics(y[:n], y[n:], zero, p)
                              .full().ravel()])

    solution = solve_ivp(rhs, (0.0, 0.5), state, method="DOP853", rtol=1e-11, atol=1e-12,
                         dense_output=False, t_eval=np.linspace(0.0, 0.5, 51))
    assert solution.success, solution.message
    energy = np.array([model.energy(y[:n], y[n:], p).full().ravel()
                       for y in solution.y.T])
    kinetic, total = energy[:, 0], energy.sum(axis=1)
    # The energy exchanged between T and V is the scale: the motion must be a real one.
    assert np.ptp(kinetic) > 0.1 * kinetic.max() > 0
    drift = float(np.max(np.abs(total - total[0])) / kinetic.max())
    note("energy drift / max T", drift)
    assert drift < 1e-7


@pytest.mark.parametrize("name", PRESETS)
def test_potential_gradient_is_gravity_torque(name: str) -> None:
    params = PRESETS[name].with_(payload_mass=0.5)
    model, p, n = model_of(params), params.runtime_vector(), params.n
    eps = 1e-6
    for q, _, _ in samples(n, 5):
        potential = [model.energy(q + eps * e, np.zeros(n), p).full()[1, 0]
                     - model.energy(q - eps * e, np.zeros(n), p).full()[1, 0]
                     for e in np.eye(n)]
        numeric = np.array(potential) / (2 * eps)
        np.testing.assert_allclose(model.gravity_torque(q, p).full().ravel(), numeric,
                                   rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("name", PRESETS)
def test_jdot_qdot_by_finite_differences(name: str) -> None:
    params = PRESETS[name].with_(tool_length=0.1)
    model, p = model_of(params), params.runtime_vector()
    for q, qd, _ in samples(params.n, 5):
        eps = 1e-6
        forward = model.jacobian(q + eps * qd, p).full()
        backward = model.jacobian(q - eps * qd, p).full()
        numeric = (forward - backward) / (2 * eps) @ qd
        np.testing.assert_allclose(model.jdot_qdot(q, qd, p).full().ravel(), numeric,
                                   rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("name", PRESETS)
def test_joint_points_are_the_link_segments(name: str) -> None:
    """For any q (and the runtime tool length): the first point is the shoulder (a spatial
    arm's: the first point frame's origin), the last the tool point, and consecutive points
    are `segment_lengths()` apart."""
    model = model_of(PRESETS[name])
    for tool_length in (PRESETS[name].tool_length, 0.33):
        params = PRESETS[name].with_(tool_length=tool_length)
        p, lengths = params.runtime_vector(), params.segment_lengths()
        assert lengths.shape == (params.segments,) and np.all(lengths > 0)
        shoulder = params.transforms(np.zeros(len(params.d)))[params.point_frames[0]][:3, 3]
        for q, _, _ in samples(params.n, 10):
            P = model.joint_points(q, p).full()
            assert P.shape == (params.dimension, params.segments + 1)
            expected = shoulder if params.spatial else [0.0, 0.0]
            np.testing.assert_allclose(P[:, 0], expected, atol=1e-15)
            np.testing.assert_allclose(P[:, -1], model.fk(q, p).full().ravel(), atol=1e-15)
            np.testing.assert_allclose(np.linalg.norm(np.diff(P, axis=1), axis=0), lengths,
                                       rtol=1e-12, atol=1e-12)


def test_puma_segments_are_the_paper_links() -> None:
    P = PUMA560.with_(tool_length=0.25)
    np.testing.assert_allclose(P.segment_lengths(),
                               [P.a[1], np.hypot(P.a[2], P.d[3]), P.tool_length], atol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
def test_presets_hold_themselves_against_gravity(name: str) -> None:
    """static_torques is within the torque limits, and so is |G(q)| anywhere in the joint
    ranges; for the planar arms static_torques (straight out) is the worst |G(q)|."""
    params = PRESETS[name]
    limits = params.free_torque_limits
    static = static_torques(params)
    assert static.shape == (params.n,)
    assert np.all(static < limits), f"{static} vs {limits}"
    model, p = model_of(params), params.runtime_vector()
    low, high = params.free_joint_limits.T
    q = np.random.default_rng(5).uniform(low, high, (2000, params.n))
    worst = np.abs(model.gravity_torque.map(len(q))(q.T, p).full()).max(axis=1)
    assert np.all(worst < limits), f"{worst} vs {limits}"
    if name in PLANAR:
        assert np.all(worst <= static * (1 + 1e-12))


@pytest.mark.parametrize(("changes", "field"), [
    ({"payload_mass": -1.0}, "payload_mass"),
    ({"tool_length": float("nan")}, "tool_length"),
    ({"tool_length": 11.0}, "tool_length"),
    ({"gravity": float("inf")}, "gravity"),
    ({"a": PUMA560.a[:5]}, r"ArmParameters\.a "),
    ({"alpha": (*PUMA560.alpha, 0.0)}, "alpha"),
    ({"links": PUMA560.links[:3]}, "links"),
    ({"max_torque": PUMA560.max_torque[:5]}, "max_torque"),
    ({"joint_limits": PUMA560.joint_limits[:1]}, "joint_limits"),
    ({"free_joints": (2, 1, 4)}, "free_joints"),
    ({"free_joints": (1, 2, 6)}, "free_joints"),
    ({"link_names": ("upper_arm", "forearm")}, "link_names"),
])
def test_parameters_are_checked(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PUMA560.with_(**changes)


def test_valid_parameters_are_accepted() -> None:
    assert PUMA560.with_(payload_mass=0.0, tool_length=10.0, gravity=-1000.0).n == 3
