"""Initial configurations for a redundant arm: which q puts the tool point at x0."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from selfmotion.robot.feasibility import spread_guesses
from selfmotion.robot.model import ArmModel
from selfmotion.robot.parameters import ArmParameters

GUESSES = ((0.5, -1.2, 0.8), (1.0, -1.5, 1.5), (-0.3, 0.5, 0.5), (0.4, 0.1, 0.0))
"""Seeds for the solver of the 3-joint arm, rad; the best converged solution wins."""


def guesses(params: ArmParameters) -> tuple[tuple[float, ...], ...]:
    """Seeds for an arm: `GUESSES` for a planar 3-joint arm; for other planar arms a
    straight arm, and arms bent evenly both ways (a quarter and a half turn in all); for a
    spatial arm (whose straight pose may be out of its ranges: the Panda's q4) the middle of
    its joint ranges and points about it (robot/feasibility.py `spread_guesses`), rad."""
    n = params.n
    if params.spatial:
        return tuple(tuple(map(float, g)) for g in spread_guesses(params.free_joint_limits))
    if n == 3:
        return GUESSES
    bends = [0.0, 0.5, -0.5, 1.0, -1.0]
    return tuple((0.3, *([b * np.pi / (n - 1)] * (n - 1))) for b in bends)


def constrained_minimum(model: ArmModel, x0: np.ndarray, objective: ca.SX | None = None,
                        constraints: ca.SX | None = None,
                        starts: tuple[tuple[float, ...], ...] | None = None,
                        accept: Callable[[np.ndarray], bool] | None = None) -> np.ndarray:
    """argmin objective(q) (default ½qᵀq) subject to x(q) = x0 and constraints(q) ≤ 0.

    Solved with IPOPT (CasADi nlpsol) from each start (default `guesses`), and again
    from a solution's joints wrapped into (−π, π] where one has turned by 2π; returns the
    solution with the lowest objective that reaches x0 to 1e-9 m (and that `accept`
    accepts, if given). Raises ValueError if none does.
    """
    q = model.q
    f = 0.5 * ca.dot(q, q) if objective is None else objective
    target = model.params.target(np.asarray(x0, dtype=float))
    task = model.fk(q, model.p0) - ca.DM(target)
    g = task if constraints is None else ca.vertcat(task, constraints)
    ubg = np.zeros(g.numel())
    m = task.numel()
    lbg = np.concatenate([np.zeros(m), np.full(g.numel() - m, -np.inf)])
    solver = ca.nlpsol("initial", "ipopt", {"x": q, "f": f, "g": g},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.tol": 1e-12})
    best: tuple[float, np.ndarray] | None = None
    statuses = []
    queue = [np.asarray(g, dtype=float) for g in (starts or guesses(model.params))]
    while queue:
        guess = queue.pop(0)
        sol = solver(x0=ca.DM(guess), lbg=lbg, ubg=ubg)
        q_opt = sol["x"].full().ravel()
        residual = float(np.linalg.norm(model.fk(q_opt, model.p0).full().ravel() - target))
        statuses.append(solver.stats()["return_status"])
        value = float(sol["f"])
        if solver.stats()["success"] and residual <= 1e-9 and np.isfinite(value):
            wrapped = np.mod(q_opt + np.pi, 2 * np.pi) - np.pi
            if not np.allclose(wrapped, q_opt):  # a joint turned by 2π: the same pose,
                queue.append(wrapped)  # which ½qᵀq favours unturned
            if (best is None or value < best[0]) and (accept is None or accept(q_opt)):
                best = (value, q_opt)
    if best is None:
        raise ValueError(f"no configuration puts the tool point at {list(map(float, x0))}: "
                         f"IPOPT returned {', '.join(sorted(set(statuses)))}")
    return best[1]
