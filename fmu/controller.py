"""A control law as an FMI 2.0 Co-Simulation FMU (docs/fmu.md, "The controller FMUs").

The FMU is the master's compiled law, ``law(t, q, q̇) → (τ, diagnostics)`` with the desired
trajectory and the task inside (controllers/law.py `CompiledLaw.timed`), under the same
generic C layer as the plant: no state, inputs q and q̇ (the plant's outputs), outputs τ
(the plant's inputs) and the law's diagnostics, all of the time t of the FMU and of its
inputs (direct feedthrough). What the law was generated with (the gains, the trajectory,
the zones) is compiled in: the FMU lists it as constants, and carries the config it was
exported from in `resources/selfmotion.json`. The QP's FMU (controllers/qp_fmu.py) has the
same variables over its own C.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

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
from selfmotion.robot.obstacles import ProtectedCircle

LAW = Capabilities(model_exchange=False)
"""A compiled law's FMU: Co-Simulation, directional derivatives, no memory."""


@dataclass(frozen=True)
class Constant:
    """A value compiled into the law, listed in the FMU (causality local, constant)."""

    name: str
    value: float
    unit: str
    description: str


def task_constants(kp: float, kv: float, radius: float, center: tuple[float, float],
                   duration: float, circles: list[ProtectedCircle]) -> tuple[Constant, ...]:
    """What a law has compiled in of its task: the gains of eq. (7), the half-circle of
    eq. (6) and the protected zones, as the controller FMU lists them."""
    found = [Constant("kp", kp, "1/s2", "task-space stiffness Kp, eq. (7)"),
             Constant("kv", kv, "1/s", "task-space damping Kv, eq. (7)"),
             Constant("trajectory.radius", radius, "m", "half-circle radius R, eq. (6)"),
             Constant("trajectory.center[1]", center[0], "m", "half-circle centre x10"),
             Constant("trajectory.center[2]", center[1], "m", "half-circle centre x20"),
             Constant("trajectory.duration", duration, "s", "half-circle duration T")]
    for c in circles:
        found += [Constant(f"zone.{c.name}.center[{k + 1}]", c.center[k], "m",
                           f"centre of the protected zone {c.name}") for k in range(2)]
        found.append(Constant(f"zone.{c.name}.radius", c.radius, "m",
                              f"protected radius of {c.name} (its radius + safety distance)"))
    return tuple(found)


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller FMU is built from."""

    law: ca.Function | None
    """``law(t, q, q̇) → (τ, diagnostics)`` (n, n → n, d); None for the QP (its own C)."""
    n: int
    """Joints."""
    controller: str
    """The controller's name (controllers/registry.py)."""
    summary: str
    arm: str
    """The arm's model identifier, e.g. ``Puma560Planar``."""
    diagnostic_names: tuple[str, ...]
    controls_self_motion: bool
    constants: tuple[Constant, ...]
    config: str
    """The config the FMU is exported from (JSON), stored as resources/selfmotion.json."""

    @property
    def model_identifier(self) -> str:
        camel = "".join(part.capitalize() for part in re.split(r"[^A-Za-z0-9]+",
                                                              self.controller))
        return f"{camel}{self.arm}"


def controller_variables(spec: ControllerSpec) -> list[Variable]:
    """Inputs q[i], qd[i]; outputs tau[i] and the diagnostics; then the constants."""
    n = spec.n
    v: list[Variable] = []
    for base, unit, what in (("q", "rad", "joint angle"), ("qd", "rad/s", "joint rate")):
        for i in range(n):
            v.append(Variable(f"{base}[{i + 1}]", len(v), "input", len(v), "Real", "input",
                              "continuous", f"{what} {base}{i + 1} of the plant, sampled at "
                              "the FMU's time", unit, start=0.0))
    for i in range(n):
        v.append(Variable(f"tau[{i + 1}]", len(v), "output", i, "Real", "output", "continuous",
                          f"torque of joint q{i + 1}, eq. (5): the law at the FMU's time and "
                          "its inputs", "N.m", initial="calculated"))
    for j, name in enumerate(spec.diagnostic_names):
        v.append(Variable(name, len(v), "output", n + j, "Real", "output", "continuous",
                          f"diagnostic {name} of the {spec.controller} law",
                          initial="calculated"))
    for k, c in enumerate(spec.constants):
        v.append(Variable(c.name, len(v), "constant", k, "Real", "local", "constant",
                          c.description, c.unit, initial="exact", start=c.value))
    return v


def controller_equations(law: ca.Function) -> list[ca.Function]:
    """model.h's eq_ode, eq_outputs and eq_directional for a law with no state: y = [τ;
    diagnostics] = law(t, q, q̇) with u = [q; q̇]. They call `law` itself, so the FMU runs
    the very code the master compiles."""
    n = law.nnz_in(1)
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", 0)
    u = ca.MX.sym("u", 2 * n)
    p = ca.MX.sym("p", 0)
    y = ca.vertcat(*law.call([t, u[:n], u[n:]]))
    dx = ca.MX.sym("dx", 0)
    du = ca.MX.sym("du", 2 * n)
    names = ["t", "x", "u", "p"]
    return [
        ca.Function("eq_ode", [t, x, u, p], [ca.MX(0, 1)], names, ["xdot"]),
        ca.Function("eq_outputs", [t, x, u, p], [y], names, ["y"]),
        ca.Function("eq_directional", [t, x, u, p, dx, du], [ca.jtimes(y, u, du)],
                    [*names, "dx", "du"], ["dz"]),
    ]


def _dependencies(spec: ControllerSpec) -> list[list[int]]:
    """Per output (τ, then the diagnostics): the inputs (0-based u index) it depends on,
    from the structural sparsity of ∂law/∂[q, q̇]; without a law (the QP), all of them."""
    n = spec.n
    if spec.law is None:
        return [list(range(2 * n))] * (n + len(spec.diagnostic_names))
    found: list[list[int]] = [[] for _ in range(sum(spec.law.nnz_out(k)
                                                    for k in range(spec.law.n_out())))]
    offset = 0
    for out in range(spec.law.n_out()):
        for block in (1, 2):  # q, q̇
            rows, columns = spec.law.jac_sparsity(out, block).get_triplet()
            for i, j in zip(rows, columns, strict=True):
                found[offset + i].append((block - 1) * n + j)
        offset += spec.law.nnz_out(out)
    return [sorted(set(d)) for d in found]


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
    inputs = [v for v in variables if v.kind == "input"]
    outputs = [v for v in variables if v.kind == "output"]
    found = {v.name: [inputs[j].name for j in depends]
             for v, depends in zip(outputs, _dependencies(spec), strict=True)}
    return binding(fmi).describe(
        spec.model_identifier, spec.model_identifier,
        f"{spec.summary}: the {spec.controller} controller of the {spec.arm} arm, "
        "trajectory and zones compiled in", guid, package_version(), generation_time(),
        variables, found,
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
