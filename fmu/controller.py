"""A control law as an FMI 2.0 Co-Simulation FMU (docs/fmu.md, "The controller FMUs").

The FMU is the master's compiled law, ``law(t, q, q̇, p) → (τ, diagnostics)``
(controllers/law.py `CompiledLaw.timed`), under the same generic C layer as the plant: no
state, inputs q and q̇ (the plant's outputs), outputs τ (the plant's inputs) and the law's
diagnostics, all of the time t of the FMU and of its inputs (direct feedthrough). The task
(the gains, the trajectory, the zones, the law's settings) is its parameters, named by the
config's keys in FMI's structured naming (`controller.kp`, `obstacles[1].center[1]`; the
config's values their start values; `TaskParameters`): tunable, so that any FMI tool
retunes the loop without a rebuild. It carries the config it was exported from in
`resources/selfmotion.json`. The QP's FMU (controllers/qp_fmu.py) has the same variables
over its own C.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from selfmotion.fmu.build import (
    C_FILES,
    Capabilities,
    generation_time,
    package,
    package_version,
    write_model_sources,
)
from selfmotion.fmu.fmi import binding
from selfmotion.fmu.model_description import TOOL, Interfaces
from selfmotion.fmu.variables import Variable

LAW = Capabilities(model_exchange=False)
"""A compiled law's FMU: Co-Simulation, directional derivatives, no memory."""


@dataclass(frozen=True)
class Parameter:
    """A number of the task the law reads: an FMU parameter (start: the config's value)."""

    name: str
    """Its config key in FMI's structured naming, e.g. ``obstacles[1].center[1]``."""
    value: float
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    tunable: bool = True
    """variability tunable (may change between steps), else fixed."""


@dataclass(frozen=True)
class TaskParameters:
    """The task's numbers as FMU parameters (`parameters`, their CasADi `symbols` in the
    same order) and what each element of a law's p is in them (`expressions`, by the
    element's name: controllers/tunable.py)."""

    parameters: tuple[Parameter, ...]
    symbols: tuple[ca.SX, ...]
    expressions: dict[str, ca.SX]

    def of(self, names: list[str], values: np.ndarray,
           own: Callable[[str], tuple[str, str] | None] = lambda name: None
           ) -> tuple[tuple[Parameter, ...], ca.Function]:
        """The parameters that a law with p's `names` (and `values`) reads, and
        ``p(parameters)``. An element with no expression (not a number of the config) is
        a parameter of its own after those, named as in p, fixed, its value the start,
        where `own(name)` gives its (unit, description) (the QP's plan: a new task changes
        start values, not the FMU's C); else its value is compiled in (the QP's torque
        limits). ValueError if p(the parameters' values) is not `values` to the bit."""
        extra = {name: (value, own(name)) for name, value in zip(names, values, strict=True)
                 if name not in self.expressions}
        symbols = {name: ca.SX.sym(name) for name, (_, its) in extra.items() if its}
        p = ca.vertcat(*[self.expressions[name] if name in self.expressions else
                         symbols.get(name, ca.SX(value))
                         for name, value in zip(names, values, strict=True)])
        used = [k for k, symbol in enumerate(self.symbols) if ca.depends_on(p, symbol)]
        inputs = ca.vertcat(*[self.symbols[k] for k in used], *symbols.values()) \
            if used or symbols else ca.SX(0, 1)
        f = ca.Function("task_p", [inputs], [p], ["parameters"], ["p"])
        parameters = tuple(self.parameters[k] for k in used) + tuple(
            Parameter(name, float(value), *its, tunable=False)
            for name, (value, its) in extra.items() if its)
        got = f(np.array([q.value for q in parameters])).full().ravel() if len(names) else \
            np.zeros(0)
        if not np.array_equal(got, values):
            wrong = [n for n, a, b in zip(names, got, values, strict=True) if a != b]
            raise ValueError(f"the task's parameters do not give p: {', '.join(wrong)}")
        return parameters, f


