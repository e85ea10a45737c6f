"""The closed loop as an SSP (System Structure and Parameterization 1.0) archive.

`write_ssp` packs the plant FMU, the controller FMU, a parameter set for each (resources/
plant.ssv: the plant's parameters and the start q0; resources/controller.ssv: the task as
the controller's parameters, cosim/run/parameters.py), bound to its component, and
SystemStructure.ssd: the two components, the connections q, q̇ → controller → τ → plant,
the default experiment (start and stop time) and, as OMSimulator's annotation, the fixed
communication step. It declares SSP 1.0, the version FMPy, OMSimulator and libcosim read.
It also stores the resolved run configuration (resources/selfmotion.json), so that
`selfmotion run X.ssp` (`read_ssp`) repeats the run the SSP describes: its config with the
values of its parameter sets (a value edited there is the run's). Every member is read
bounded (fmu/files.py `read_member`), an FMU extracted by blocks.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfmotion.fmu.files import MAX_DESCRIPTION_BYTES, ZIP_ERRORS, read_member

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

PLANT, CONTROLLER = "plant", "controller"
"""The FMUs' and parameter sets' names in the archive."""
COMPONENTS = {PLANT: "plant", CONTROLLER: "law"}
"""The components' names in the SSD. Not "controller": OMSimulator reads a parameter
`controller.kp` of a component called controller as the component's own `kp`."""
CONFIG = "resources/selfmotion.json"
PLANT_VALUES = "resources/plant.ssv"
CONTROLLER_VALUES = "resources/controller.ssv"


class SSPError(ValueError):
    """An SSP that cannot be read as a closed loop of this package."""


def _tag(prefix: str, name: str) -> str:
    return f"{{{NS[prefix]}}}{name}"


@dataclass(frozen=True)
class Connector:
    name: str
    kind: str
    """input, output or parameter."""
    type: str
    """Real or Boolean."""
    unit: str = ""


SSP_VERSION = "1.0"
"""The SSP version the files declare: 1.0, which FMPy, OMSimulator and libcosim read."""
SSP_TYPES = {"Real": "Real", "Float64": "Real", "Boolean": "Boolean"}
"""A variable's type (FMI 2.0's, FMI 3.0's) → its connector's (SSP's ssc:Real, ...)."""


def connectors(model_description: bytes) -> list[Connector]:
    """The inputs, outputs and parameters of an FMU (its modelDescription.xml, FMI 2.0 or
    3.0)."""
    root = ET.fromstring(model_description)
    variables = root.find("ModelVariables")
    found = []
    for v in [] if variables is None else list(variables):
        typed = next(iter(v), None) if v.tag == "ScalarVariable" else v  # FMI 2.0 | 3.0
        if typed is not None and v.get("causality") in ("input", "output", "parameter") \
                and typed.tag in SSP_TYPES:
            found.append(Connector(v.get("name", ""), v.get("causality", ""),
                                   SSP_TYPES[typed.tag], typed.get("unit", "")))
    return found


def _component(elements: ET.Element, name: str, fmu: str, its: list[Connector],
               values: str | None) -> None:
    component = ET.SubElement(elements, _tag("ssd", "Component"), {
        "name": name, "type": "application/x-fmu-sharedlibrary", "source": fmu})
    listed = ET.SubElement(component, _tag("ssd", "Connectors"))
    for c in its:
        connector = ET.SubElement(listed, _tag("ssd", "Connector"),
                                  {"name": c.name, "kind": c.kind})
        ET.SubElement(connector, _tag("ssc", c.type), {"unit": c.unit} if c.unit else {})
    if values:
        bindings = ET.SubElement(component, _tag("ssd", "ParameterBindings"))
        ET.SubElement(bindings, _tag("ssd", "ParameterBinding"), {"source": values})


def _oms_annotation(parent: ET.Element) -> ET.Element:
    annotations = ET.SubElement(parent, _tag("ssd", "Annotations"))
    annotation = ET.SubElement(annotations, _tag("ssc", "Annotation"),
                               {"type": "org.openmodelica"})
    return ET.SubElement(ET.SubElement(annotation, _tag("oms", "Annotations")),
                         _tag("oms", "SimulationInformation"))


Connection = tuple[str, str, str, str]
"""(start element, start connector, end element, end connector) of an SSD."""


def loop_connections(plant: list[Connector], controller: list[Connector]
                     ) -> list[Connection]:
    """The loop's connections: every controller input fed by the plant output of its name,
    every plant input by the controller output of its name; SSPError for an input with no
    such output."""
    found = []
    for source, source_of, sink, sink_of in ((PLANT, plant, CONTROLLER, controller),
                                             (CONTROLLER, controller, PLANT, plant)):
        outputs = {c.name for c in source_of if c.kind == "output"}
        for c in sink_of:
            if c.kind == "input":
                if c.name not in outputs:
                    raise SSPError(f"the {sink}'s input {c.name} has no output of that name "
                                   f"in the {source}")
                found.append((COMPONENTS[source], c.name, COMPONENTS[sink], c.name))
    return found


