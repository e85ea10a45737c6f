"""Spatial tasks: the half-circle in any plane, the null basis of an m×n Jacobian, the held
orientation's error coordinates, and the suite's draws in 3-D."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfmotion.controllers.self_motion import null_basis, orthonormal
from selfmotion.cosim.config import ConfigError, load_config, parse_config
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.cosim.studies.suite import (
    LOWEST,
    Arm,
    _task_config,
    _with_placeholder_path,
    certified,
    draw_task,
)
from selfmotion.robot import PRESETS, ArmModel

RNG = np.random.default_rng(20261224)
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "puma560_6_qp.toml"
PATH = HalfCircle(0.2, (0.5, 0.3, 0.6), 2.0, (0.3, -1.0, 0.2), (0.1, 0.0, 1.0))


def test_a_half_circle_in_3d_lies_in_its_plane_from_start_to_end() -> None:
    """|x_d − c| = R and (x_d − c)·n = 0 throughout; x_d(0) = c + R·v, x_d(T/2) = c − R·u,
    x_d(T) = c − R·v (v the start direction made orthogonal to n, u = v × n̂)."""
    c, n = np.array(PATH.center), np.array(PATH.normal) / np.linalg.norm(PATH.normal)
    v = np.array(PATH.start) - np.dot(PATH.start, n) * n
    v /= np.linalg.norm(v)
    u = np.cross(v, n)
    times = np.linspace(0.0, PATH.duration, 201)
    points = PATH.positions(times)
    np.testing.assert_allclose(np.linalg.norm(points - c, axis=1), PATH.radius, atol=1e-12)
    np.testing.assert_allclose((points - c) @ n, 0.0, atol=1e-12)
    np.testing.assert_allclose(points[0], c + PATH.radius * v, atol=1e-12)
    np.testing.assert_allclose(points[100], c - PATH.radius * u, atol=1e-12)
    np.testing.assert_allclose(points[-1], c - PATH.radius * v, atol=1e-12)
    np.testing.assert_allclose(PATH.point(math.pi), c - PATH.radius * u, atol=1e-12)


def test_a_half_circles_rates_are_its_positions_derivatives() -> None:
    eps = 1e-6
    for t in RNG.uniform(0.05, 1.95, 10):
        x_minus, x_plus = PATH(t - eps)[0], PATH(t + eps)[0]
        _, xd, xdd = PATH(t)
        np.testing.assert_allclose((x_plus - x_minus) / (2 * eps), xd, atol=1e-7)
        rates = (PATH(t + eps)[1] - PATH(t - eps)[1]) / (2 * eps)
        np.testing.assert_allclose(rates, xdd, atol=1e-5)


def test_a_planar_half_circle_is_the_papers() -> None:
    """The planar path is (6) as before: no plane of its own."""
    planar = HalfCircle(0.23, (0.72, 0.14), 2.0)
    np.testing.assert_allclose(planar(0.0)[0], [0.72, 0.37], atol=1e-15)
    np.testing.assert_allclose(planar(2.0)[0], [0.72, -0.09], atol=1e-15)
    with pytest.raises(ValueError, match="needs its plane's normal"):
        HalfCircle(0.2, (0.5, 0.3, 0.6), 2.0)


@pytest.mark.parametrize(("m", "n", "redundant"), [(2, 3, ()), (2, 7, ()), (3, 6, ()),
                                                   (3, 7, (2, 4, 5, 6)), (6, 7, (2,))])
def test_the_null_basis_spans_the_jacobians_null_space(m: int, n: int,
                                                       redundant: tuple[int, ...]) -> None:
    """J V = 0 and V of rank r = n − m, for random J; its orthonormal N too."""
    J = ca.SX.sym("J", m, n)
    f = ca.Function("V", [J], [null_basis(J, redundant), orthonormal(null_basis(J, redundant))])
    for _ in range(20):
        Jv = RNG.normal(size=(m, n))
        V, N = (np.array(a) for a in f(Jv))
        assert V.shape == (n, n - m)
        np.testing.assert_allclose(Jv @ V, 0.0, atol=1e-12 * np.abs(V).max())
        np.testing.assert_allclose(N.T @ N, np.eye(n - m), atol=1e-12)
        assert np.linalg.matrix_rank(V) == n - m


def test_the_held_orientations_error_is_its_scaled_gibbs_vector() -> None:
    """fk's last three entries: 2 tan(θ/2)·axis of R_dᵀR (scipy's rotation vector gives θ
    and the axis), zero at R = R_d, ≈ θ·axis near it."""
    arm = PRESETS["panda"]
    q0 = np.array([0.1, -0.4, 0.2, -2.0, 0.3, 1.6, 0.5])
    R0 = ArmModel(arm).rotation(q0, arm.runtime_vector()).full()
    held = arm.with_(orientation=tuple(R0.ravel()))
    model = ArmModel(held)
    p = held.runtime_vector()
    np.testing.assert_allclose(model.fk(q0, p).full().ravel()[3:], 0.0, atol=1e-14)
    for q in q0 + RNG.normal(scale=0.5, size=(10, 7)):
        R = model.rotation(q, p).full()
        vector = Rotation.from_matrix(R0.T @ R).as_rotvec()
        theta = np.linalg.norm(vector)
        np.testing.assert_allclose(model.fk(q, p).full().ravel()[3:],
                                   2 * math.tan(theta / 2) * vector / theta, rtol=1e-9,
                                   atol=1e-12)
    assert held.task_dimension == 6 and held.redundant() == (2,)


def test_a_held_orientation_is_only_a_rotation_of_a_spatial_arm() -> None:
    with pytest.raises(ValueError, match="rotation matrix"):
        PRESETS["panda"].with_(orientation=(1.0,) * 9)
    with pytest.raises(ValueError, match="only of a spatial arm"):
        PRESETS["puma560"].with_(orientation=tuple(np.eye(3).ravel()))


def test_the_suites_spatial_draws_are_tasks_in_reach_and_above_the_table() -> None:
    """Candidates of the Panda's suite: a valid config each, the path within reach and
    LOWEST above the base's plane, 1 to 3 spheres beside the arm (3 coordinates)."""
    base = load_config(EXAMPLE, ["robot.preset='panda'", "requirements.joint_range=true"])
    arm = Arm(base)
    drawn = [t for t in (draw_task(7, k, arm) for k in range(12)) if t is not None]
    assert len(drawn) >= 3
    for task in drawn:
        cfg = _task_config(base, task)
        assert cfg.plant_parameters.spatial and 1 <= len(cfg.obstacles) <= 3
        assert all(len(o.center) == 3 for o in cfg.obstacles)
        points = np.array([task.path.point(a) for a in np.linspace(np.pi / 2, 1.5 * np.pi, 37)])
        assert points[:, 2].min() >= LOWEST
        assert np.linalg.norm(points - arm.shoulder, axis=1).max() <= arm.reach
        assert cfg.virtual_obstacle.safety_distance < cfg.trajectory.radius


