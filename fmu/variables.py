"""The FMU's variables (docs/fmu.md): one table that the XML and the C layer share.

Real value references are laid out by kind so that the C layer can map them without
model-specific code: states, their derivatives, outputs, inputs, model parameters and
the integrator's `internal_step`. Boolean parameters have their own value references.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from selfmotion.robot.parameters import ArmParameters

Kind = Literal["state", "derivative", "output", "input", "parameter", "internal_step"]

KIND_CODES: dict[str, int] = {
    "state": 0, "derivative": 1, "output": 2, "input": 3, "parameter": 4, "internal_step": 5,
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


DEFAULT_INTERNAL_STEP = 1e-3
"""s: RK4 sub-step bound inside fmi2DoStep."""
MAX_SUBSTEPS = 10_000
"""RK4 sub-steps one fmi2DoStep may take (about 1 µs each): a step that needs more
(h / internal_step above this) is refused before any work is done."""
MAX_INTERNAL_STEP = 1.0
"""s: the largest internal_step accepted."""
MAX_TOOL_LENGTH = 10.0
"""m: the longest tool accepted (the arm's links are 0.43 m)."""
MAX_GRAVITY = 1000.0
"""m/s2: |g| accepted (about 100 g; beyond, torques leave double range sooner)."""
MAX_PAYLOAD = 1000.0
"""kg: the heaviest payload accepted."""


def fmu_variables(params: ArmParameters | None = None) -> list[Variable]:
    """All variables in ModelVariables order; start values from `params`."""
    P = params or ArmParameters()
    v: list[Variable] = []
    state_desc = ("joint angle q", "joint rate qd")
    for block, (base, unit) in enumerate((("q", "rad"), ("qd", "rad/s"))):
        for i in range(3):
            v.append(Variable(
                f"{base}[{i + 1}]", len(v), "state", 3 * block + i, "Real", "output",
                "continuous", f"{state_desc[block]}{i + 1} = -theta{(2, 3, 5)[i]} (state)",
                unit, initial="exact", start=0.0,
            ))
    for block, (base, unit) in enumerate((("q", "rad/s"), ("qd", "rad/s2"))):
        for i in range(3):
            v.append(Variable(
                f"der({base}[{i + 1}])", len(v), "derivative", 3 * block + i, "Real", "local",
                "continuous", f"time derivative of {base}[{i + 1}]", unit,
                initial="calculated", derivative_of=3 * block + i,
            ))
    for i in range(2):
        v.append(Variable(
            f"x[{i + 1}]", len(v), "output", i, "Real", "output", "continuous",
            f"end-effector position x{i + 1}, eq. (2)"
            + (" (horizontal)" if i == 0 else " (vertical, from the shoulder axis)"),
            "m", initial="calculated",
        ))
    for i in range(3):
        v.append(Variable(
            f"tau[{i + 1}]", len(v), "input", i, "Real", "input", "continuous",
            f"torque of joint q{i + 1}, held over a communication step", "N.m", start=0.0,
        ))
    v.append(Variable("L", len(v), "parameter", 0, "Real", "parameter", "fixed",
                      "tool length: tool point along the last DH z axis", "m",
                      initial="exact", start=P.tool_length, min=0.0, max=MAX_TOOL_LENGTH))
    v.append(Variable("g", len(v), "parameter", 1, "Real", "parameter", "fixed",
                      "gravity along -x2", "m/s2", initial="exact", start=P.gravity,
                      min=-MAX_GRAVITY, max=MAX_GRAVITY))
    v.append(Variable("payload_mass", len(v), "parameter", 2, "Real", "parameter", "fixed",
                      "point mass at the tool point", "kg", initial="exact",
                      start=P.payload_mass, min=0.0, max=MAX_PAYLOAD))
    v.append(Variable("internal_step", len(v), "internal_step", 0, "Real", "parameter",
                      "fixed", "largest RK4 sub-step inside fmi2DoStep", "s",
                      initial="exact", start=DEFAULT_INTERNAL_STEP, min=1e-9,
                      max=MAX_INTERNAL_STEP))
    v.append(Variable("rotor_inertia", 0, "parameter", 3, "Boolean", "parameter", "fixed",
                      "include the reflected rotor inertia G^2*Jm", initial="exact",
                      start=float(P.rotor_inertia)))
    return v