def _check_loop(ssd: ET.Element, plant: Path, controller: Path) -> None:
    """The SSD must be the loop the master runs: its two components from the SSP's FMUs,
    connected as `loop_connections` connects them; else SSPError naming the difference
    (a cycle, a missing or an extra connection, a component of another file)."""
    components = {c.get("name"): c.get("source")
                  for c in ssd.iterfind(".//ssd:Elements/ssd:Component", NS)}
    expected = {COMPONENTS[PLANT]: f"resources/{PLANT}.fmu",
                COMPONENTS[CONTROLLER]: f"resources/{CONTROLLER}.fmu"}
    if components != expected:
        raise SSPError(f"SystemStructure.ssd: components {components}, the loop runs "
                       f"{expected}")
    its = []
    for fmu in (plant, controller):
        with zipfile.ZipFile(fmu) as z:
            its.append(connectors(read_member(z, "modelDescription.xml",
                                              MAX_DESCRIPTION_BYTES)))
    wanted = set(loop_connections(*its))
    found = [(c.get("startElement", ""), c.get("startConnector", ""), c.get("endElement", ""),
              c.get("endConnector", "")) for c in ssd.iterfind(".//ssd:Connection", NS)]
    missing, extra = sorted(wanted - set(found)), sorted(set(found) - wanted)
    if missing or extra or len(found) != len(wanted):
        what = f"lacks {_connection(missing[0])}" if missing else \
            f"has {_connection(extra[0])}" if extra else "repeats a connection"
        raise SSPError(f"SystemStructure.ssd {what}: the master runs the exported loop, "
                       "each controller input from the plant output of its name and back")


def _connection(c: Connection) -> str:
    return f"the connection {c[0]}.{c[1]} -> {c[2]}.{c[3]}"


def system_structure(name: str, plant: list[Connector], controller: list[Connector],
                     step: float, stop: float) -> bytes:
    """SystemStructure.ssd of the loop: every controller input fed by the plant output of
    its name, every plant input by the controller output of its name."""
    root = ET.Element(_tag("ssd", "SystemStructureDescription"),
                      {"name": name, "version": SSP_VERSION})
    system = ET.SubElement(root, _tag("ssd", "System"), {"name": "root"})
    elements = ET.SubElement(system, _tag("ssd", "Elements"))
    _component(elements, COMPONENTS[PLANT], f"resources/{PLANT}.fmu", plant, PLANT_VALUES)
    _component(elements, COMPONENTS[CONTROLLER], f"resources/{CONTROLLER}.fmu", controller,
               CONTROLLER_VALUES)
    connections = ET.SubElement(system, _tag("ssd", "Connections"))
    for start, start_connector, end, end_connector in loop_connections(plant, controller):
        ET.SubElement(connections, _tag("ssd", "Connection"), {
            "startElement": start, "startConnector": start_connector,
            "endElement": end, "endConnector": end_connector})
    ET.SubElement(_oms_annotation(system), _tag("oms", "FixedStepMaster"), {
        "description": "oms-ma", "stepSize": repr(step)})
    experiment = ET.SubElement(root, _tag("ssd", "DefaultExperiment"),
                               {"startTime": "0.0", "stopTime": repr(stop)})
    # Without its own annotation here, OMSimulator warns of "deprecated content".
    _oms_annotation(experiment).attrib.update(
        {"resultFile": f"{name}_res.mat", "loggingInterval": "0", "bufferSize": "10"})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def parameter_set(name: str, values: Mapping[str, float | bool]) -> bytes:
    """An SSV parameter set `name` of these start values (Real or Boolean)."""
    root = ET.Element(_tag("ssv", "ParameterSet"), {"version": SSP_VERSION, "name": name})
    parameters = ET.SubElement(root, _tag("ssv", "Parameters"))
    for name, value in values.items():
        parameter = ET.SubElement(parameters, _tag("ssv", "Parameter"), {"name": name})
        if isinstance(value, bool):
            ET.SubElement(parameter, _tag("ssv", "Boolean"),
                          {"value": "true" if value else "false"})
        else:
            ET.SubElement(parameter, _tag("ssv", "Real"), {"value": repr(float(value))})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def write_ssp(path: Path, name: str, plant_fmu: Path, controller_fmu: Path,
              plant_values: Mapping[str, float | bool], controller_values: Mapping[str, float],
              step: float, stop: float, config: dict[str, Any]) -> Path:
    """Writes the loop's SSP at `path` (beside it, then renamed) and returns the path."""
    def description(fmu: Path) -> bytes:
        with zipfile.ZipFile(fmu) as z:
            return z.read("modelDescription.xml")
    ssd = system_structure(name, connectors(description(plant_fmu)),
                           connectors(description(controller_fmu)), step, stop)
    partial = path.with_name(path.name + ".partial")
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(plant_fmu, f"resources/{PLANT}.fmu")
        z.write(controller_fmu, f"resources/{CONTROLLER}.fmu")
        z.writestr(PLANT_VALUES, parameter_set(PLANT, plant_values))
        z.writestr(CONTROLLER_VALUES, parameter_set(CONTROLLER, controller_values))
        z.writestr(CONFIG, json.dumps(config, indent=1) + "\n")
    partial.replace(path)
    return path


