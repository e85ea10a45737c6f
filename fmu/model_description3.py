"""modelDescription.xml and sources/buildDescription.xml of FMI 3.0 (fmu/c/fmi3Functions.c).

The same variable table as FMI 2.0 (fmu/variables.py, fmu/controller.py), written in FMI
3.0's terms: Float64 and Boolean variables with value references unique across types, the
independent variable `time` last, and the model structure by value reference. A value
reference is the variable's 1-based position in ModelVariables (the Reals, the Booleans,
time): any numbering is FMI 3.0, and this one is also read right by OMSimulator 3.0, which
takes FMI 3.0's dependencies for FMI 2.0's 1-based indices.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from selfmotion.fmu.model_description import TOOL, Interfaces, common_elements
from selfmotion.fmu.variables import Variable, exact_states


def fmi3_vr(v: Variable, n_real: int) -> int:
    """A variable's FMI 3.0 value reference (fmu/c/fmi3Functions.c maps it back): its
    1-based position, the Reals first, then the Booleans."""
    return 1 + (v.vr if v.type == "Real" else n_real + v.vr)


def _fmt(x: float) -> str:
    return repr(float(x))


def fmi3_model_description(name: str, identifier: str, description: str, guid: str,
                           version: str, generated: str, variables: list[Variable],
                           dependencies: dict[str, list[str]], interfaces: Interfaces,
                           annotation: ET.Element | None = None) -> bytes:
    """The XML; `dependencies` maps each output and derivative (name) to the variables
    (names) it depends on after initialization, and, for InitialUnknowns, before; the
    states that start from a parameter declared initial exact (`exact_states`)."""
    variables = exact_states(variables)
    n_real = sum(v.type == "Real" for v in variables)
    vr = {v.name: fmi3_vr(v, n_real) for v in variables}
    if list(vr.values()) != list(range(1, len(variables) + 1)):
        raise ValueError("the variables must be the Reals by value reference, then the "
                         "Booleans")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": name, "instantiationToken": guid,
        "description": description, "version": version,
        "generationTool": f"selfmotion {version} (CasADi-generated equations)",
        "generationDateAndTime": generated, "variableNamingConvention": "structured",
    })
    flag = {True: "true", False: "false"}
    common = {"modelIdentifier": identifier,
              "canBeInstantiatedOnlyOncePerProcess": flag[interfaces.once_per_process],
              "canGetAndSetFMUState": flag[interfaces.state],
              "canSerializeFMUState": flag[interfaces.state],
              "providesDirectionalDerivatives": flag[interfaces.directional]}
    if interfaces.model_exchange:
        ET.SubElement(root, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false"})
    ET.SubElement(root, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize":
                                         "true", "hasEventMode": "false"})
    common_elements(root, variables)
    mv = ET.SubElement(root, "ModelVariables")
    state_vr = {v.index: vr[v.name] for v in variables if v.kind == "state"}
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(vr[v.name]),
                 "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        if v.type == "Real":
            if v.unit:
                attrs["unit"] = v.unit
            if v.derivative_of is not None:
                attrs["derivative"] = str(state_vr[v.derivative_of])
            for key, value in (("min", v.min), ("max", v.max), ("start", v.start)):
                if value is not None:
                    attrs[key] = _fmt(value)
            ET.SubElement(mv, "Float64", attrs)
        else:
            if v.start is not None:
                attrs["start"] = "true" if v.start else "false"
            ET.SubElement(mv, "Boolean", attrs)
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(variables) + 1),
                                  "causality": "independent", "variability": "continuous",
                                  "description": "simulation time", "unit": "s"})
    kind = {v.name: v.kind for v in variables}
    ms = ET.SubElement(root, "ModelStructure")

    def on(name: str, kinds: tuple[str, ...]) -> str:
        return " ".join(str(vr[k]) for k in sorted(dependencies.get(name, []), key=vr.__getitem__)
                        if kind[k] in kinds)

    run, initial = ("state", "input"), ("state", "input", "parameter")
    for v in variables:
        if v.causality == "output":
            ET.SubElement(ms, "Output", {"valueReference": str(vr[v.name]), "dependencies":
                                         "" if v.kind == "state" else on(v.name, run)})
    for v in variables:
        if v.kind == "derivative":
            ET.SubElement(ms, "ContinuousStateDerivative",
                          {"valueReference": str(vr[v.name]), "dependencies": on(v.name, run)})
    for v in variables:
        if v.initial == "calculated":
            ET.SubElement(ms, "InitialUnknown", {"valueReference": str(vr[v.name]),
                                                 "dependencies": on(v.name, initial)})
    if annotation is not None:  # FMI 3.0: the last element
        ET.SubElement(ET.SubElement(root, "Annotations"), "Annotation",
                      {"type": TOOL}).append(annotation)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def build_description(identifier: str, c_files: list[str]) -> bytes:
    """sources/buildDescription.xml: the C99 files to compile into the binary."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    files = ET.SubElement(ET.SubElement(root, "BuildConfiguration",
                                        {"modelIdentifier": identifier}),
                          "SourceFileSet", {"language": "C99"})
    for f in c_files:
        ET.SubElement(files, "SourceFile", {"name": f})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
