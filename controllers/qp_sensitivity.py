"""How a QP's solution moves with the state: the solution differentiated on its active set.

At a solution z* of min ½zᵀPz + cᵀz s.t. l ≤ Az ≤ u, the rows whose dual y is not zero
hold as equalities (G z = b: the upper bound where y > 0, the lower where y < 0), and near
the state where the active set stays the same z* is the solution of the equality-
constrained program, the linear KKT system

    [[P, Gᵀ], [G, 0]] [z; ν] = [−c; b].

`ActiveSet.solutions` solves that system, batched, with the program's matrices evaluated at
other states (e.g. ±ε along each coordinate: the stability check's central differences,
controllers/base.py), so the derivative is the program's own to rounding instead of that
of an iterative solver's answers, each within its tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ACTIVE_DUAL = 1e-7
"""A row is active where |y| exceeds this times max(1, max |y|) (OSQP's duals of inactive
rows are zero to its tolerance, 1e-7 by default)."""
REGULARISATION = 1e-12
"""−δ in the KKT system's lower right block: a unique ν where active rows are dependent."""


@dataclass(frozen=True)
class ActiveSet:
    """The active rows of the solutions of a batch of programs (one per point)."""

    rows: np.ndarray
    """N×k: the active rows of each point's program, padded with 0 (k: the most of any)."""
    upper: np.ndarray
    """N×k: the row holds at its upper bound (else its lower)."""
    used: np.ndarray
    """N×k: an active row, not padding."""

    @classmethod
    def of(cls, duals: list[np.ndarray]) -> ActiveSet:
        """From each point's dual y (OSQP's sign convention)."""
        active = [np.flatnonzero(np.abs(y) > ACTIVE_DUAL * max(1.0, float(np.max(np.abs(y),
                                                                              initial=0.0))))
                  for y in duals]
        k = max((len(a) for a in active), default=0)
        rows = np.zeros((len(duals), k), dtype=int)
        upper = np.zeros((len(duals), k), dtype=bool)
        used = np.zeros((len(duals), k), dtype=bool)
        for i, (a, y) in enumerate(zip(active, duals, strict=True)):
            rows[i, :len(a)], upper[i, :len(a)], used[i, :len(a)] = a, y[a] > 0, True
        return cls(rows, upper, used)

    def solutions(self, point: np.ndarray, P: np.ndarray, c: np.ndarray, A: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """z (M×nz) of the equality-constrained programs: program m (P: M×nz×nz symmetric,
        c: M×nz, A: M×rows×nz, bounds M×rows) with the active set of point `point[m]`.
        numpy's LinAlgError where a KKT system is singular."""
        M, nz = c.shape
        rows, used = self.rows[point], self.used[point]
        G = np.take_along_axis(A, rows[:, :, None], axis=1) * used[:, :, None]
        b = np.where(used, np.where(self.upper[point], np.take_along_axis(upper, rows, axis=1),
                                    np.take_along_axis(lower, rows, axis=1)), 0.0)
        k = rows.shape[1]
        kkt = np.zeros((M, nz + k, nz + k))
        kkt[:, :nz, :nz], kkt[:, :nz, nz:], kkt[:, nz:, :nz] = P, np.swapaxes(G, 1, 2), G
        kkt[:, nz + np.arange(k), nz + np.arange(k)] = np.where(used, -REGULARISATION, 1.0)
        rhs = np.concatenate([-c, b], axis=1)
        return np.linalg.solve(kkt, rhs[:, :, None])[:, :nz, 0]
