"""The spatial presets (puma560-6, panda) against two independent implementations: Pinocchio,
built here from the same DH table and link data, and Robotics Toolbox's own models of the
arms (`models.DH.Puma560`, `models.DH.Panda`); and the paper's reduction: the whole PUMA 560
with θ1, θ4, θ6 locked at 0 is the planar preset."""

from __future__ import annotations

from functools import cache

import numpy as np
import pinocchio as pin
import pytest
import roboticstoolbox as rtb
from test_model import adjusted

from selfmotion.robot import PRESETS, PUMA560, ArmModel, ArmParameters

SPATIAL = ("puma560-6", "panda")
RTOL = 1e-12
"""Relative to the largest entry: round-off of three different formulations."""


@cache
def model_of(params: ArmParameters) -> ArmModel:
    return ArmModel(params)


def relative(got: np.ndarray, expected: np.ndarray) -> float:
    return float(np.max(np.abs(got - expected)) / max(np.max(np.abs(expected)), 1e-300))


def states(n: int, count: int = 20, seed: int = 20261224) -> list[np.ndarray]:
    """(q, q̇, q̈) triples: q in ±π, q̇ in ±1.5π rad/s, q̈ in ±4π rad/s²."""
    rng = np.random.default_rng(seed + n)
    return [rng.uniform(-np.pi, np.pi, (3, n)) * [[1], [1.5], [4]] for _ in range(count)]


def se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


def link_transform(params: ArmParameters, j: int) -> np.ndarray:
    """Link j's DH transform at θ = 0, with numbers."""
    theta = np.zeros(len(params.d))
    frames = params.transforms(theta)
    return np.linalg.solve(frames[j], frames[j + 1])