def with_parameters(law: ca.Function, p_of: ca.Function, name: str | None = None
                    ) -> ca.Function:
    """``law(…, p) → name(…, parameters)`` (default name: law's) with p =
    p_of(parameters): a call of each, so the FMU runs the very code the master compiles."""
    args = [ca.MX.sym(law.name_in(i), law.sparsity_in(i)) for i in range(law.n_in() - 1)]
    parameters = ca.MX.sym("parameters", p_of.sparsity_in(0))
    return ca.Function(name or law.name(), [*args, parameters],
                       law.call([*args, p_of.call([parameters])[0]]),
                       [*[law.name_in(i) for i in range(law.n_in() - 1)], "parameters"],
                       [law.name_out(j) for j in range(law.n_out())])


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller FMU is built from."""

    law: ca.Function | None
    """``law(t, q, q̇, parameters) → (τ, diagnostics)`` (n, n, k → n, d); None for the QP
    (its own C)."""
    n: int
    """Joints."""
    controller: str
    """The controller's name (controllers/registry.py)."""
    summary: str
    arm: str
    """The arm's model identifier, e.g. ``Puma560Planar``."""
    diagnostic_names: tuple[str, ...]
    controls_self_motion: bool
    parameters: tuple[Parameter, ...]
    """What `law` reads of the task, in the order of its last input."""
    config: str
    """The config the FMU is exported from (JSON), stored as resources/selfmotion.json."""
    q0: tuple[float, ...] = ()
    """The exported task's start, rad: the start values of the inputs q[i] (0 if empty), so
    that a master that evaluates the law before its first exchange (libcosim, FMPy's SSP
    master) sees the arm where it starts, not at q = 0 (the straight planar arm: a
    singular J)."""

    @property
    def model_identifier(self) -> str:
        camel = "".join(part.capitalize() for part in re.split(r"[^A-Za-z0-9]+",
                                                              self.controller))
        return f"{camel}{self.arm}"


def controller_variables(spec: ControllerSpec) -> list[Variable]:
    """Inputs q[i], qd[i]; outputs tau[i] and the diagnostics; then the parameters."""
    n = spec.n
    v: list[Variable] = []
    q0 = spec.q0 or (0.0,) * n
    for base, unit, what, starts in (("q", "rad", "joint angle", q0),
                                     ("qd", "rad/s", "joint rate", (0.0,) * n)):
        for i in range(n):
            v.append(Variable(f"{base}[{i + 1}]", len(v), "input", len(v), "Real", "input",
                              "continuous", f"{what} {base}{i + 1} of the plant, sampled at "
                              "the FMU's time", unit, start=float(starts[i])))
    for i in range(n):
        v.append(Variable(f"tau[{i + 1}]", len(v), "output", i, "Real", "output", "continuous",
                          f"torque of joint q{i + 1}, eq. (5): the law at the FMU's time and "
                          "its inputs", "N.m", initial="calculated"))
    for j, name in enumerate(spec.diagnostic_names):
        v.append(Variable(name, len(v), "output", n + j, "Real", "output", "continuous",
                          f"diagnostic {name} of the {spec.controller} law",
                          initial="calculated"))
    for k, p in enumerate(spec.parameters):
        v.append(Variable(p.name, len(v), "parameter", k, "Real", "parameter",
                          "tunable" if p.tunable else "fixed", p.description, p.unit,
                          initial="exact", start=p.value, min=p.low, max=p.high))
    return v


def controller_equations(law: ca.Function) -> list[ca.Function]:
    """model.h's eq_ode, eq_outputs and eq_directional for a law with no state: y = [τ;
    diagnostics] = law(t, q, q̇, p) with u = [q; q̇] and p the FMU's parameters. They call
    `law` itself, so the FMU runs the very code the master compiles."""
    n = law.nnz_in(1)
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", 0)
    u = ca.MX.sym("u", 2 * n)
    p = ca.MX.sym("p", law.nnz_in(3))
    y = ca.vertcat(*law.call([t, u[:n], u[n:], p]))
    dx = ca.MX.sym("dx", 0)
    du = ca.MX.sym("du", 2 * n)
    names = ["t", "x", "u", "p"]
    return [
        ca.Function("eq_ode", [t, x, u, p], [ca.MX(0, 1)], names, ["xdot"]),
        ca.Function("eq_outputs", [t, x, u, p], [y], names, ["y"]),
        ca.Function("eq_directional", [t, x, u, p, dx, du], [ca.jtimes(y, u, du)],
                    [*names, "dx", "du"], ["dz"]),
    ]