@pytest.mark.parametrize("arm", [name for name, p in PRESETS.items() if p.spatial])
def test_a_suite_on_a_spatial_arm_starts_from_the_defaults(arm: str) -> None:
    """`selfmotion suite --robot panda` parses its base before drawing: the defaults' path
    is planar and their virtual safety distance (0.03 m) is inside the Panda's hand
    capsule, so the base gets a placeholder of both (every task draws its own)."""
    base = parse_config(_with_placeholder_path({"robot": {"preset": arm}}))
    assert base.virtual_obstacle.safety_distance > base.plant_parameters.radii[-1]
    with pytest.raises(ConfigError, match="hand capsule radius"):
        parse_config({"robot": {"preset": "panda"}, "trajectory": {
            "center": [0.4, 0.0, 0.5], "radius": 0.1}})


def test_a_drawn_task_that_the_checks_refuse_is_rejected_not_fatal() -> None:
    """A draw whose virtual safety distance is inside the hand's capsule (a path radius
    below the Panda's hand radius leaves no room between them) is one candidate rejected as
    "invalid config"; before, its ConfigError ended the whole suite."""
    base = load_config(EXAMPLE, ["robot.preset='panda'"])
    arm = Arm(base)
    task = next(t for t in (draw_task(7, k, arm) for k in range(12)) if t is not None)
    inside = dataclasses.replace(task, virtual_safety_distance=0.03)
    assert certified(inside, arm) == (None, "invalid config")
