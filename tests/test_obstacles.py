"""h(q), its derivatives, the extended task and the initial configuration (eqs. 11–32)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from selfmotion.controllers.extended_jacobian import extended_task
from selfmotion.controllers.self_motion import null_basis, orthonormal
from selfmotion.cosim.config import parse_config
from selfmotion.cosim.run.task import Task, initial_configuration, protected_circles
from selfmotion.robot import ArmModel
from selfmotion.robot.obstacles import (
    BARRIER_MARGIN,
    JOINT_BAND,
    JOINT_WEIGHT,
    ProtectedCircle,
    objective,
    penalty,
    squared_distance,
)


def segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Reference: distance from c to the segment [a, b], in numpy (broadcasts)."""
    ab, ac = b - a, c - a
    t = np.clip(np.sum(ac * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    return np.linalg.norm(c - (a + t[..., None] * ab), axis=-1)


def clearances(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Reference: clearance of every (circle, link) for joint points 2×4."""
    d = segment_distance(centers[:, None, :], points[:, :-1].T[None], points[:, 1:].T[None])
    return d - radii[:, None]


CFG = parse_config({})
MODEL = ArmModel(CFG.plant_parameters)
CIRCLES = protected_circles(CFG)
RNG = np.random.default_rng(7)
Q = MODEL.q


def fd_gradient(f, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    return np.array([(f(q + eps * e) - f(q - eps * e)) / (2 * eps) for e in np.eye(3)]).T


def outside_configurations(n: int) -> list[np.ndarray]:
    """Random q with every link well outside every protected zone."""
    centers = np.array([c.center for c in CIRCLES])
    radii = np.array([c.radius for c in CIRCLES])
    found = []
    while len(found) < n:
        q = RNG.uniform(-1.5, 1.5, 3)
        if clearances(MODEL.joint_points(q, MODEL.p0).full(), centers, radii).min() > 0.02:
            found.append(q)
    return found


@pytest.mark.parametrize("distance", ["smooth-segment", "line"])
def test_gradient_and_hessian_of_h_by_finite_differences(distance: str) -> None:
    h = objective(MODEL, CIRCLES, distance)
    f = ca.Function("h", [Q], [h, ca.gradient(h, Q), ca.hessian(h, Q)[0]])
    for q in outside_configurations(5):
        value, grad, hess = (np.array(v) for v in f(q))
        numeric = fd_gradient(lambda z: float(f(z)[0]), q).ravel()
        scale = np.abs(numeric).max()  # the line distance can put q deep in a zone: large h
        np.testing.assert_allclose(grad.ravel(), numeric, rtol=1e-6, atol=1e-7 * scale)
        numeric_hess = fd_gradient(lambda z: np.array(f(z)[1]).ravel(), q)
        np.testing.assert_allclose(hess, numeric_hess, rtol=1e-5,
                                   atol=1e-5 * np.abs(numeric_hess).max())


def test_smooth_segment_distance_is_close_to_the_exact_one() -> None:
    a, b = ca.SX.sym("a", 2), ca.SX.sym("b", 2)
    c = ca.SX.sym("c", 2)
    f = {d: ca.Function("d", [c, a, b], [ca.sqrt(squared_distance(c, a, b, d))])
         for d in ("smooth-segment", "segment", "line")}
    for _ in range(50):
        pa, pb, pc = RNG.uniform(-1, 1, (3, 2))
        exact = segment_distance(pc, pa, pb)
        assert float(f["segment"](pc, pa, pb)) == pytest.approx(exact, abs=1e-12)
        assert float(f["line"](pc, pa, pb)) <= exact + 1e-12
        assert abs(float(f["smooth-segment"](pc, pa, pb)) - exact) < 0.05 * np.linalg.norm(
            pb - pa)


def test_penalty_is_finite_inside_a_zone_and_pushes_out() -> None:
    eps = 2 * 0.08 * BARRIER_MARGIN
    D = ca.SX.sym("D")
    f = ca.Function("P", [D], [penalty(D, eps), ca.gradient(penalty(D, eps), D)])
    for d in (-0.1, -2 * eps, -eps, -eps / 2, 0.0, 0.01, 1.0):
        value, slope = (float(v) for v in f(d))
        assert np.isfinite(value) and np.isfinite(slope)
        assert slope > 0  # increasing D (deeper inside) always costs more
    assert float(f(-0.1)[0]) == pytest.approx(10.0)  # −1/D outside
    # C¹ at the switch: the two sides agree.
    below, above = f(-eps * (1 + 1e-9)), f(-eps * (1 - 1e-9))
    assert float(below[0]) == pytest.approx(float(above[0]), rel=1e-6)
    assert float(below[1]) == pytest.approx(float(above[1]), rel=1e-6)
    # h and ∇h stay finite with a link deep inside a zone.
    h = objective(MODEL, [ProtectedCircle("big", (0.3, 0.0), 0.3, (1.0, 1.0, 1.0))])
    g = ca.Function("g", [Q], [h, ca.gradient(h, Q)])
    assert np.all(np.isfinite(np.array(g([0.0, 0.0, 0.0])[1])))


def test_null_vector_and_exact_extended_jacobian() -> None:
    _, V, y, J_a = extended_task(MODEL, CIRCLES, "smooth-segment", "exact")
    f = ca.Function("f", [Q], [MODEL.jacobian(Q, MODEL.p0), V, y, J_a])
    for q in outside_configurations(5):
        J, v, _, ja = (np.array(x) for x in f(q))
        np.testing.assert_allclose(J @ v, 0, atol=1e-14)
        numeric = fd_gradient(lambda z: float(f(z)[2]), q).ravel()
        np.testing.assert_allclose(ja.ravel(), numeric, rtol=1e-5, atol=1e-6)
    J = ca.SX.sym("J", 2, 3)
    assert ca.Function("n", [J], [J @ null_basis(J)])(RNG.normal(size=(2, 3))).full() \
        == pytest.approx(0, abs=1e-14)


@pytest.mark.parametrize("n", [3, 4, 7])
def test_null_basis_spans_the_null_space(n: int) -> None:
    """Eq. (15) generalised: r = n − 2 columns, each in null(J), independent, and for n = 3
    the paper's v_i = (−1)^{i+1} det(J_i); N = orthonormal(V) spans the same space."""
    J = ca.SX.sym("J", 2, n)
    V = null_basis(J)
    N = orthonormal(V)
    f = ca.Function("f", [J], [V, N])
    for _ in range(5):
        j = RNG.normal(size=(2, n))
        v, basis = (np.array(x) for x in f(j))
        assert v.shape == (n, n - 2)
        np.testing.assert_allclose(j @ v, 0, atol=1e-13)
        assert np.linalg.matrix_rank(v) == n - 2
        np.testing.assert_allclose(basis.T @ basis, np.eye(n - 2), atol=1e-13)
        np.testing.assert_allclose(basis @ basis.T, np.eye(n) - np.linalg.pinv(j) @ j,
                                   atol=1e-12)
        if n == 3:
            expected = [np.linalg.det(j[:, [1, 2]]), -np.linalg.det(j[:, [0, 2]]),
                        np.linalg.det(j[:, [0, 1]])]
            np.testing.assert_allclose(v.ravel(), expected, rtol=1e-12)


def test_initial_configuration_and_the_papers_jacobian() -> None:
    task = Task.of(CFG)
    path = task.trajectory
    q0 = initial_configuration(task)
    x0 = MODEL.fk(q0, MODEL.p0).full().ravel()
    assert np.linalg.norm(x0 - path(0.0)[0]) < 1e-9
    _, _, y, exact = extended_task(MODEL, CIRCLES, "smooth-segment", "exact")
    _, _, _, paper = extended_task(MODEL, CIRCLES, "smooth-segment", "paper")
    f = ca.Function("f", [Q], [y, exact, paper])
    y0, exact0, paper0 = (np.array(v).ravel() for v in f(q0))
    assert abs(y0[0]) < 1e-8
    np.testing.assert_allclose(paper0, exact0, rtol=1e-6)  # equal on the manifold y = 0
    off = q0 + np.array([0.0, 0.05, -0.1])
    y1, exact1, paper1 = (np.array(v).ravel() for v in f(off))
    assert abs(y1[0]) > 1e-3
    assert np.linalg.norm(paper1 - exact1) > 1e-3 * np.linalg.norm(exact1)  # not off it


def test_h_keeps_off_the_joint_ranges_only_of_a_run_that_must_keep_them() -> None:
    """With the ranges, h grows by JOINT_WEIGHT·(depth/JOINT_BAND)² within the band next to
    either bound, its gradient pointing back into the range; away from the bounds, and
    without the ranges (the paper's h), it is eq. (20) to the bit."""
    ranges = np.array([[-1.0, 1.0], [-2.0, 0.5], [0.0, 2.5]])
    plain = ca.Function("h", [Q], [objective(MODEL, CIRCLES)])
    kept = ca.Function("h", [Q], [objective(MODEL, CIRCLES, joint_ranges=ranges)])
    extra = ca.Function("g", [Q], [ca.gradient(objective(MODEL, CIRCLES, joint_ranges=ranges)
                                               - objective(MODEL, CIRCLES), Q)])
    middle = ranges.mean(axis=1)
    assert float(kept(middle)) == float(plain(middle))
    for j, side in ((0, 1), (1, 0), (2, 0), (2, 1)):
        for depth in (0.05, 0.2, JOINT_BAND):
            q = middle.copy()
            q[j] = ranges[j, side] + (-depth if side else depth)
            expected = JOINT_WEIGHT * ((JOINT_BAND - depth) / JOINT_BAND) ** 2
            assert float(kept(q)) - float(plain(q)) == pytest.approx(expected, abs=1e-9)
            inward = 1.0 if side == 0 else -1.0
            g = float(extra(q)[j])
            assert g * inward <= 1e-12 and (depth == JOINT_BAND or g * inward < -1e-6)
