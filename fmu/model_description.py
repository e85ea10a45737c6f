"""Writes modelDescription.xml (FMI 2.0) from the variable table."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from selfmotion.fmu.variables import Variable

MODEL_IDENTIFIER = "Puma560Planar"

UNITS: dict[str, dict[str, str]] = {
    "rad": {"rad": "1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "rad/s2": {"rad": "1", "s": "-2"},
    "m": {"m": "1"},
    "m/s2": {"m": "1", "s": "-2"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "kg": {"kg": "1"},
    "s": {"s": "1"},
}

LOG_CATEGORIES = {
    "logEvents": "mode changes, initialization, resets, FMU state get/set",
    "logCalls": "every FMI function call",
    "logStatusError": "calls that return fmi2Error (always logged)",
}


def _fmt(x: float) -> str:
    return repr(float(x))


def _dependencies(variables: list[Variable]) -> tuple[dict[int, list[int]], dict[int, list[int]]]:
    """Per output/derivative index (1-based): dependencies at run time and at initialization."""
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    q = [index[f"q[{i}]"] for i in (1, 2, 3)]
    qd = [index[f"qd[{i}]"] for i in (1, 2, 3)]
    tau = [index[f"tau[{i}]"] for i in (1, 2, 3)]
    params = [index[n] for n in ("L", "g", "payload_mass", "rotor_inertia")]
    run: dict[int, list[int]] = {}
    init: dict[int, list[int]] = {}
    for v in variables:
        i = index[v.name]
        if v.kind == "state":
            run[i] = []
        elif v.kind == "output":
            run[i] = q
            init[i] = q + [index["L"]]
        elif v.kind == "derivative" and v.name.startswith("der(q["):
            run[i] = [qd[v.index]]
            init[i] = [qd[v.index]]
        elif v.kind == "derivative":
            run[i] = q + qd + tau
            init[i] = q + qd + tau + params
    return run, init


def model_description(variables: list[Variable], guid: str, source_files: list[str],
                      version: str) -> bytes:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": MODEL_IDENTIFIER,
        "guid": guid,
        "description": "PUMA 560 with theta1, theta4, theta6 locked: a planar 3R arm "
                       "with one redundant degree of freedom (selfmotion)",
        "generationTool": f"selfmotion {version} (CasADi-generated equations)",
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    caps = {
        "modelIdentifier": MODEL_IDENTIFIER,
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "true",
    }
    me = ET.SubElement(root, "ModelExchange", {**caps, "completedIntegratorStepNotNeeded": "true"})
    cs = ET.SubElement(root, "CoSimulation", {
        **caps, "canHandleVariableCommunicationStepSize": "true",
    })
    for element in (me, cs):
        files = ET.SubElement(element, "SourceFiles")
        for f in source_files:
            ET.SubElement(files, "File", {"name": f})
    units = ET.SubElement(root, "UnitDefinitions")
    for name, base in UNITS.items():
        ET.SubElement(ET.SubElement(units, "Unit", {"name": name}), "BaseUnit", base)
    cats = ET.SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name, "description": desc})
    ET.SubElement(root, "DefaultExperiment",
                  {"startTime": "0.0", "stopTime": "2.0", "stepSize": "0.001"})

    mv = ET.SubElement(root, "ModelVariables")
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
                type_attrs["derivative"] = str(v.derivative_of + 1)
            if v.min is not None:
                type_attrs["min"] = _fmt(v.min)
            if v.max is not None:
                type_attrs["max"] = _fmt(v.max)
            if v.start is not None:
                type_attrs["start"] = _fmt(v.start)
        elif v.start is not None:
            type_attrs["start"] = "true" if v.start else "false"
        ET.SubElement(sv, v.type, type_attrs)

    run, init = _dependencies(variables)
    ms = ET.SubElement(root, "ModelStructure")
    sections = (
        ("Outputs", [i + 1 for i, v in enumerate(variables) if v.causality == "output"], run),
        ("Derivatives", [i + 1 for i, v in enumerate(variables) if v.kind == "derivative"], run),
        ("InitialUnknowns", sorted(init), init),
    )
    for tag, indices, deps in sections:
        section = ET.SubElement(ms, tag)
        for i in indices:
            ET.SubElement(section, "Unknown",
                          {"index": str(i), "dependencies": " ".join(map(str, deps[i]))})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
