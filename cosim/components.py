"""Co-simulation components: the plant FMU, its linearisation, and a controller law."""

from __future__ import annotations

import math
import os
import shutil
import weakref
import zipfile
from ctypes import byref, c_double, c_uint
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from fmpy import extract, platform, read_model_description, sharedLibraryExtension
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.logging import addLoggerProxy

from selfmotion.controllers.base import Controller
from selfmotion.cosim.config import ConfigError

STATES = ("q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]")
OUTPUTS = (*STATES, "x[1]", "x[2]")
INPUTS = ("tau[1]", "tau[2]", "tau[3]")


class FMUError(RuntimeError):
    """An FMI call returned an error; the message carries what the FMU logged."""


class FMILog:
    """FMI 2.0 callbacks (calloc/free and a logger) that keep the FMU's messages as
    (status, category, message)."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []

        def logger(env, name, status, category, message):  # noqa: ANN001
            self.messages.append((status, category.decode(), message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self.callbacks))  # formats the logger's printf arguments
        self._logger = logger  # the C side holds only a pointer

    def errors(self) -> list[str]:
        return [m for status, _, m in self.messages if status >= 3]

    def last(self) -> str:
        if not self.messages:
            return "(the FMU logged nothing)"
        _, category, message = self.messages[-1]
        return f"[{category}] {message}"

    def clear(self) -> None:
        self.messages.clear()


def _fmi_version(path: Path, where: str) -> str:
    """The fmiVersion of the FMU's modelDescription.xml; ConfigError if it has none."""
    try:
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    except KeyError:
        raise ConfigError(f"{where}: not an FMU (no modelDescription.xml)") from None
    except (ElementTree.ParseError, zipfile.BadZipFile, OSError) as e:
        raise ConfigError(f"{where}: not an FMU (modelDescription.xml: {e})") from None
    return root.get("fmiVersion", "(no fmiVersion)")


class FMUFiles:
    """An FMU extracted once, with what its model description says; removed at exit.

    Raises ConfigError, naming `key` (the config key the path came from), when the file is
    not an FMU, not an FMI 2.0 plant FMU of this arm, or its binary does not load and
    instantiate on this platform."""

    def __init__(self, path: Path, key: str = "fmu.path") -> None:
        self.path = path
        where = f"{key} = {str(path)!r}"
        if path.is_dir():
            raise ConfigError(f"{where}: a folder, not an FMU file")
        if not zipfile.is_zipfile(path):
            raise ConfigError(f"{where}: not an FMU (not a zip archive)")
        version = _fmi_version(path, where)
        if version != "2.0":
            raise ConfigError(f"{where}: an FMI {version} FMU; the plant must be FMI 2.0")
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as e:  # noqa: BLE001 - whatever fmpy finds wrong with the archive
            raise ConfigError(f"{where}: not an FMU: {e}") from None
        missing = [n for n in (*OUTPUTS, *INPUTS)
                   if n not in {v.name for v in md.modelVariables}]
        if md.coSimulation is None or md.modelExchange is None or missing:
            raise ConfigError(f"{where}: not a plant FMU of this arm (it needs Co-Simulation "
                              "and Model Exchange and the variables "
                              f"{', '.join((*OUTPUTS, *INPUTS))}; missing: "
                              f"{', '.join(missing) or 'an interface'})")
        self.unzipped = extract(str(path))
        weakref.finalize(self, shutil.rmtree, self.unzipped, True)
        binary = Path(self.unzipped, "binaries", platform,
                      md.coSimulation.modelIdentifier + sharedLibraryExtension)
        if not binary.exists():
            raise ConfigError(f"{where}: has no binary for this platform ({platform}); "
                              "rebuild it with `selfmotion fmu build`")
        self.guid = md.guid
        self.identifier = md.coSimulation.modelIdentifier
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.bounds = {v.name: (float(v.min) if v.min is not None else -math.inf,
                                float(v.max) if v.max is not None else math.inf)
                       for v in md.modelVariables if v.type == "Real"}
        cwd = os.getcwd()  # (the CLI has checked that it exists)
        for cls in (FMU2Slave, FMU2Model):  # a wrong GUID, a broken binary: said now
            log = FMILog()
            try:
                fmu = cls(guid=self.guid, unzipDirectory=self.unzipped,
                          modelIdentifier=self.identifier, instanceName="check")
                fmu.instantiate(callbacks=log.callbacks)
                fmu.freeInstance()
            except Exception as e:  # noqa: BLE001 - fmpy raises Exception
                raise ConfigError(f"{where}: does not load and instantiate "
                                  f"({cls.__name__}): {e}: {log.last()}") from None
            finally:
                os.chdir(cwd)  # fmpy leaves the binary's folder as the working one on failure

    def check_parameters(self, values: dict[str, float | bool], keys: dict[str, str]) -> None:
        """Each parameter is one the FMU has, within its min/max; else a ConfigError naming
        the config key (`keys`: FMU name → config key)."""
        for name, value in values.items():
            if name not in self.vr:
                raise ConfigError(f"{keys[name]}: the FMU {self.path} has no parameter {name}")
            low, high = self.bounds.get(name, (-math.inf, math.inf))
            if not low <= value <= high:
                raise ConfigError(f"{keys[name]}: {value:g} is outside the FMU's range for "
                                  f"{name}, [{low:g}, {high:g}] (its modelDescription.xml)")


