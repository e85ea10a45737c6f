"""Solving the QP controller's programs: min ½zᵀPz + cᵀz s.t. l ≤ Az ≤ u.

`PersistentOSQP` sets one OSQP problem up once, then updates its data (same sparsity) and
warm-starts it every step; `solve_fresh` calls any solver of qpsolvers afresh, for
comparison. Both return a `QPSolution` with the solver's residuals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # osqp, qpsolvers and scipy.sparse are imported when a QP is solved
    import scipy.sparse as sp

OSQP_INFTY = 1e30
"""OSQP's infinity: bounds beyond it are clipped to it."""


@dataclass(frozen=True)
class QPSolution:
    x: np.ndarray | None
    """The solution, None when the solver found none (or not a finite one)."""
    iterations: int
    status: str
    primal_residual: float
    """max |violation of l ≤ Az ≤ u| at x (NaN: none)."""
    dual_residual: float
    dual: np.ndarray | None = None
    """y of the rows of A (OSQP's sign: > 0 where the upper bound holds, < 0 the lower), the
    solver's own until its next solve (copy it to keep it); None when it gives none."""


NO_SOLUTION = QPSolution(None, 0, "crossed bounds", float("nan"), float("nan"))
"""What a program with some lower bound above its upper bound gets, unsolved."""


def _finite(bound: np.ndarray) -> np.ndarray:
    return np.clip(bound, -OSQP_INFTY, OSQP_INFTY)


def osqp_setup(P: sp.csc_matrix, c: np.ndarray, A: sp.csc_matrix, lower: np.ndarray,
               upper: np.ndarray, settings: Any) -> Any:  # noqa: ANN401 - QPSettings, osqp.OSQP
    """An OSQP problem set up from `settings` (QPSettings: tolerances, iterations,
    polishing), warm-started, bounds clipped to OSQP_INFTY: the one set-up of the master's
    QP and of the QP FMU's generated solver."""
    import osqp

    solver = osqp.OSQP()
    solver.setup(P, c, A, _finite(lower), _finite(upper), verbose=False,
                 eps_abs=settings.eps, eps_rel=settings.eps, polishing=settings.polishing,
                 warm_starting=True, max_iter=settings.max_iter,
                 check_termination=settings.check_termination)
    return solver


class PersistentOSQP:
    """One OSQP problem, set up once, then updated (same sparsity) and warm-started.

    osqp's Python wrapper rebuilds an info namespace and a derivative cache at every
    `update`/`solve`; on the per-step path we call its extension object directly (osqp ≥ 1.0
    has it as `OSQP._solver`), and the public API where it is missing.
    """

    def __init__(self, P: sp.csc_matrix, c: np.ndarray, A: sp.csc_matrix, lower: np.ndarray,
                 upper: np.ndarray, settings: Any) -> None:  # noqa: ANN401 - QPSettings
        self.osqp = osqp_setup(P, c, A, lower, upper, settings)
        ext = getattr(self.osqp, "_solver", None)
        self._ext = ext if all(hasattr(ext, m) for m in ("update_data_vec", "update_data_mat",
                                                           "solve", "info", "solution")) \
            else None
        self._lower = np.empty_like(lower)
        self._upper = np.empty_like(upper)
        self.poisoned = False
        """Its last iterate is not finite (an enormous input): a warm start from it fails."""

    def update(self, c: np.ndarray, lower: np.ndarray, upper: np.ndarray, P_x: np.ndarray,
               A_x: np.ndarray) -> None:
        np.maximum(lower, -OSQP_INFTY, out=self._lower)
        np.minimum(upper, OSQP_INFTY, out=self._upper)
        if self._ext is None:
            self.osqp.update(q=c, l=self._lower, u=self._upper, Px=P_x, Ax=A_x)
            return
        self._ext.update_data_vec(q=c, l=self._lower, u=self._upper)
        self._ext.update_data_mat(P_x=P_x, P_i=None, A_x=A_x, A_i=None)

    def solve(self) -> QPSolution:
        if self._ext is None:
            result = self.osqp.solve(raise_error=False)
            info, x, y = result.info, result.x, result.y
        else:
            self._ext.solve()
            info, x, y = self._ext.info, self._ext.solution.x, self._ext.solution.y
        self.poisoned = not np.all(np.isfinite(x))
        ok = info.status in ("solved", "solved inaccurate") and not self.poisoned
        return QPSolution(x if ok else None, int(info.iter), info.status,
                          float(info.prim_res), float(info.dual_res), y if ok else None)


def solve_fresh(P: sp.csc_matrix, c: np.ndarray, A: sp.csc_matrix, lower: np.ndarray,
                upper: np.ndarray, settings: Any) -> QPSolution:  # noqa: ANN401
    """`qpsolvers.solve_problem` with `settings.solver`, built afresh (P upper triangular)."""
    import qpsolvers
    import scipy.sparse as sp

    P = (P + sp.triu(P, 1).T).toarray()
    A = A.toarray()
    finite_u, finite_l = np.isfinite(upper), np.isfinite(lower)
    G = np.vstack([A[finite_u], -A[finite_l]])
    h = np.concatenate([upper[finite_u], -lower[finite_l]])
    options = {"eps_abs": settings.eps, "eps_rel": settings.eps,
               "polishing": settings.polishing, "max_iter": settings.max_iter,
               "check_termination": settings.check_termination, "verbose": False} \
        if settings.solver == "osqp" else {}
    if settings.solver == "osqp":  # OSQP takes sparse matrices
        P, G = sp.csc_matrix(P), sp.csc_matrix(G)
    solution = qpsolvers.solve_problem(qpsolvers.Problem(P, c, G, h), settings.solver,
                                       **options)
    x = solution.x
    ok = solution.found and x is not None and np.all(np.isfinite(x))
    if not ok:
        return QPSolution(None, 0, "failed", float("nan"), float("nan"))
    return QPSolution(x, 0, "solved", float(solution.primal_residual()),
                      float(solution.dual_residual()))
