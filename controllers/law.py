"""A control law as one compiled CasADi function, called on preallocated buffers.

Every law here has the form ``law(q, qd, xd, xd_dot, xd_ddot, p) → (tau, diagnostics)``,
p the task's numbers (controllers/tunable.py: the gains, the zones, the law's settings). It
is composed with the desired trajectory's own CasADi expressions (its numbers in p too)
into ``law(t, q, qd, p)`` and generated as C, so a step costs one call with no Python
arithmetic. The C is cached by what the law is made from (its class, the arm, the shape of
its task and p's names, robot/compiled.py `cached`), not by p's values: a law made before
for any task of that shape is loaded without building its expressions, which `law` and
`timed` build on demand.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Protocol

import casadi as ca
import numpy as np

from selfmotion.controllers.base import central_difference_gains
from selfmotion.controllers.tunable import Tunables
from selfmotion.robot import ArmModel
from selfmotion.robot.compiled import Evaluator, cached


class Reference(Protocol):
    """A desired trajectory: numbers at t, and the same as CasADi expressions of t; the
    half-circle of eq. (6) by its radius (m), centre (m) and duration (s)."""

    @property
    def radius(self) -> float: ...

    @property
    def center(self) -> tuple[float, ...]: ...

    @property
    def duration(self) -> float: ...

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def symbolic(self, t: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]: ...


def with_time(f: ca.Function, reference: Reference, rest: list[ca.SX]) -> ca.Function:
    """``f(q, qd, xd, xd_dot, xd_ddot, *rest) → f_t(t, q, qd, *rest)`` with x_d(t) composed
    in; `rest` are the very symbols of f's last inputs, of which the reference's numbers
    may be elements (p)."""
    t = ca.SX.sym("t")
    q, qd = (ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(2))
    inputs = [t, q, qd, *rest]
    names = ["t", f.name_in(0), f.name_in(1), *[f.name_in(i) for i in range(5, f.n_in())]]
    return ca.Function(f"{f.name()}_t", inputs, f.call([q, qd, *reference.symbolic(t), *rest]),
                       names, [f.name_out(j) for j in range(f.n_out())])


Step = Callable[[], None]


class TaskSpace:
    """Symbols of the desired trajectory and the task-space PD reference of eq. (7)."""

    def __init__(self, model: ArmModel) -> None:
        self.model = model
        self.p = ca.DM(model.p0)
        k = model.params.dimension
        self.xd, self.xd_dot, self.xd_ddot = (ca.SX.sym(n, k)
                                              for n in ("xd", "xd_dot", "xd_ddot"))
        q, qd = model.q, model.qd
        self.J = model.jacobian(q, self.p)
        self.x = model.fk(q, self.p)
        self.jdot_qdot = model.jdot_qdot(q, qd, self.p)

    def w(self, kp: ca.SX, kv: ca.SX) -> ca.SX:
        """w = ẍ_d + Kv (ẋ_d − J q̇) + Kp (x_d − x), eq. (7); a held orientation's rows
        with φ_d = 0 (`ArmParameters.target`)."""
        target = self.model.params.target
        return (target(self.xd_ddot) + kv * (target(self.xd_dot) - self.J @ self.model.qd)
                + kp * (target(self.xd) - self.x))

    def torque(self, qdd: ca.SX) -> ca.SX:
        """τ = A q̈ + Q, eq. (5), with the controller's model."""
        m = self.model
        return m.inertia(m.q, self.p) @ qdd + m.bias(m.q, m.qd, self.p)

    def function(self, name: str, p: ca.SX, tau: ca.SX, diagnostics: ca.SX | None = None
                 ) -> ca.Function:
        """``name(q, qd, xd, xd_dot, xd_ddot, p) → (tau[, diagnostics])``."""
        m = self.model
        outputs = [tau] if diagnostics is None else [tau, diagnostics]
        return ca.Function(name, [m.q, m.qd, self.xd, self.xd_dot, self.xd_ddot, p],
                           shared_subexpressions(outputs),
                           ["q", "qd", "xd", "xd_dot", "xd_ddot", "p"],
                           ["tau", "diagnostics"][:len(outputs)])


