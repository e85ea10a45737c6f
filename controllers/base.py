"""What every controller offers the co-simulation master."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np


class Controller(Protocol):
    """A static state-feedback law τ = k(q, q̇, t) tracking a desired trajectory."""

    controls_self_motion: bool
    """Whether the law acts on the null space of J (the stability check counts those modes)."""
    diagnostic_names: tuple[str, ...]
    """Names of the values `diagnostics()` returns; they become columns of results.csv."""

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joint torques (N·m) at time t (s) for joint angles q (rad) and rates q̇ (rad/s)."""
        ...

    def torques(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """`torque` at M points at once: t (M), q and q̇ (M×n) → τ (M×n)."""
        ...

    def gains(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """∂τ/∂[q, q̇] at N points: t (N, s), X = [q, q̇] (N×2n) → N×n×2n, for the stability
        check (e.g. `central_difference_gains` of `torques`)."""
        ...

    def diagnostics(self) -> np.ndarray:
        """Values of `diagnostic_names` at the last `torque` call."""
        ...

    def reset(self) -> None:
        """Forget what earlier calls left behind (a solver's warm start): a run then starts
        as if the law were new."""
        ...

    def bind(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
             ) -> tuple[Callable[[], None], np.ndarray, np.ndarray]:
        """The master's fast path: (step, τ, diagnostics), where step() reads t (1), q, q̇
        from the given arrays and writes τ and the diagnostics arrays in place."""
        ...


def difference_points(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ε (N×2n), the points X ± ε along each coordinate (N·4n × 2n: point i's +ε and −ε
    along coordinate j at rows 4n·i + 2j and 4n·i + 2j + 1)) of central differences."""
    N, nx = X.shape
    eps = 1e-6 * np.maximum(1.0, np.abs(X))  # N×2n
    offsets = np.zeros((N, 2 * nx, nx))
    for j in range(nx):
        offsets[:, 2 * j, j] = eps[:, j]
        offsets[:, 2 * j + 1, j] = -eps[:, j]
    return eps, (X[:, None, :] + offsets).reshape(-1, nx)


def differenced(tau: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """∂τ/∂[q, q̇] (N×n×2n) from τ (N·4n × n) at the points of `difference_points`."""
    N, nx = eps.shape
    tau = tau.reshape(N, nx, 2, -1)
    return np.transpose((tau[:, :, 0] - tau[:, :, 1]) / (2 * eps[:, :, None]), (0, 2, 1))


def central_difference_gains(torques: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                             t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """∂τ/∂[q, q̇] by central differences at N points (N×n×2n), in one batched call."""
    eps, P = difference_points(X)
    n = X.shape[1] // 2
    return differenced(torques(np.repeat(t, 2 * X.shape[1]), P[:, :n], P[:, n:]), eps)