def _dependencies(spec: ControllerSpec, variables: list[Variable]) -> dict[str, list[str]]:
    """Per output (τ, then the diagnostics): the inputs and parameters it depends on, from
    the structural sparsity of ∂law/∂[q, q̇, parameters]; without a law (the QP), all."""
    outputs = [v.name for v in variables if v.kind == "output"]
    knowns = {kind: [v.name for v in variables if v.kind == kind]
              for kind in ("input", "parameter")}
    if spec.law is None:
        return {name: knowns["input"] + knowns["parameter"] for name in outputs}
    columns = {1: knowns["input"][:spec.n], 2: knowns["input"][spec.n:],
               3: knowns["parameter"]}
    found: dict[str, list[str]] = {name: [] for name in outputs}
    offset = 0
    for out in range(spec.law.n_out()):
        for block, names in columns.items():
            rows, cols = spec.law.jac_sparsity(out, block).get_triplet()
            for i, j in zip(rows, cols, strict=True):
                found[outputs[offset + i]].append(names[j])
        offset += spec.law.nnz_out(out)
    return {name: list(dict.fromkeys(d)) for name, d in found.items()}


def _annotation(spec: ControllerSpec) -> ET.Element:
    """What the master reads back (`read_annotation`)."""
    return ET.Element("Controller", {
        "type": spec.controller, "arm": spec.arm,
        "controlsSelfMotion": "true" if spec.controls_self_motion else "false"})


def controller_description(spec: ControllerSpec, variables: list[Variable], guid: str,
                           c_files: list[str] = C_FILES, capabilities: Capabilities = LAW,
                           fmi: int = 2) -> bytes:
    """modelDescription.xml (FMI `fmi`, Co-Simulation) of a controller FMU: its sources,
    and what its `capabilities` allow (directional derivatives; FMU states and more than one
    instance unless it remembers)."""
    found = _dependencies(spec, variables)
    return binding(fmi).describe(
        spec.model_identifier, spec.model_identifier,
        f"{spec.summary}: the {spec.controller} controller of the {spec.arm} arm, its "
        "task (gains, trajectory, zones) as parameters", guid, package_version(),
        generation_time(), variables, found,
        Interfaces(model_exchange=False, state=not capabilities.memory,
                   directional=capabilities.directional_derivative,
                   once_per_process=capabilities.memory),
        annotation=_annotation(spec), source_files=c_files)


def build_controller_fmu(spec: ControllerSpec, out: Path | str, sanitize: bool = False,
                         fmi: int = 2) -> Path:
    """Builds the controller FMU (FMI `fmi`) of `spec` at `out` and returns its path."""
    law = spec.law
    if law is None:
        raise ValueError(f"{spec.model_identifier}: a controller FMU needs its law")
    variables = controller_variables(spec)
    identity = repr((spec.model_identifier, spec.controller, spec.diagnostic_names,
                     spec.controls_self_motion, spec.config))
    return package(
        Path(out), spec.model_identifier,
        lambda folder: write_model_sources(folder, spec.model_identifier,
                                           controller_equations(law), variables,
                                           identity, LAW),
        lambda guid: controller_description(spec, variables, guid, fmi=fmi), sanitize,
        resources={"selfmotion.json": spec.config.encode()}, fmi=fmi)


@dataclass(frozen=True)
class Annotation:
    """What a controller FMU of this package says of itself (its vendor annotation)."""

    controller: str
    arm: str
    controls_self_motion: bool


def read_annotation(model_description: Path) -> Annotation | None:
    """The selfmotion annotation of an extracted FMU's modelDescription.xml (FMI 2.0's
    VendorAnnotations/Tool or FMI 3.0's Annotations/Annotation), if it has one."""
    root = ET.parse(model_description).getroot()
    for tool in [*root.iter("Tool"), *root.iter("Annotation")]:
        found = tool.find("Controller") if TOOL in (tool.get("name"), tool.get("type")) \
            else None
        if found is not None:
            return Annotation(found.get("type", ""), found.get("arm", ""),
                              found.get("controlsSelfMotion") == "true")
    return None