class _Opened:
    """An instantiated and initialised FMU with its value references."""

    def __init__(self, files: FMUFiles, cls: type, name: str,
                 parameters: dict[str, float | bool], start: dict[str, float]) -> None:
        self.vr, self.types = files.vr, files.types
        self.log = FMILog()
        self.fmu = cls(guid=files.guid, unzipDirectory=files.unzipped,
                       modelIdentifier=files.identifier, instanceName=name)
        self.fmu.instantiate(callbacks=self.log.callbacks)
        try:
            self.fmu.setupExperiment(startTime=0.0)
            for key, value in {**parameters, **start}.items():
                if self.types[key] == "Boolean":
                    self.fmu.setBoolean([self.vr[key]], [bool(value)])
                else:
                    self.fmu.setReal([self.vr[key]], [float(value)])
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
        except Exception as e:
            raise FMUError(f"initialising {files.path}: {e}: {self.log.last()}") from e

    def close(self) -> None:
        self.fmu.freeInstance()


class PlantFMU:
    """The plant FMU (Co-Simulation) through fmpy, with fixed value-reference arrays.

    outputs() = [q (3), q̇ (3), x (2)].
    """

    def __init__(self, files: FMUFiles, parameters: dict[str, float | bool], q0: np.ndarray,
                 qd0: np.ndarray | None = None) -> None:
        start = {name: value for name, value in zip(STATES, np.concatenate(
            [q0, np.zeros(3) if qd0 is None else qd0]), strict=True)}
        self._opened = _Opened(files, FMU2Slave, "plant", parameters, start)
        o = self._opened
        self._component = o.fmu.component
        self._set_real = o.fmu.dll.fmi2SetReal
        self._get_real = o.fmu.dll.fmi2GetReal
        self._do_step = o.fmu.dll.fmi2DoStep
        self._in_vr = (c_uint * 3)(*[o.vr[n] for n in INPUTS])
        self._out_vr = (c_uint * 8)(*[o.vr[n] for n in OUTPUTS])
        self._in = (c_double * 3)()
        self._out = (c_double * 8)()
        self._u = np.frombuffer(self._in)
        self._y = np.frombuffer(self._out)

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise FMUError(f"{what} returned status {status}: {self._opened.log.last()}")

    def set_inputs(self, u: np.ndarray) -> None:
        self._u[:] = u
        self._check(self._set_real(self._component, self._in_vr, 3, self._in), "fmi2SetReal")

    def step(self, t: float, h: float) -> None:
        status = self._do_step(self._component, t, h, 1)
        if status > 1:  # the message is built only when needed: this is the per-step path
            self._check(status, f"fmi2DoStep at t = {t:.6g} s")

    def outputs(self) -> np.ndarray:
        self._check(self._get_real(self._component, self._out_vr, 8, self._out), "fmi2GetReal")
        return self._y

    def close(self) -> None:
        self._opened.close()


class PlantLinearisation:
    """∂ẋ/∂x and ∂ẋ/∂τ of the plant FMU (Model Exchange, fmi2GetDirectionalDerivative),
    one column per call on preallocated buffers."""

    def __init__(self, files: FMUFiles, parameters: dict[str, float | bool]) -> None:
        self._opened = _Opened(files, FMU2Model, "linearisation", parameters, {})
        o = self._opened
        o.fmu.enterContinuousTimeMode()
        dll, self._component = o.fmu.dll, o.fmu.component
        self._set_states, self._set_real = dll.fmi2SetContinuousStates, dll.fmi2SetReal
        self._derivative = dll.fmi2GetDirectionalDerivative
        self._unknowns = (c_uint * 6)(*[o.vr[f"der({s})"] for s in STATES])
        self._knowns = [c_uint(o.vr[n]) for n in (*STATES, *INPUTS)]
        self._inputs = (c_uint * 3)(*[o.vr[n] for n in INPUTS])
        self._x, self._u, self._seed = (c_double * 6)(), (c_double * 3)(), c_double(1.0)
        self._column = (c_double * 6)()

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise FMUError(f"{what} returned status {status}: {self._opened.log.last()}")

    def __call__(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (N×6×6) and B (N×6×3) at the states X (N×6) and torques U (N×3)."""
        jac = np.empty((len(X), 6, 9))
        column = np.frombuffer(self._column)
        x, u = np.frombuffer(self._x), np.frombuffer(self._u)
        for i in range(len(X)):
            x[:], u[:] = X[i], U[i]
            self._check(self._set_states(self._component, self._x, 6),
                        "fmi2SetContinuousStates")
            self._check(self._set_real(self._component, self._inputs, 3, self._u),
                        "fmi2SetReal")
            for j, known in enumerate(self._knowns):
                self._check(self._derivative(self._component, self._unknowns, 6,
                                             byref(known), 1, byref(self._seed),
                                             self._column), "fmi2GetDirectionalDerivative")
                jac[i, :, j] = column
        return jac[:, :, :6], jac[:, :, 6:]

    def close(self) -> None:
        self._opened.close()


class ControllerComponent:
    """A controller law as a component: inputs [q, q̇, …] with the time of their sample,
    output τ of those inputs at that time.

    The torque is evaluated when it is read, from the latest inputs and their time: under
    Gauss-Seidel coupling those of the same communication point, under Jacobi those of the
    previous one (then x_d is that of the previous point too: the law sees a consistent
    sample, one step old). The law reads `self.time` and `self.inputs` and writes `torque`
    and `diagnostics` in place (`Controller.bind`): nothing is allocated per step.
    """

    def __init__(self, controller: Controller, t0: float = 0.0) -> None:
        self.controller = controller
        controller.reset()
        self.time = np.array([t0])
        self.inputs = np.zeros(6)
        self._evaluate, self.torque, self.diagnostics = controller.bind(
            self.time, self.inputs[:3], self.inputs[3:])

    def set_inputs(self, u: np.ndarray, t: float) -> None:
        """The plant's outputs sampled at time t."""
        self.inputs[:] = u[:6]
        self.time[0] = t

    def outputs(self) -> np.ndarray:
        self._evaluate()
        return self.torque
