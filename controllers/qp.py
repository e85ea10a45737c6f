"""QP controller: the obstacles as inequalities, a quadratic program solved every step.

Decision variables z = [q̈ (n); s_obstacle; s_joint] (rad/s², slacks ≥ 0):

    min  ‖J q̈ + J̇q̇ − w‖² + μ ‖N Nᵀ(q̈ − q̈_n)‖² + c1 Σ s + c2 ‖s‖²
    s.t. ∇D_ij q̈ + q̇ᵀ∇²D_ij q̇ + k1 ∇D_ij q̇ + k0 D_ij ≤ s_obstacle    every obstacle j, link i
         q̈ within the joint position and rate barriers              ± s_joint
         τ_min − Q ≤ A q̈ ≤ τ_max − Q                                 hard
         s ≥ 0

w is the task-space PD reference of eq. (7), N an orthonormal null basis of J (the unit
null vector n when r = n − 2 = 1) and q̈_n the self-motion asked for
(`self_motion_target`): along a self-motion planned collision-free over the whole run, or
descending the paper's h, or (without the objective) damping and a slow descent of ½qᵀq
(docs/qp.md).
The anti-collision rows are the second-order barrier D̈ + k1 Ḋ + k0 D ≤ 0 of D_ij ≤ 0
(robot/obstacles.py, exact segment distance by default), each normalised by ‖∇D_ij‖. The
slacks make every QP feasible: a start inside a zone, or a zone the trajectory crosses, is
paid for by s > 0, reported per step. The torque applied is τ = A q̈ + Q of the solution.

Each constraint kind is a small class that contributes its rows (controllers/
qp_constraints.py); `QPProblem` assembles them once, allocating a slack column per slack
name, into one compiled CasADi function that returns the QP's matrices in OSQP's sparse
format. controllers/qp_solvers.py solves them (OSQP set up once, then updated and
warm-started every step, or any `qpsolvers` solver afresh, for comparison); `QPController`
is the hard → soft → last-good policy.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from selfmotion.controllers.base import (
    central_difference_gains,
    difference_points,
    differenced,
)
from selfmotion.controllers.law import (
    Reference,
    Step,
    TaskSpace,
    shared_subexpressions,
    with_time,
)
from selfmotion.controllers.pseudo_inverse import pseudo_inverse
from selfmotion.controllers.qp_constraints import (
    Constraint,
    JointLimits,
    ObstacleBarrier,
    SelfCollisionBarrier,
    TorqueLimits,
)
from selfmotion.controllers.qp_sensitivity import ActiveSet
from selfmotion.controllers.qp_solvers import (
    NO_SOLUTION,
    PersistentOSQP,
    QPSolution,
    solve_fresh,
)
from selfmotion.controllers.registry import (
    ControllerType,
    Export,
    ExportError,
    Statistics,
)
from selfmotion.controllers.self_motion import (
    PlannedSelfMotion,
    null_basis,
    null_space_descent,
    orthonormal,
    plan_parameter,
)
from selfmotion.controllers.settings import (
    DAMPING,
    STIFFNESS,
    SettingError,
    nonnegative,
    one_of,
    positive,
    require,
)
from selfmotion.controllers.tunable import Tunables, with_symbols
from selfmotion.robot import ArmModel
from selfmotion.robot.compiled import Evaluator, cached
from selfmotion.robot.obstacles import DISTANCES, ProtectedCircle, objective
from selfmotion.robot.parameters import ArmParameters

if TYPE_CHECKING:  # qpsolvers and scipy.sparse are imported where a QP is set up
    import scipy.sparse as sp

QP_ITERATIONS = 100_000
"""OSQP iterations a solve at most: about 20 ms here (0.2 µs each), 40 s over the default
run when every solve takes them all (check_termination = max_iter)."""
PROGRAM_FLAGS = ("-O1",)
"""The programs' libraries are compiled at -O1: 3.6 s each here, 4.9 s at -O2, for 1.88
against 1.69 µs a call (benchmarks/zones.py's QP step is 26 µs): a suite compiles 14."""


@dataclass(frozen=True)
class QPSettings:
    """Weights, gains and solver options: the config's `[qp]` section (docs/config.md)."""

    solver: str = "osqp"
    """A solver name: `osqp` or any of qpsolvers (daqp, quadprog, clarabel, ...)."""
    persistent: bool = True
    """With `osqp`: set up once, then update and warm-start (else qpsolvers, rebuilt per call)."""
    distance: str = "segment"
    """Distance in D_ij for the barriers (robot/obstacles.py)."""
    k0: float = positive(1600.0, STIFFNESS, "1/s²")
    """Barrier stiffness, 1/s²."""
    k1: float = positive(80.0, DAMPING, "1/s")
    """Barrier damping, 1/s: with k0, an approach is braked at ω = 40 s⁻¹ (at 20 s⁻¹ the
    barrier of a link whose end is on the path engaged 25 mm out where the path itself runs
    at a zone, and tracking gave way)."""
    clearance_margin: float = nonnegative(1e-4, 1.0, "m")
    """m added to every protected radius in the barriers."""
    self_motion_weight: float = nonnegative(0.1, 1e6)
    """μ without the objective."""
    objective_weight: float = nonnegative(1e-3, 1e6)
    """μ with the objective: small, so that where the torque limits make tracking and the
    self-motion compete, tracking wins."""
    null_space_objective: bool = True
    """q̈_n follows a self-motion planned collision-free over the whole path (`plan`), or
    descends the paper's h(q) (eq. 20), Newton-scaled (`objective_gain`,
    `objective_damping`); false: only ½qᵀq (`self_motion_stiffness`, `self_motion_damping`)."""
    plan: bool = True
    """With the objective: follow the planned self-motion when one exists (else h)."""
    objective_gain: float = nonnegative(400.0, STIFFNESS, "1/s²")
    """k_h of the descent of h, 1/s²: the self-motion's ω² about a minimum of h."""
    objective_damping: float = nonnegative(40.0, DAMPING, "1/s")
    """k_d with the objective, 1/s."""
    self_motion_damping: float = nonnegative(20.0, DAMPING, "1/s")
    """k_d without the objective, 1/s."""
    self_motion_stiffness: float = nonnegative(25.0, STIFFNESS, "1/s²")
    """k_h of the descent of ½qᵀq without the objective, 1/s² (0: none)."""
    slack_linear: float = positive(1e6, 1e12)
    """c1: exact-penalty weight of the slacks."""
    slack_quadratic: float = positive(1e3, 1e12)
    """c2."""
    joint_position_limits: bool | None = None
    """Barriers on the joint ranges (else only the rate barriers). Unset: as
    `requirements.joint_range` (cosim/config/parse.py), off by default: the paper's task,
    and most tasks of a planar suite, leave the PUMA's ranges, and a law that keeps them
    gives up tracking there (docs/qp.md); a run that must keep them has the QP keep them."""
    max_joint_rate: float = positive(8.0, 1e3, "rad/s")
    """|q̇| bound of the rate barrier, rad/s: a bound against runaway, not a published
    figure of the PUMA 560 (the paper's motion needs 3.5 rad/s at θ5)."""
    joint_barrier_gain: float = positive(20.0, DAMPING, "1/s")
    """Rate barrier q̈ ≤ g (q̇_max − q̇), 1/s; the position barrier uses k0, k1."""
    eps: float = positive(1e-7, 1.0)
    """OSQP eps_abs = eps_rel: rows hold to about this (OSQP's default, 1e-3, lets the
    constraints be violated visibly)."""
    max_iter: int = positive(4000, QP_ITERATIONS)
    check_termination: int = positive(5, QP_ITERATIONS)
    """OSQP: iterations between termination checks."""
    polishing: bool = False
    """OSQP: polish on the active set (OSQP 1.1 then prints to stdout at every solve)."""
    torque_limits: tuple[float, ...] | None = positive(None, 1e6, "N·m")
    """|τ| bounds, one per joint, N·m; default the arm's (robot/presets.py; the PUMA 560's
    186.4, 89.4, 20.1 from Armstrong et al. 1986)."""

    def __post_init__(self) -> None:
        if self.solver != "osqp":
            import qpsolvers
        if self.solver != "osqp" and self.solver not in qpsolvers.available_solvers:
            raise SettingError("solver", f"unknown or uninstalled solver {self.solver!r}; "
                               f"installed: osqp (persistent), "
                               f"{', '.join(qpsolvers.available_solvers)} (qpsolvers)")
        one_of(self.distance, DISTANCES, "distance")


def self_motion_target(q: ca.SX, qd: ca.SX, N: ca.SX, settings: QPSettings,
                       objective: ca.SX | None,
                       planned: tuple[ca.SX, ca.SX] | None = None) -> ca.SX:
    """q̈_n, whose null-space component (along N's columns) the QP's cost asks for, rad/s².

    Along a planned self-motion (q_ref, q̇_ref): q̈_n = k_h (q_ref − q) + k_d (q̇_ref − q̇).
    With the objective h: q̈_n = −k_d q̇ − k_h ∇h / max(c, 1), the gradient
    projection of eq. (10) with the step scaled by the curvature of h along the
    self-motion (controllers/self_motion.py), so that the self-motion about a minimum of h
    has ω² = k_h however steep the penalties are. Without: −k_d q̇ − k_h q.
    """
    if planned is not None:
        q_ref, qd_ref = planned
        return settings.objective_gain * (q_ref - q) + settings.objective_damping * (qd_ref - qd)
    if objective is None:
        return -settings.self_motion_damping * qd - settings.self_motion_stiffness * q
    return -settings.objective_damping * qd + null_space_descent(
        objective, q, N, settings.objective_gain, "curvature")


def qp_matrices(name: str, model: ArmModel, reference: Reference, kp: ca.SX, kv: ca.SX,
                constraints: list[Constraint],
                settings: QPSettings, soft: bool, p: ca.SX, objective: ca.SX | None = None,
                plan: Callable[[ca.SX], tuple[ca.SX, ca.SX]] | None = None) -> ca.Function:
    """``name(t, q, q̇[, t_plan], p) → (P, c, A, l, u, A(q) column-major, Q)``: the QP's
    matrices, P upper triangular, P and A sparse; `settings`' numbers, the gains, the zones
    and the plan elements of p. With `soft`, the rows of soft constraints get their slack
    (z = [q̈; s]); without, every row is hard (z = q̈)."""
    task = TaskSpace(model)
    q, qd = model.q, model.qd
    J = task.J
    b = task.w(kp, kv) - task.jdot_qdot
    N = orthonormal(null_basis(J, model.params.redundant()))
    # N Nᵀ = I − J⁺J; for r > 1 the latter, which holds where the basis degenerates
    # (controllers/self_motion.py `null_basis`) as long as J has full rank.
    projector = N @ N.T if N.shape[1] == 1 else \
        ca.SX.eye(model.n) - pseudo_inverse(J) @ J
    mu = settings.objective_weight if settings.null_space_objective else \
        settings.self_motion_weight
    t = ca.SX.sym("t_plan")
    qdd_n = self_motion_target(q, qd, N, settings, objective, None if plan is None else plan(t))
    rows = [constraint.rows(model) for constraint in constraints]
    # One slack column per slack name, in the order the names come (soft only).
    slacks = list(dict.fromkeys(r.slack for r in rows if r.slack is not None)) \
        if soft else []
    ns = len(slacks)
    # ½zᵀPz + cᵀz equals the objective up to a constant.
    P = ca.diagcat(2 * (J.T @ J + mu * projector),
                   2 * settings.slack_quadratic * ca.SX.eye(ns))
    c = ca.vertcat(-2 * J.T @ b - 2 * mu * projector @ qdd_n,
                   settings.slack_linear * ca.SX.ones(ns))
    blocks, lower, upper = [], [], []
    for r in rows:
        k = r.G.shape[0]
        low = -ca.inf * ca.SX.ones(k) if r.lower is None else r.lower
        if r.slack is None or not soft:
            blocks.append(ca.horzcat(r.G, ca.SX.zeros(k, ns)))
            lower.append(low)
            upper.append(r.upper)
            continue
        column = ca.SX.zeros(k, ns)
        column[:, slacks.index(r.slack)] = 1
        # G q̈ − s ≤ upper, and G q̈ + s ≥ lower for rows bounded below too.
        blocks.append(ca.horzcat(r.G, -column))
        lower.append(-ca.inf * ca.SX.ones(k))
        upper.append(r.upper)
        if r.lower is not None:
            blocks.append(ca.horzcat(r.G, column))
            lower.append(r.lower)
            upper.append(ca.inf * ca.SX.ones(k))
    if ns:
        blocks.append(ca.horzcat(ca.SX.zeros(ns, model.n), ca.SX.eye(ns)))  # s ≥ 0
        lower.append(ca.SX.zeros(ns))
        upper.append(ca.inf * ca.SX.ones(ns))
    pa = ca.DM(model.p0)
    outputs = [ca.triu(P), c, ca.vertcat(*blocks), ca.vertcat(*lower), ca.vertcat(*upper),
               ca.vec(model.inertia(q, pa)), model.bias(q, qd, pa)]
    planned = [t] if plan is not None else []
    f = ca.Function(name, [q, qd, task.xd, task.xd_dot, task.xd_ddot, *planned, p],
                    shared_subexpressions(outputs, dense=False))
    return with_time(f, reference, [*planned, p])


class QPProblem:
    """The QP's matrices as one compiled function of (t, q, q̇[, t_plan], p) (`qp_matrices`),
    from the cache when made before from the same structure (`key`): P upper triangular and
    A in fixed CSC sparsity (`P_pattern`, `A_pattern`), p set to `values` once."""

    def __init__(self, name: str, key: list, build: Callable[[], ca.Function], planned: bool,
                 values: np.ndarray) -> None:
        self._build = build
        self.data = Evaluator(cached(name, key, lambda: self.timed, PROGRAM_FLAGS), dense=False)
        self.data.inputs[-1][:] = values
        f = self.data.function
        self.P_pattern, self.A_pattern = _pattern(f.sparsity_out(0)), _pattern(f.sparsity_out(2))
        self.planned = planned
        self.solver: PersistentOSQP | None = None

    @functools.cached_property
    def timed(self) -> ca.Function:
        """(t, q, q̇[, t_plan], p) → the matrices: what is compiled, here and in its FMU."""
        return self._build()

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        e = self.data
        e.inputs[0][0] = t
        e.inputs[1][:] = q
        e.inputs[2][:] = qd
        if self.planned:
            e.inputs[3][0] = t
        e()

    def evaluate_many(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
                      ) -> tuple[np.ndarray, ...]:
        """The matrices at M points in one call, dense: P (M×nz×nz, both triangles), c,
        A (M×rows×nz), l, u, A(q) (M×n×n) and Q (M×n)."""
        M = len(t)
        out = [np.empty((M, len(o))) for o in self.data.outputs]
        for m in range(M):  # a call each: CasADi's map over thousands builds for seconds
            self.evaluate(float(t[m]), q[m], qd[m])
            for o, value in zip(out, self.data.outputs, strict=True):
                o[m] = value
        P = self.P_pattern.dense(out[0])
        P += np.triu(P, 1).transpose(0, 2, 1)
        n = q.shape[1]
        return (P, out[1], self.A_pattern.dense(out[2]), out[3], out[4],
                out[5].reshape(M, n, n).transpose(0, 2, 1), out[6])

    def matrices(self) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """P (upper triangle) and A as SciPy CSC matrices from the last evaluation."""
        out = self.data.outputs
        return self.P_pattern.matrix(out[0]), self.A_pattern.matrix(out[2])

    def solve(self, settings: QPSettings) -> QPSolution:
        """The last evaluation's program solved: by persistent OSQP (set up at the first
        call, then updated and warm-started) or, with `settings.persistent` off or another
        solver, afresh through qpsolvers."""
        P_x, c, A_x, lower, upper = self.data.outputs[:5]
        if np.any(lower > upper):  # e.g. a joint's position and rate bounds cross: no solution
            return NO_SOLUTION
        if settings.solver != "osqp" or not settings.persistent:
            P, A = self.matrices()
            return solve_fresh(P, c.copy(), A, lower.copy(), upper.copy(), settings)
        if self.solver is None:
            P, A = self.matrices()
            self.solver = PersistentOSQP(P, c, A, lower, upper, settings)
        else:
            self.solver.update(c, lower, upper, P_x, A_x)
        solution = self.solver.solve()
        if self.solver.poisoned:  # the next solve starts afresh (the QP's FMU: cold)
            self.solver = None
        return solution


@dataclass(frozen=True)
class _Pattern:
    shape: tuple[int, int]
    indices: np.ndarray
    indptr: np.ndarray

    def matrix(self, values: np.ndarray) -> sp.csc_matrix:
        import scipy.sparse as sp

        return sp.csc_matrix((values.copy(), self.indices, self.indptr), shape=self.shape)

    def dense(self, values: np.ndarray) -> np.ndarray:
        """M×rows×columns from M rows of nonzeros (column-major, this pattern)."""
        out = np.zeros((len(values), *self.shape))
        columns = np.repeat(np.arange(self.shape[1]), np.diff(self.indptr))
        out[:, self.indices, columns] = values
        return out


def _pattern(s: ca.Sparsity) -> _Pattern:
    return _Pattern((s.size1(), s.size2()), np.array(s.row(), dtype=np.int64),
                    np.array(s.colind(), dtype=np.int64))


class QPController:
    """τ(t, q, q̇) from the QP.

    Every step the hard QP (all rows hard) is solved; if it has no solution (a start inside
    a protected zone, limits that cannot all hold) or the solver stops at its iteration
    limit, the soft QP (slacks with a heavy penalty) is solved instead and its violation
    reported. If that fails too, the last good q̈ is kept and τ clipped to its limits.
    Diagnostics per step: solve time (µs, both QPs), iterations, the largest violation
    (slack of the soft rows, or N·m past a torque limit), soft (1 when the soft QP was
    used) and fallback (1 when the last good q̈ was kept).
    """

    controls_self_motion = True
    diagnostic_names: tuple[str, ...] = ("qp_solve_us", "qp_iterations", "qp_violation", "qp_soft",
                        "qp_fallback")

    def __init__(self, model: ArmModel, reference: Reference, kp: float, kv: float,
                 circles: list[ProtectedCircle], settings: QPSettings | None = None,
                 distance: str = "smooth-segment", plan: PlannedSelfMotion | None = None
                 ) -> None:
        self.settings = s = settings or QPSettings()
        P = model.params
        self.tau_max = P.free_torque_limits if s.torque_limits is None \
            else np.asarray(s.torque_limits)
        self.tunables = t = Tunables()
        kp_p, kv_p = t.scalar("controller.kp", kp), t.scalar("controller.kv", kv)
        symbolic = with_symbols(s, **{name: t.scalar(f"qp.{name}", getattr(s, name))
                                      for name in tunable_settings(s)})
        tau_max = t.vector("qp.torque_limits", self.tau_max)
        zones = t.circles(circles)
        plan = plan if s.null_space_objective else None
        planned = None if plan is None else plan.tunable(t)
        reference = t.reference(reference)

        def build(name: str, soft: bool) -> ca.Function:
            ranges = P.free_joint_limits if s.joint_position_limits else \
                np.array([[-np.inf, np.inf]] * model.n)
            sm = symbolic
            constraints: list[Constraint] = [
                ObstacleBarrier(c, s.distance, sm.k0, sm.k1, sm.clearance_margin)
                for c in zones]
            if P.self_collision:
                constraints.append(SelfCollisionBarrier(s.distance, sm.k0, sm.k1,
                                                        sm.clearance_margin))
            constraints.append(JointLimits(ranges, sm.max_joint_rate, sm.k0, sm.k1,
                                           sm.joint_barrier_gain))
            constraints.append(TorqueLimits(tau_max))
            h = None
            if s.null_space_objective:
                h = objective(model, zones, distance,
                              ranges if s.joint_position_limits else None)
            return qp_matrices(name, model, reference, kp_p, kv_p, constraints, sm, soft,
                               t.symbol, h, planned)

        structure = [P, distance, s.distance, s.null_space_objective, s.joint_position_limits,
                     t.names]
        self.hard, self.soft = (
            QPProblem(f"{name}_t", ["QPProblem", name, structure],
                      functools.partial(build, name, soft), plan is not None, t.values)
            for name, soft in (("qp_data", False), ("qp_soft_data", True)))
        self.n = model.n
        self._last_qdd = np.zeros(self.n)
        self._solved: tuple[QPProblem | None, np.ndarray | None] = (None, None)
        """The program the last `torque` solved (None: q̈ held) and its duals (the solver's:
        `gains` copies them; a run's steps only point at them)."""
        self._tau = np.zeros(self.n)
        self._diagnostics = np.zeros(len(self.diagnostic_names))

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        self.hard.evaluate(t, q, qd)
        solution = self.hard.solve(self.settings)
        iterations = solution.iterations
        problem, soft = self.hard, False
        if solution.x is None:
            problem, soft = self.soft, True
            problem.evaluate(t, q, qd)
            solution = problem.solve(self.settings)
            iterations += solution.iterations
        z = solution.x
        inertia, bias = problem.data.outputs[5].reshape(self.n, self.n, order="F"), \
            problem.data.outputs[6]
        fallback = z is None
        self._solved = (None if fallback else problem, solution.dual)
        qdd = self._last_qdd if z is None else z[:self.n]
        tau = bias.copy()  # τ = A q̈ + Q summed as the QP's FMU sums it (fmu/c/qp_model.c)
        for j in range(self.n):
            tau += inertia[:, j] * qdd[j]
        if z is None:  # the violation: the N·m clipped off (a NaN would stop the run)
            violation = max(0.0, float(np.max(np.abs(tau) - self.tau_max)))
            tau = np.clip(tau, -self.tau_max, self.tau_max)
        else:
            self._last_qdd = qdd.copy()
            slack = float(np.max(z[self.n:])) if soft else 0.0
            violation = max(0.0, slack, float(np.max(np.abs(tau) - self.tau_max)))
        elapsed = time.perf_counter() - start
        self._diagnostics[:] = (elapsed * 1e6, iterations, violation, float(soft),
                                float(fallback))
        return tau

    def torques(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ at M points, one QP each, each warm-started from the one before (neighbouring
        points give neighbouring solutions); the controller is reset before and after."""
        self.reset()
        out = np.empty((len(t), self.n))
        for i in range(len(t)):
            out[i] = self.torque(float(t[i]), q[i], qd[i])
        self.reset()
        return out

    def gains(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """∂τ/∂[q, q̇] at N points (N×n×2n). Each point's program is solved as `torques`
        solves it, then its solution differentiated on its active set
        (controllers/qp_sensitivity.py) by central differences of the reduced KKT system
        with the program's matrices at X ± ε, all in one batch: the QP's own derivative,
        and no QP solve beyond the N. Where the last good q̈ was kept, q̈ is held. Without
        persistent OSQP (no duals): central differences of `torques`."""
        s = self.settings
        if s.solver != "osqp" or not s.persistent:
            return central_difference_gains(self.torques, t, X)
        n = self.n
        solved = []
        self.reset()
        for i in range(len(t)):
            self.torque(float(t[i]), X[i, :n], X[i, n:])
            problem, dual = self._solved
            solved.append(((problem, None if dual is None else dual.copy()),
                           self._last_qdd.copy()))
        self.reset()
        eps, points = difference_points(X)
        per_point = 2 * X.shape[1]
        base = np.repeat(np.arange(len(t)), per_point)
        times = np.repeat(t, per_point)
        tau = np.empty((len(points), n))
        for problem in (self.hard, self.soft, None):
            mine = np.array([i for i, ((p, _), _) in enumerate(solved) if p is problem], int)
            if not len(mine):
                continue
            at = np.flatnonzero(np.isin(base, mine))
            P, c, A, lower, upper, inertia, bias = (problem or self.hard).evaluate_many(
                times[at], points[at, :n], points[at, n:])
            if problem is None:  # q̈ held, τ clipped as `torque` clips it
                qdd = np.array([solved[i][1] for i in base[at]])
                tau[at] = np.clip((inertia @ qdd[:, :, None])[:, :, 0] + bias,
                                  -self.tau_max, self.tau_max)
                continue
            duals = [y for i in mine if (y := solved[i][0][1]) is not None]
            try:
                if len(duals) < len(mine):
                    raise np.linalg.LinAlgError("a solution without duals")
                z = ActiveSet.of(duals).solutions(np.searchsorted(mine, base[at]), P, c, A,
                                                  lower, upper)
            except np.linalg.LinAlgError:  # a singular reduced program: no active-set view
                return central_difference_gains(self.torques, t, X)
            tau[at] = (inertia @ z[:, :n, None])[:, :, 0] + bias
        return differenced(tau, eps)

    def diagnostics(self) -> np.ndarray:
        return self._diagnostics

    def reset(self) -> None:
        """No warm start and no last good q̈: the next solve is a new controller's."""
        self.hard.solver = self.soft.solver = None
        self._last_qdd = np.zeros(self.n)

    def bind(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
             ) -> tuple[Step, np.ndarray, np.ndarray]:
        def step() -> None:
            self._tau[:] = self.torque(t[0], q, qd)

        return step, self._tau, self._diagnostics


def tunable_settings(settings: QPSettings) -> tuple[str, ...]:
    """The settings the QP's matrices read from p (`qp.<name>`): those of its barriers and
    slacks, and of its self-motion with or without the objective."""
    self_motion = ("objective_weight", "objective_gain", "objective_damping") \
        if settings.null_space_objective else \
        ("self_motion_weight", "self_motion_damping", "self_motion_stiffness")
    return ("k0", "k1", "clearance_margin", "slack_linear", "slack_quadratic",
            "max_joint_rate", "joint_barrier_gain", *self_motion)


def _check(settings: QPSettings, arm: ArmParameters, configured: bool) -> None:
    limits = settings.torque_limits
    require(limits is None or len(limits) == arm.n, "torque_limits",
            f"needs {arm.n} entries, one per joint of {arm.name} (robot.preset), got "
            f"{0 if limits is None else len(limits)}")


def _export(e: Export) -> Path:
    """The QP's FMU: OSQP's generated code inside (controllers/qp_fmu.py)."""
    from selfmotion.controllers.qp_fmu import build_qp_controller_fmu

    assert isinstance(e.controller, QPController), "the export of a QP"
    s = e.controller.settings
    wrong = [f"qp.{key} = {value}" for key, value, ok in (
        ("solver", repr(s.solver), s.solver == "osqp"), ("persistent", "false", s.persistent),
        ("polishing", "true", not s.polishing)) if not ok]
    if wrong:
        raise ExportError(
            f"{', '.join(wrong)}: the QP's FMU carries OSQP's generated code, set up once "
            "and warm-started, which does not polish; export with qp.solver = \"osqp\", "
            "qp.persistent = true, qp.polishing = false")
    qp = e.controller
    parameters, p_of = e.task.of(qp.tunables.names, qp.tunables.values, plan_parameter)
    spec = dataclasses.replace(e.spec, parameters=parameters)
    e.log(f"building the controller FMU {spec.model_identifier}")
    return build_qp_controller_fmu(spec, qp, p_of, e.q0, e.path, e.fmi)


def _figures(stats: Statistics, settings: QPSettings) -> dict:
    return {"qp": {
        "solver": settings.solver, "persistent": settings.persistent,
        "median_solve_us": stats.median_us, "p99_solve_us": stats.p99_us,
        "max_iterations": int(stats.max_abs["qp_iterations"]),
        "infeasible_steps": stats.positive_steps["qp_soft"],
        "fallback_steps": stats.positive_steps["qp_fallback"],
        "max_constraint_violation": stats.max_abs["qp_violation"],
    }}


CONTROLLER = ControllerType(
    "qp", "a QP (OSQP) per step: the anti-collision constraints as inequalities",
    lambda c: QPController(c.model, c.reference, c.gains.kp, c.gains.damping, c.circles,
                           c.settings, c.gains.distance, c.plan()),
    order=4, section="qp", settings=QPSettings, check=_check, figures=_figures,
    plans=lambda s, arm: s.null_space_objective and s.plan,
    keeps_joint_ranges=lambda s: s.joint_position_limits, export=_export,
)
