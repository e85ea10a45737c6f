"""The FMU's variables (docs/fmu.md): one table that the XML and the C layer share.

Real value references are laid out by kind so that the C layer can map them without
model-specific code: states, their derivatives, outputs, inputs, model parameters (the
arm's, then the states' start parameters) and the integrator's `internal_step`. Boolean
parameters have their own value references.
Everything arm-specific comes from `ArmParameters` and `RUNTIME_PARAMETERS`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from selfmotion.fmu import contract
from selfmotion.fmu.snapshot import INTERNAL_STEP
from selfmotion.robot.parameters import RUNTIME_PARAMETERS, ArmParameters

Kind = Literal["state", "derivative", "output", "input", "parameter", "internal_step",
               "constant"]

KIND_CODES: dict[str, int] = {
    "state": 0, "derivative": 1, "output": 2, "input": 3, "parameter": 4, "internal_step": 5,
    "constant": 6,
}
"""The C enum `VariableKind` (model.h) uses these numbers."""


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    kind: Kind
    index: int
    """Position in the C array of its kind (x, xdot, y, u, p)."""
    type: Literal["Real", "Boolean"]
    causality: str
    variability: str
    description: str
    unit: str = ""
    initial: str | None = None
    start: float | None = None
    min: float | None = None
    max: float | None = None
    derivative_of: int | None = None
    """vr of the state this variable is the derivative of."""
    starts: int | None = None
    """The index of the state this parameter is the start of (`contract.starts`)."""


DEFAULT_INTERNAL_STEP = 1e-3
"""s: RK4 sub-step bound inside fmi2DoStep."""
MAX_SUBSTEPS = 10_000
"""RK4 sub-steps one fmi2DoStep may take (about 1 µs each): a step that needs more
(h / internal_step above this) is refused before any work is done."""
MIN_INTERNAL_STEP = 1e-9
"""s: the smallest internal_step accepted."""
MAX_INTERNAL_STEP = 1.0
"""s: the largest internal_step accepted."""
COORDINATES = ("horizontal", "vertical, from the shoulder axis")
"""What x1 and x2 of a point in a planar arm's plane are."""
SPATIAL_COORDINATES = ("base x", "base y", "base z, up")
"""What x1, x2, x3 of a spatial arm's point are."""


def _angle(params: ArmParameters, i: int) -> str:
    """How q_i relates to the DH angles, e.g. ``q1 = -theta2``; just ``q1`` where θ = q."""
    j = params.free_joints[i]
    if params.joint_sign == 1.0 and j == i:
        return f"q{i + 1}"
    return f"q{i + 1} = {'-' if params.joint_sign < 0 else ''}theta{j + 1}"


def fmu_variables(params: ArmParameters) -> list[Variable]:
    """All variables of the arm's FMU in ModelVariables order; start values from `params`."""
    n = params.n
    v: list[Variable] = []
    for i, name in enumerate(contract.q(n)):
        v.append(Variable(name, len(v), "state", i, "Real", "output", "continuous",
                          f"joint angle {_angle(params, i)} (state, from q0[{i + 1}])", "rad",
                          initial="calculated"))
    for i, name in enumerate(contract.qd(n)):
        v.append(Variable(name, len(v), "state", n + i, "Real", "output",
                          "continuous", f"joint rate qd{i + 1} (state, from qd0[{i + 1}])",
                          "rad/s", initial="calculated"))
    for index, (name, state) in enumerate(zip(contract.derivatives(n), contract.states(n),
                                              strict=True)):
        v.append(Variable(name, len(v), "derivative", index, "Real", "local", "continuous",
                          f"time derivative of {state}", "rad/s" if index < n else "rad/s2",
                          initial="calculated", derivative_of=index))
    coordinates = SPATIAL_COORDINATES if params.spatial else COORDINATES
    for index, (name, row, column) in enumerate(contract.point_outputs(n, params.dimension)):
        where = ("tool point, eq. (2)" if column == n else
                 f"origin of DH frame {params.axis_frame(params.free_joints[column])}, on "
                 f"the axis of joint {column + 1}" if params.spatial else
                 "axis of joint 1 (the shoulder)" if column == 0 else
                 f"axis of joint {column + 1} (start of {params.link_names[column]})")
        v.append(Variable(name, len(v), "output", index, "Real", "output", "continuous",
                          f"{where}: x{row + 1} ({coordinates[row]})", "m",
                          initial="calculated"))
    first = len(contract.point_outputs(n, params.dimension))
    for index, (name, row, column) in enumerate(contract.rotation_outputs(params.dimension),
                                                start=first):
        v.append(Variable(name, len(v), "output", index, "Real", "output", "continuous",
                          f"orientation of the last DH frame: its axis {'xyz'[column]} along "
                          f"base {'xyz'[row]} (R[{row + 1},{column + 1}])", "",
                          initial="calculated"))
    for i, name in enumerate(contract.tau(n)):
        v.append(Variable(name, len(v), "input", i, "Real", "input", "continuous",
                          f"torque of joint q{i + 1}, held over a communication step", "N.m",
                          start=0.0))
    for index, p in enumerate(RUNTIME_PARAMETERS):
        if p.type == "Real":
            v.append(Variable(p.name, len(v), "parameter", index, "Real", "parameter", "fixed",
                              p.description, p.unit, initial="exact",
                              start=float(getattr(params, p.field)), min=p.low, max=p.high))
    for k, (name, state) in enumerate(zip(contract.starts(n), contract.states(n),
                                          strict=True)):
        v.append(Variable(name, len(v), "parameter", len(RUNTIME_PARAMETERS) + k, "Real",
                          "parameter", "fixed", f"start of {state}", "rad" if k < n else
                          "rad/s", initial="exact", start=0.0, starts=k))
    v.append(Variable(INTERNAL_STEP, len(v), "internal_step", 0, "Real", "parameter", "fixed",
                      "largest RK4 sub-step inside fmi2DoStep", "s", initial="exact",
                      start=DEFAULT_INTERNAL_STEP, min=MIN_INTERNAL_STEP,
                      max=MAX_INTERNAL_STEP))
    booleans = [(index, p) for index, p in enumerate(RUNTIME_PARAMETERS) if p.type == "Boolean"]
    for vr, (index, p) in enumerate(booleans):
        v.append(Variable(p.name, vr, "parameter", index, "Boolean", "parameter", "fixed",
                          p.description, initial="exact",
                          start=float(getattr(params, p.field))))
    return v


def exact_states(variables: list[Variable]) -> list[Variable]:
    """`variables` with each state that starts from a parameter declared initial exact,
    that parameter's start its start (the states stay settable before initialization, as
    their start parameters are): FMI 3.0's, as OMSimulator 3.0 takes an output state of
    initial calculated into an algebraic loop with a controller that feeds through."""
    start = {v.starts: v.start for v in variables if v.starts is not None}
    return [dataclasses.replace(v, initial="exact", start=start[v.index])
            if v.kind == "state" and v.index in start else v for v in variables]


def initial_dependencies(variables: list[Variable], dependencies: dict[str, list[str]]
                         ) -> dict[str, list[str]]:
    """What each initial unknown depends on before initialization: a state that starts from
    a parameter on that parameter, and `dependencies`' states replaced by theirs."""
    state_names = {v.index: v.name for v in variables if v.kind == "state"}
    start_of = {state_names[v.starts]: v.name for v in variables if v.starts is not None}
    found = {name: list(dict.fromkeys(start_of.get(k, k) for k in known))
             for name, known in dependencies.items()}
    found.update({state: [parameter] for state, parameter in start_of.items()})
    return found
