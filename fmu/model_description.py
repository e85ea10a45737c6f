"""Writes modelDescription.xml (FMI 2.0) from the variable table and the model structure: the
plant's and the controllers' alike."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from selfmotion.fmu.variables import Variable, initial_dependencies

UNITS: dict[str, dict[str, str]] = {
    "rad": {"rad": "1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "rad/s2": {"rad": "1", "s": "-2"},
    "m": {"m": "1"},
    "m/s2": {"m": "1", "s": "-2"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "kg": {"kg": "1"},
    "s": {"s": "1"},
    "1/s": {"s": "-1"},
    "1/s2": {"s": "-2"},
}
"""SI base-unit exponents of every unit a variable may have."""

LOG_CATEGORIES = {
    "logEvents": "mode changes, initialization, resets, FMU state get/set",
    "logCalls": "every FMI function call",
    "logStatusError": "calls that return fmi2Error (always logged)",
}

RUN_KNOWNS = ("state", "input")
"""Kinds an output or a derivative may depend on after initialization (FMI 2.0 §3.1)."""
INITIAL_KNOWNS = ("state", "input", "parameter")
"""Kinds an initial unknown may depend on: also the parameters (all of initial="exact")."""


def _fmt(x: float) -> str:
    return repr(float(x))


def unit_definitions(root: ET.Element, variables: list[Variable]) -> None:
    used = {v.unit for v in variables if v.unit}
    unknown = used - UNITS.keys()
    if unknown:
        raise ValueError(f"units {sorted(unknown)} have no base units in UNITS")
    units = ET.SubElement(root, "UnitDefinitions")
    for name, base in UNITS.items():
        if name in used:
            ET.SubElement(ET.SubElement(units, "Unit", {"name": name}), "BaseUnit", base)


def common_elements(root: ET.Element, variables: list[Variable]) -> None:
    """UnitDefinitions, LogCategories and DefaultExperiment, as FMI 2.0 and 3.0 share them."""
    unit_definitions(root, variables)
    categories = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(categories, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment",
                  {"startTime": "0.0", "stopTime": "2.0", "stepSize": "0.001"})


def _model_structure(root: ET.Element, variables: list[Variable],
                     dependencies: dict[str, list[str]]) -> None:
    """Outputs, Derivatives and InitialUnknowns with their dependencies (1-based indices).
    A state that is an output is a known itself after initialization: it depends on
    nothing; before, on its start parameter (`initial_dependencies`)."""
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    kind = {v.name: v.kind for v in variables}
    initial = initial_dependencies(variables, dependencies)

    def on(v: Variable, kinds: tuple[str, ...], known: dict[str, list[str]]) -> list[int]:
        return sorted(index[k] for k in known[v.name] if kind[k] in kinds)

    sections = (
        ("Outputs", [v for v in variables if v.causality == "output"], RUN_KNOWNS,
         dependencies),
        ("Derivatives", [v for v in variables if v.kind == "derivative"], RUN_KNOWNS,
         dependencies),
        ("InitialUnknowns", [v for v in variables if v.initial == "calculated"],
         INITIAL_KNOWNS, initial),
    )
    ms = ET.SubElement(root, "ModelStructure")
    for tag, unknowns, kinds, known in sections:
        if not unknowns:  # a controller has no derivatives
            continue
        section = ET.SubElement(ms, tag)
        for v in unknowns:
            depends = [] if v.kind == "state" and tag != "InitialUnknowns" else \
                on(v, kinds, known)
            ET.SubElement(section, "Unknown", {"index": str(index[v.name]),
                                               "dependencies": " ".join(map(str, depends))})


@dataclass(frozen=True)
class Interfaces:
    """What an FMU offers (FMI 2.0's and 3.0's capability attributes)."""

    model_exchange: bool
    state: bool
    """canGetAndSetFMUstate, canSerializeFMUstate."""
    directional: bool
    once_per_process: bool = False


TOOL = "selfmotion"
"""The name of this package's annotation (the master reads it back)."""


def model_description(name: str, identifier: str, description: str, guid: str, version: str,
                      generated: str, variables: list[Variable],
                      dependencies: dict[str, list[str]], interfaces: Interfaces,
                      source_files: list[str], annotation: ET.Element | None = None) -> bytes:
    """An FMU's XML (FMI 2.0): `dependencies` maps each derivative and output to the
    variables (names) it depends on; `generated` is generationDateAndTime (ISO 8601);
    `annotation` goes into VendorAnnotations (Tool "selfmotion")."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": name,
        "guid": guid,
        "description": description,
        "version": version,
        "generationTool": f"selfmotion {version} (CasADi-generated equations)",
        "generationDateAndTime": generated,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    flag = {True: "true", False: "false"}
    caps = {
        "modelIdentifier": identifier,
        **({"canBeInstantiatedOnlyOncePerProcess": "true"} if interfaces.once_per_process
           else {}),
        "canGetAndSetFMUstate": flag[interfaces.state],
        "canSerializeFMUstate": flag[interfaces.state],
        "providesDirectionalDerivative": flag[interfaces.directional],
    }
    elements = [ET.SubElement(root, "ModelExchange",
                              {**caps, "completedIntegratorStepNotNeeded": "true"})] \
        if interfaces.model_exchange else []
    elements.append(ET.SubElement(root, "CoSimulation", {
        **caps, "canHandleVariableCommunicationStepSize": "true",
    }))
    for element in elements:
        files = ET.SubElement(element, "SourceFiles")
        for f in source_files:
            ET.SubElement(files, "File", {"name": f})
    common_elements(root, variables)
    if annotation is not None:
        ET.SubElement(ET.SubElement(root, "VendorAnnotations"), "Tool",
                      {"name": TOOL}).append(annotation)
    mv = ET.SubElement(root, "ModelVariables")
    position = {(v.type, v.vr): i + 1 for i, v in enumerate(variables)}
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        type_attrs: dict[str, str] = {}
        if v.type == "Real":
            if v.unit:
                type_attrs["unit"] = v.unit
            if v.derivative_of is not None:
                type_attrs["derivative"] = str(position["Real", v.derivative_of])
            if v.min is not None:
                type_attrs["min"] = _fmt(v.min)
            if v.max is not None:
                type_attrs["max"] = _fmt(v.max)
            if v.start is not None:
                type_attrs["start"] = _fmt(v.start)
        elif v.start is not None:
            type_attrs["start"] = "true" if v.start else "false"
        ET.SubElement(sv, v.type, type_attrs)

    _model_structure(root, variables, dependencies)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
