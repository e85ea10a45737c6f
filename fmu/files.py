"""FMU files as the master opens them: checked, extracted once, with what their model
descriptions say (FMI 2.0 and 3.0; fmu/contract.py names the variables).

`FMUFiles` is a plant FMU, `ControllerFiles` a controller FMU and `ControllerInstance` one
instance of it stepped to the time of each call. A file that is not what it must be raises
`FMUFileError`, whose message names the config key the path came from.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import weakref
import zipfile
import zlib
from ctypes import c_double, c_uint
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
from fmpy import read_model_description, sharedLibraryExtension

from selfmotion.fmu import contract
from selfmotion.fmu.controller import read_annotation
from selfmotion.fmu.fmi import VERSIONS, FMILog, binding
from selfmotion.robot.compiled import temporary_path


class FMUFileError(ValueError):
    """An FMU file cannot be used as configured; the message names the config key."""


class FMUError(RuntimeError):
    """An FMI call returned an error; the message carries what the FMU logged."""


ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError,
              OSError)
"""What reading a damaged zip archive raises: a bad archive or CRC, corrupt deflate data, a
truncated member, a compression method zipfile has not, an encrypted member."""
MAX_DESCRIPTION_BYTES = 64 * 2**20
"""A modelDescription.xml at most (the QP's, with its plan as 1434 parameters: 0.6 MB)."""
MAX_EXTRACTED_BYTES = 256 * 2**20
"""An FMU's members together at most, extracted (the Panda's extended Jacobian with its C
sources: 20 MB)."""
MAX_MEMBERS = 10_000
"""An FMU's members at most (ours have a few dozen)."""
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""A modelIdentifier: a C name (FMI 2.0 §2.2.1, FMI 3.0 §2.4.1), never a path."""


def read_member(archive: zipfile.ZipFile, member: str, limit: int) -> bytes:
    """A member of the archive, at most `limit` bytes (its header's size checked, then at
    most limit + 1 bytes read); ValueError naming it if it is larger."""
    if archive.getinfo(member).file_size > limit:
        raise ValueError(f"{member}: larger than {limit:,} bytes")
    with archive.open(member) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{member}: larger than {limit:,} bytes")
    return data


def fmi_version(path: Path, where: str) -> str:
    """The fmiVersion of the FMU's modelDescription.xml; FMUFileError if it has none."""
    try:
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(read_member(archive, "modelDescription.xml",
                                                      MAX_DESCRIPTION_BYTES))
    except KeyError:
        raise FMUFileError(f"{where}: not an FMU (no modelDescription.xml)") from None
    except (ElementTree.ParseError, ValueError, *ZIP_ERRORS) as e:
        raise FMUFileError(f"{where}: not an FMU (modelDescription.xml: {e})") from None
    return root.get("fmiVersion", "(no fmiVersion)")


def read_fmu(path: Path, where: str, what: str) -> tuple[str, Any]:
    """The FMI version and fmpy's model description of the FMU file at `path`; FMUFileError
    (`where`: the config key and path) if it is none, or of a version the master does not
    run (`what` names what it is for)."""
    if path.is_dir():
        raise FMUFileError(f"{where}: a folder, not an FMU file")
    if not path.exists():
        raise FMUFileError(f"{where}: no such file")
    if not zipfile.is_zipfile(path):
        raise FMUFileError(f"{where}: not an FMU (not a zip archive)")
    version = fmi_version(path, where)
    if version not in VERSIONS:
        raise FMUFileError(f"{where}: an FMI {version} FMU; {what} must be FMI 2.0 or 3.0")
    try:
        return version, read_model_description(str(path), validate=False)
    except Exception as e:  # noqa: BLE001 - whatever fmpy finds wrong with the archive
        raise FMUFileError(f"{where}: not an FMU: not a valid FMI {version} model description "
                          f"({type(e).__name__}: {e})") from None


def extracted(owner: object, path: Path, where: str) -> str:
    """The FMU at `path` extracted into a temporary folder of this process removed with
    `owner` (robot/compiled.py `temporary_path`: a killed process's goes at the next
    start); FMUFileError (`where`) if it has more than MAX_MEMBERS members or more than
    MAX_EXTRACTED_BYTES together (each member's header bounds what it extracts to), or
    cannot be extracted. Member names are zipfile's to make safe (no absolute or ..
    paths, no links)."""
    folder = temporary_path("unzip")
    weakref.finalize(owner, shutil.rmtree, folder, True)
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            total = sum(m.file_size for m in members)
            if len(members) > MAX_MEMBERS or total > MAX_EXTRACTED_BYTES:
                raise FMUFileError(f"{where}: {len(members):,} members of {total:,} bytes, "
                                   f"more than an FMU may have ({MAX_MEMBERS:,} members, "
                                   f"{MAX_EXTRACTED_BYTES:,} bytes)")
            archive.extractall(folder)
    except ZIP_ERRORS as e:
        raise FMUFileError(f"{where}: cannot be extracted: {e}") from None
    return str(folder)


def _identifier(md: Any, where: str) -> str:  # noqa: ANN401 - fmpy's ModelDescription
    """The Co-Simulation modelIdentifier, if it is a C name (the binary's file name in the
    extracted FMU: never a path out of it); else FMUFileError."""
    identifier = md.coSimulation.modelIdentifier
    if not isinstance(identifier, str) or not IDENTIFIER.fullmatch(identifier):
        raise FMUFileError(f"{where}: modelIdentifier {identifier!r} is not a C name")
    return identifier


class FMUFiles:
    """An FMU extracted once, with what its model description says; removed at exit.

    Raises FMUFileError, naming `key` (the config key the path came from), when the file is
    not an FMU, not an FMI 2.0 or 3.0 plant FMU of an arm of `n` joints (the variables of
    `outputs` and `inputs`, read from its modelDescription.xml), or its binary does not load
    and instantiate on this platform."""

    def __init__(self, path: Path, key: str, n: int, dimension: int) -> None:
        self.path = path
        where = f"{key} = {str(path)!r}"
        version, md = read_fmu(path, where, "the plant")
        names = {v.name for v in md.modelVariables}
        joints = contract.joints_of(names)
        if md.coSimulation is not None and md.modelExchange is not None \
                and joints not in (0, n):
            raise FMUFileError(f"{where}: a plant FMU of an arm of {joints} joints "
                               f"({md.modelName}); the configured arm (robot.preset) has {n}")
        needed = [*contract.plant_outputs(n, dimension), *contract.tau(n), *contract.starts(n)]
        missing = [name for name in needed if name not in names]
        if md.coSimulation is None or md.modelExchange is None or missing:
            raise FMUFileError(f"{where}: not a plant FMU of this arm (it needs Co-Simulation "
                              "and Model Exchange and the variables "
                              f"{', '.join(needed)}; missing: "
                              f"{', '.join(missing) or 'an interface'}); an FMU of an "
                              "earlier version is rebuilt by `selfmotion fmu build --robot "
                              "NAME`)")
        self.n = n
        self.dimension = dimension
        self.version = version
        self.identifier = _identifier(md, where)
        self.unzipped = extracted(self, path, where)
        folder = binding(version).platform_folder()
        binary = Path(self.unzipped, "binaries", folder,
                      self.identifier + sharedLibraryExtension)
        if not binary.exists():
            raise FMUFileError(f"{where}: has no binary for this platform ({folder}); "
                              "rebuild it with `selfmotion fmu build`")
        self.guid = md.guid
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.bounds = {v.name: (float(v.min) if v.min is not None else -math.inf,
                                float(v.max) if v.max is not None else math.inf)
                       for v in md.modelVariables if v.type in ("Real", "Float64")}
        cwd = os.getcwd()  # (the CLI has checked that it exists)
        for kind in ("cs", "me"):  # a wrong GUID, a broken binary: said now
            log = FMILog()
            try:
                binding(version).open(kind, self.guid, self.unzipped, self.identifier, "check",
                                      log).freeInstance()
            except Exception as e:  # noqa: BLE001 - fmpy raises Exception
                raise FMUFileError(f"{where}: does not load and instantiate "
                                  f"({kind.upper()}): {e}: {log.last()}") from None
            finally:
                os.chdir(cwd)  # fmpy leaves the binary's folder as the working one on failure

    def check_parameters(self, values: dict[str, float | bool], keys: dict[str, str]) -> None:
        """Each parameter is one the FMU has, within its min/max; else a FMUFileError naming
        the config key (`keys`: FMU name → config key)."""
        for name, value in values.items():
            if name not in self.vr:
                raise FMUFileError(f"{keys[name]}: the FMU {self.path} has no parameter {name}")
            low, high = self.bounds.get(name, (-math.inf, math.inf))
            if not low <= value <= high:
                raise FMUFileError(f"{keys[name]}: {value:g} is outside the FMU's range for "
                                  f"{name}, [{low:g}, {high:g}] (its modelDescription.xml)")


class ControllerFiles:
    """A controller FMU (FMI 2.0 or 3.0 Co-Simulation) extracted once: inputs q[i], qd[i],
    outputs tau[i] (i = 1..n) and, as its diagnostics, its other Real (Float64) outputs.
    FMUFileError, naming `key`, when it is none."""

    def __init__(self, path: Path, key: str, n: int) -> None:
        self.path = path
        where = f"{key} = {str(path)!r}"
        version, md = read_fmu(path, where, "a controller FMU")
        if md.coSimulation is None:
            raise FMUFileError(f"{where}: not a Co-Simulation FMU")
        real = {v.name: v for v in md.modelVariables if v.type in ("Real", "Float64")}
        wanted = {name: causality for names, causality in
                  ((contract.controller_inputs(n), "input"), (contract.tau(n), "output"))
                  for name in names}
        wrong = [f"{name} ({causality})" for name, causality in wanted.items()
                 if name not in real or real[name].causality != causality]
        if wrong:
            raise FMUFileError(f"{where}: not a controller FMU of an arm of {n} joints (the "
                              f"configured arm): it needs the Real variables "
                              f"{', '.join(wrong)}")
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        if len(inputs) != 2 * n:
            extra = sorted({v.name for v in inputs} - set(wanted))
            raise FMUFileError(f"{where}: has inputs besides q and qd ({', '.join(extra)}); "
                              "the master feeds only those")
        self.input_vr = [real[name].valueReference for name in contract.controller_inputs(n)]
        self.diagnostic_names = tuple(v.name for v in md.modelVariables
                                      if v.causality == "output" and v.name in real
                                      and v.name not in wanted)
        self.output_vr = [real[name].valueReference for name in contract.tau(n)] + \
            [real[name].valueReference for name in self.diagnostic_names]
        self.n = n
        self.version = version
        self.parameters = {v.name: v.valueReference for v in md.modelVariables
                           if v.causality == "parameter" and v.name in real}
        """Its Real parameters by name: their value references (an exported FMU's task)."""
        self.guid = md.guid
        self.identifier = _identifier(md, where)
        self.unzipped = extracted(self, path, where)
        description = Path(self.unzipped) / "modelDescription.xml"
        self.directional = provides_directional_derivatives(description)
        self.annotation = read_annotation(description)
        cwd = os.getcwd()
        try:
            ControllerInstance(self, "check").close()
        except Exception as e:  # noqa: BLE001 - fmpy raises Exception
            raise FMUFileError(f"{where}: does not load, instantiate and initialise: "
                              f"{e}") from None
        finally:
            os.chdir(cwd)


class ControllerInstance:
    """One instance of a controller FMU (Co-Simulation), stepped to the time of each call:
    forward by a step, back (points in any order) by a reset."""

    def __init__(self, files: ControllerFiles, name: str,
                 parameters: dict[int, float] | None = None) -> None:
        self.files = files
        self.parameters = parameters or {}
        """Value reference → value, set at every start (a reset restores the FMU's)."""
        self.log = FMILog()
        self.binding = b = binding(files.version)
        self.fmu = b.open("cs", files.guid, files.unzipped, files.identifier, name, self.log)
        self._in = (c_double * len(files.input_vr))()
        self._out = (c_double * len(files.output_vr))()
        self._set_inputs = b.setter(self.fmu, (c_uint * len(self._in))(*files.input_vr),
                                    self._in)
        self._get_outputs = b.getter(self.fmu, (c_uint * len(self._out))(*files.output_vr),
                                     self._out)
        self._do_step = b.stepper(self.fmu)
        self._tau = (c_double * files.n)()
        self._derivative = b.directional(self.fmu,
                                         (c_uint * files.n)(*files.output_vr[:files.n]),
                                         self._tau)
        self.inputs = np.ctypeslib.as_array(self._in)
        self.outputs = np.ctypeslib.as_array(self._out)
        self.time = 0.0
        self._start(0.0, again=False)

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise FMUError(f"the controller FMU {self.files.path}: {what} returned status "
                           f"{status}: {self.log.last()}")

    def _start(self, t: float, again: bool = True) -> None:
        if again:
            self._check(self.binding.reset(self.fmu), "the reset")
        def values() -> None:
            for vr, value in self.parameters.items():
                self.binding.set_value(self.fmu, vr, value, False)

        self.binding.initialize(self.fmu, t, values)
        self.time = t

    def restart(self) -> None:
        """Back to the start values at t = 0 (a reset)."""
        self._start(0.0)

    def at(self, t: float) -> None:
        """Brings the FMU to time t."""
        if t > self.time:
            status = self._do_step(self.time, t - self.time)
            if status > 1:
                self._check(status, f"the step at t = {self.time:.6g} s")
            self.time = t
        elif t < self.time:
            self._start(t)

    def evaluate(self) -> None:
        """The outputs of `inputs` at the FMU's time."""
        status = self._set_inputs()
        if status > 1:
            self._check(status, "setting the inputs")
        status = self._get_outputs()
        if status > 1:
            self._check(status, f"getting the outputs at t = {self.time:.6g} s")

    def derivative(self, known: int) -> np.ndarray:
        """∂τ/∂(known) at the inputs last evaluated."""
        self._check(self._derivative(known), "the directional derivative")
        return np.ctypeslib.as_array(self._tau).copy()

    def close(self) -> None:
        self.fmu.freeInstance()


def provides_directional_derivatives(model_description: Path) -> bool:
    """The CoSimulation element's providesDirectionalDerivative (FMI 2.0) or
    providesDirectionalDerivatives (FMI 3.0)."""
    cs = ElementTree.parse(model_description).getroot().find("CoSimulation")
    value = None if cs is None else (cs.get("providesDirectionalDerivatives") or
                                     cs.get("providesDirectionalDerivative"))
    return value == "true"


