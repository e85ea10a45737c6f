"""The self-motion of a 2×3 Jacobian: its null vector (eq. 15) and a descent of h along it.

For the planar arm with a 2-D task, J has a one-dimensional null space spanned by V; n =
V/‖V‖. Gradient projection, the QP's objective and the extended Jacobian's fold hand-over
all descend h(q) (eq. 20) along n:

    −k_h ∇h / κ,   κ = max(nᵀ∇²h n, 1) (``curvature``) or κ = 1 (``none``, eq. 10),

the first a Newton step along the self-motion, so that about a minimum of h its ω² is k_h
however steep the penalties (docs/method.md, "The null gain and the step").
"""

from __future__ import annotations

import casadi as ca


def null_vector(J: ca.SX) -> ca.SX:
    """V of eq. (15) for a 2×3 J: v_i = (−1)^{i+1} det(J_i), J_i = J without column i."""
    cols = [[1, 2], [0, 2], [0, 1]]
    return ca.vertcat(*[(-1) ** i * ca.det(J[:, c]) for i, c in enumerate(cols)])


SCALINGS = ("curvature", "none")


def null_space_descent(h: ca.SX, q: ca.SX, n: ca.SX, gain: float, scaling: str) -> ca.SX:
    """−k_h ∇h / κ (module docstring), rad/s²; n is the unit null vector."""
    if scaling not in SCALINGS:
        raise ValueError(f"unknown scaling {scaling!r}; one of {', '.join(SCALINGS)}")
    grad = ca.gradient(h, q)
    if scaling == "none":
        return -gain * grad
    return -gain * grad / ca.fmax(n.T @ ca.hessian(h, q)[0] @ n, 1)