@dataclass(frozen=True)
class Loop:
    """An SSP read back: the FMUs extracted, what the SSD and the SSV say."""

    plant: Path
    controller: Path
    plant_values: dict[str, float | bool]
    controller_values: dict[str, float | bool]
    step: float
    stop: float
    config: dict[str, Any]


MAX_FMU_BYTES = 256 * 2**20
"""An FMU of the SSP at most, extracted by blocks (never read whole)."""


def _values(data: bytes, member: str) -> dict[str, float | bool]:
    found: dict[str, float | bool] = {}
    for parameter in ET.fromstring(data).iter(_tag("ssv", "Parameter")):
        name = parameter.get("name", "")
        for typed in parameter:
            kind, value = typed.tag.split("}")[-1], typed.get("value", "")
            if kind == "Boolean" and value in ("true", "false"):
                found[name] = value == "true"
                continue
            try:
                found[name] = float(value)
            except ValueError:
                raise SSPError(f"{member}: parameter {name!r}: {kind} value {value!r} is not "
                               "a number") from None
    return found


def _read(z: zipfile.ZipFile, member: str) -> bytes:
    """A description member, bounded (MAX_DESCRIPTION_BYTES)."""
    try:
        return read_member(z, member, MAX_DESCRIPTION_BYTES)
    except ValueError as e:
        raise SSPError(str(e)) from None


def _extract(z: zipfile.ZipFile, member: str, out: Path) -> None:
    """An FMU member into `out` by blocks, bounded (MAX_FMU_BYTES)."""
    if z.getinfo(member).file_size > MAX_FMU_BYTES:
        raise SSPError(f"{member}: larger than {MAX_FMU_BYTES:,} bytes")
    written = 0
    with z.open(member) as f, out.open("wb") as target:
        while block := f.read(2**20):
            written += len(block)
            if written > MAX_FMU_BYTES:
                raise SSPError(f"{member}: larger than {MAX_FMU_BYTES:,} bytes")
            target.write(block)


def _time(element: ET.Element, attribute: str, what: str) -> float:
    """A positive, finite time attribute of the SSD (s), else SSPError naming it."""
    text = element.get(attribute)
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise SSPError(f"SystemStructure.ssd: {what} {attribute}={text!r} is not a positive "
                       "number of seconds")
    return value


def read_ssp(path: Path, folder: Path) -> Loop:
    """Reads the SSP at `path` (one `write_ssp` wrote), extracting its FMUs into `folder`."""
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            wanted = {"SystemStructure.ssd", f"resources/{PLANT}.fmu",
                      f"resources/{CONTROLLER}.fmu", PLANT_VALUES, CONFIG}
            if wanted - names:
                raise SSPError(f"{path}: not an SSP exported by `selfmotion export` (it lacks "
                               f"{', '.join(sorted(wanted - names))})")
            ssd = ET.fromstring(_read(z, "SystemStructure.ssd"))
            values = _values(_read(z, PLANT_VALUES), PLANT_VALUES)
            controller_values = _values(_read(z, CONTROLLER_VALUES), CONTROLLER_VALUES) \
                if CONTROLLER_VALUES in names else {}
            config = json.loads(_read(z, CONFIG))
            folder.mkdir(parents=True, exist_ok=True)
            for component in (PLANT, CONTROLLER):
                _extract(z, f"resources/{component}.fmu", folder / f"{component}.fmu")
    except SSPError as e:
        raise SSPError(f"{path}: {e}") from None
    except RecursionError:
        raise SSPError(f"{path}: a file of the SSP is nested too deeply") from None
    except ZIP_ERRORS as e:
        raise SSPError(f"{path}: cannot be read as an SSP (a zip archive): "
                       f"{type(e).__name__}: {e}") from None
    except (ET.ParseError, json.JSONDecodeError, ValueError) as e:
        raise SSPError(f"{path}: a file of the SSP is malformed: {e}") from None
    master = ssd.find(".//oms:FixedStepMaster", NS)
    experiment = ssd.find("ssd:DefaultExperiment", NS)
    if master is None or experiment is None:
        raise SSPError(f"{path}: SystemStructure.ssd has no fixed step (oms:FixedStepMaster) "
                       "or no DefaultExperiment")
    try:
        step = _time(master, "stepSize", "oms:FixedStepMaster")
        stop = _time(experiment, "stopTime", "DefaultExperiment")
        _check_loop(ssd, folder / f"{PLANT}.fmu", folder / f"{CONTROLLER}.fmu")
    except SSPError as e:
        raise SSPError(f"{path}: {e}") from None
    except (KeyError, ET.ParseError, ValueError, *ZIP_ERRORS) as e:  # an FMU that is not one
        raise SSPError(f"{path}: an FMU of the SSP cannot be read: {type(e).__name__}: "
                       f"{e}") from None
    return Loop(folder / f"{PLANT}.fmu", folder / f"{CONTROLLER}.fmu", values,
                controller_values, step, stop, config)