def shared_subexpressions(outputs: list[ca.SX], dense: bool = True) -> list[ca.SX]:
    """`outputs` (made dense, unless not `dense`) with their common subexpressions merged
    across all of them, not only within each (half the instructions of the extended
    Jacobian's τ and diagnostics): the same operations on the same operands, so the same
    numbers to the bit."""
    shaped = [ca.densify(o) for o in outputs] if dense else outputs
    merged = ca.cse(ca.vertcat(*[o.nz[:] if o.nnz() else ca.SX(0, 1) for o in shaped]))
    split, start = [], 0
    for o in shaped:
        split.append(ca.SX(o.sparsity(), merged[start:start + o.nnz()]))
        start += o.nnz()
    return split


MAP_BLOCK = 256
"""Points per call of a law mapped over many (`CompiledLaw.torques`)."""


class CompiledLaw:
    """τ(t, q, q̇) from a law function; `diagnostics()` are those of the last call.

    A subclass declares its numbers in `self.tunables` (controllers/tunable.py: the gains as
    `controller.kp`, `controller.kv`, its settings, its zones), then calls this with the
    law's name, its structure (what else the expressions are made from: the arm, the
    distance, …) and the reference; `build()` gives the law's expressions in those
    symbols."""

    controls_self_motion = False
    diagnostic_names: tuple[str, ...] = ()
    tunables: Tunables

    def __init__(self, name: str, structure: object, reference: Reference) -> None:
        self._reference = self.tunables.reference(reference)
        self.key = [type(self).__name__, structure, self.tunables.names]
        """What the law's C is made from (robot/compiled.py `cached`): never p's values."""
        self._eval = Evaluator(cached(f"{name}_t", self.key, lambda: self.timed))
        self._eval.inputs[3][:] = self.tunables.values
        outputs = self._eval.outputs
        self._tau = outputs[0]
        self._diagnostics = outputs[1] if len(outputs) > 1 else np.zeros(0)

    def build(self) -> ca.Function:
        """``law(q, qd, xd, xd_dot, xd_ddot, p) → (tau[, diagnostics])``, its expressions."""
        raise NotImplementedError

    @functools.cached_property
    def law(self) -> ca.Function:
        return self.build()

    @functools.cached_property
    def timed(self) -> ca.Function:
        """``law(t, q, q̇, p) → (τ, diagnostics)``: what is compiled."""
        return with_time(self.law, self._reference, [self.tunables.symbol])

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        t_in, q_in, qd_in = self._eval.inputs[:3]
        t_in[0] = t
        q_in[:] = q
        qd_in[:] = qd
        self._eval()
        return self._tau.copy()

    def torques(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ at M points: the compiled law mapped over them, MAP_BLOCK points a call (a map
        holds a work array per point: the Panda's extended Jacobian anchored to its plan,
        mapped over the stability check's 10 000 points at once, took 16 GB)."""
        block = min(len(t), MAP_BLOCK)
        f = self._eval.function.map(block)
        out = []
        for start in range(0, len(t), block):
            end = min(start + block, len(t))
            index = np.minimum(np.arange(start, start + block), end - 1)  # the last repeated
            tau = f.call([np.reshape(t[index], (1, -1)), q[index].T, qd[index].T,
                          self._eval.inputs[3]])[0].full().T
            out.append(tau[:end - start])
        return np.concatenate(out) if out else np.zeros((0, q.shape[1]))

    def gains(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """∂τ/∂[q, q̇] at N points (N×n×2n): central differences of `torques`."""
        return central_difference_gains(self.torques, t, X)

    def diagnostics(self) -> np.ndarray:
        return self._diagnostics

    def reset(self) -> None:
        """A compiled law keeps no state."""

    def bind(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
             ) -> tuple[Step, np.ndarray, np.ndarray]:
        """For the master's loop: a call that reads t, q, q̇ from these arrays and writes the
        returned τ and diagnostics arrays in place, with no copies."""
        for i, array in enumerate((t, q, qd)):
            self._eval.bind_input(i, array)
        return self._eval, self._tau, self._diagnostics
