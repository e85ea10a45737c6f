"""The half-circle of eq. (6) with a bang-bang α(t)."""

from __future__ import annotations

import numpy as np
import pytest

from selfmotion.cosim.run.trajectory import HalfCircle

PATH = HalfCircle(0.23, (0.72, 0.14), 2.0)


def test_from_top_anticlockwise_to_bottom_at_rest() -> None:
    x0, v0, _ = PATH(0.0)
    x1, v1, _ = PATH(2.0)
    np.testing.assert_allclose(x0, [0.72, 0.37], atol=1e-15)
    np.testing.assert_allclose(x1, [0.72, -0.09], atol=1e-15)
    np.testing.assert_allclose(v0, 0, atol=1e-15)
    np.testing.assert_allclose(v1, 0, atol=1e-15)
    assert PATH(0.5)[0][0] < 0.72  # anticlockwise from the top goes left first
    np.testing.assert_allclose(PATH(3.0)[0], x1)  # held after T


@pytest.mark.parametrize("t", [0.1, 0.7, 0.999, 1.001, 1.6, 1.95])
def test_velocity_and_acceleration_are_consistent(t: float) -> None:
    eps = 1e-6
    (xp, vp, _), (xm, vm, _) = PATH(t + eps), PATH(t - eps)
    _, v, a = PATH(t)
    np.testing.assert_allclose((xp - xm) / (2 * eps), v, atol=1e-7)
    np.testing.assert_allclose((vp - vm) / (2 * eps), a, atol=1e-5)
    assert np.linalg.norm(PATH(t)[0] - [0.72, 0.14]) == pytest.approx(0.23)