def pinocchio_of(params: ArmParameters) -> tuple[pin.Model, int]:
    """A Pinocchio model of `params` (all joints free, θ = q): revolute joints about z, each
    placed at its axis frame, each link's inertia moved into its joint's frame; the payload
    a point mass at the tool point; G²·Jm as the joints' armature. Returns the model and
    the tool point's frame id."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0, 0, -params.gravity, 0, 0, 0], dtype=float))
    parent, placement = 0, np.eye(4)
    standard = params.convention == "standard"
    for j, link in enumerate(params.links):
        step = link_transform(params, j)  # frame j → frame j+1 at θ = 0
        if standard:
            # joint j turns about z of frame j; the link's frame is step from there.
            joint_placement, body = placement, step
            placement = step
        else:
            # frame j+1 = frame j · Rx(α)Tx(a)Tz(d) · Rz(θ): the joint sits at frame j+1.
            joint_placement, body = step, np.eye(4)
        parent = model.addJoint(parent, pin.JointModelRZ(), se3(joint_placement), f"j{j + 1}")
        inertia = pin.Inertia(link.mass, np.array(link.com), link.tensor)
        model.appendBodyToJoint(parent, se3(body).act(inertia), pin.SE3.Identity())
    last = np.eye(4) if not standard else placement
    tool = last.copy()
    tool[:3, 3] += params.tool_length * last[:3, params.tool_axis]
    if params.payload_mass:
        model.appendBodyToJoint(parent, pin.Inertia(params.payload_mass, tool[:3, 3],
                                                    np.zeros((3, 3))), pin.SE3.Identity())
    if params.rotor_inertia:
        model.armature = np.array([lk.gear_ratio ** 2 * lk.motor_inertia
                                   for lk in params.links])
    frame = model.addFrame(pin.Frame("tool", parent, 0, se3(tool), pin.FrameType.OP_FRAME))
    return model, frame


def toolbox_of(params: ArmParameters) -> rtb.DHRobot:
    """Robotics Toolbox's model of the arm, without friction; Jm = 0 with rotor inertia off,
    the payload folded into the last link (tests/test_model.py `adjusted`)."""
    robot = (rtb.models.DH.Puma560() if params.name == "puma560-6"
             else rtb.models.DH.Panda()).nofriction(coulomb=True, viscous=True)
    return adjusted(robot, params)


CASES = {}
for _name in SPATIAL:
    _p = PRESETS[_name]
    CASES[f"{_name}"] = _p
    CASES[f"{_name}, rotor inertia off"] = _p.with_(rotor_inertia=False)
    CASES[f"{_name}, payload"] = _p.with_(payload_mass=1.5)


@pytest.mark.parametrize("case", CASES)
def test_dynamics_match_pinocchio_and_toolbox(case: str) -> None:
    """A (crba / inertia), G (computeGeneralizedGravity / gravload), the Coriolis term C·q̇
    (nonLinearEffects − G / coriolis), τ (rnea / rne) and q̈ (aba / accel)."""
    params = CASES[case]
    model, p = model_of(params), params.runtime_vector()
    pmodel, _ = pinocchio_of(params)
    data = pmodel.createData()
    robot = toolbox_of(params)
    for q, qd, qdd in states(params.n):
        ours = {
            "inertia": model.inertia(q, p).full(),
            "gravity": model.gravity_torque(q, p).full().ravel(),
            "coriolis": (model.bias(q, qd, p) - model.gravity_torque(q, p)).full().ravel(),
            "rne": model.inverse_dynamics(q, qd, qdd, p).full().ravel(),
        }
        tau = ours["rne"]
        ours["accel"] = model.forward_dynamics(q, qd, tau, p).full().ravel()
        gravity = pin.computeGeneralizedGravity(pmodel, data, q).copy()
        expected_pin = {
            "inertia": pin.crba(pmodel, data, q).copy(),
            "gravity": gravity,
            "coriolis": pin.nonLinearEffects(pmodel, data, q, qd).copy() - gravity,
            "rne": pin.rnea(pmodel, data, q, qd, qdd).copy(),
            "accel": pin.aba(pmodel, data, q, qd, tau).copy(),
        }
        expected_pin["inertia"] = np.triu(expected_pin["inertia"]) \
            + np.triu(expected_pin["inertia"], 1).T
        expected_rtb = {
            "inertia": robot.inertia(q),
            "gravity": robot.gravload(q),
            "coriolis": robot.coriolis(q, qd) @ qd,
            "rne": robot.rne(q, qd, qdd),
            "accel": robot.accel(q, qd, tau),
        }
        condition = np.linalg.cond(ours["inertia"])
        for key, got in ours.items():
            # q̈ is a solve with A: round-off grows with its condition number.
            scale = RTOL * (condition if key == "accel" else 1)
            assert relative(got, expected_pin[key]) < scale, (key, "pinocchio")
            assert relative(got, expected_rtb[key]) < scale, (key, "toolbox")


@pytest.mark.parametrize("name", SPATIAL)
def test_kinematics_match_pinocchio_and_toolbox(name: str) -> None:
    """The tool point, the last frame's orientation, every joint's axis frame origin and the
    geometric Jacobian (the tool point's velocity rows, ω rows) against Pinocchio's frame
    placement and frame Jacobian (LOCAL_WORLD_ALIGNED), and against the toolbox's fkine,
    fkine_all and jacob0; the Panda's tool point is the toolbox's own tool (its flange plus
    0.103 m)."""
    params = PRESETS[name].with_(tool_length=PRESETS[name].tool_length)
    model, p = model_of(params), params.runtime_vector()
    pmodel, frame = pinocchio_of(params)
    data = pmodel.createData()
    robot = toolbox_of(params)
    standard = params.convention == "standard"
    for q, _, _ in states(params.n):
        x = model.fk(q, p).full().ravel()
        R = model.rotation(q, p).full()
        J = np.vstack([model.jacobian(q, p).full(), model.angular_jacobian(q, p).full()])
        pin.framesForwardKinematics(pmodel, data, q)
        placement = data.oMf[frame]
        J_pin = pin.computeFrameJacobian(pmodel, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        assert relative(x, placement.translation) < RTOL
        assert relative(R, placement.rotation) < RTOL
        assert relative(J, J_pin) < RTOL
        T = robot.fkine(q).A
        tool = T[:3, 3] if name == "panda" else T[:3, 3] + params.tool_length * T[:3, 2]
        assert relative(x, tool) < RTOL
        J0 = robot.jacob0(q)
        if name != "panda":
            J0[:3] += np.cross(J0[3:].T, params.tool_length * T[:3, 2]).T
        assert relative(J, J0) < RTOL
        frames = [f.A for f in robot.fkine_all(q)]
        axes = frames[:params.n] if standard else frames[1:params.n + 1]
        expected = np.array([f[:3, 3] for f in axes]).T
        assert relative(model.frame_points(q, p).full()[:, :-1], expected) < RTOL


def test_whole_puma_reduces_to_the_papers_planar_arm() -> None:
    """The paper's reduction: puma560-6 with θ1 = θ4 = θ6 = 0 (and their rates 0), θ2, θ3, θ5
    = −q, gives the planar preset's x (base x, z − d1), its Jacobian, A, Q and q̈, to
    round-off."""
    whole, planar = PRESETS["puma560-6"], PUMA560
    for payload in (0.0, 2.0):
        W = model_of(whole.with_(payload_mass=payload))
        P = model_of(planar.with_(payload_mass=payload))
        pw, pp = W.p0, P.p0
        free = list(planar.free_joints)
        for q, qd, _ in states(3):
            theta, rate = np.zeros(6), np.zeros(6)
            theta[free], rate[free] = -q, -qd
            x = W.fk(theta, pw).full().ravel()
            assert relative(P.fk(q, pp).full().ravel(), [x[0], x[2] - whole.d[0]]) < RTOL
            J = W.jacobian(theta, pw).full()[[0, 2]][:, free]
            assert relative(P.jacobian(q, pp).full(), -J) < RTOL
            A = W.inertia(theta, pw).full()[np.ix_(free, free)]
            assert relative(P.inertia(q, pp).full(), A) < RTOL
            Q = W.bias(theta, rate, pw).full().ravel()[free]
            assert relative(P.bias(q, qd, pp).full().ravel(), -Q) < RTOL
            tau = np.array([40.0, -20.0, 5.0])
            qdd = np.linalg.solve(A, -tau - Q)
            assert relative(P.forward_dynamics(q, qd, tau, pp).full().ravel(), -qdd) < RTOL
