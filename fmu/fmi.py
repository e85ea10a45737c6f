"""The FMI versions, one binding each: what the build, the master, the compiled loop and
the export need to know of a version (`binding(2)`, `binding("3.0")`).

A `Binding` names the version's API file and headers in fmu/c/, its binaries' folder, its
modelDescription.xml writer, and makes the master's calls (through fmpy): an FMU is opened
with fmpy's class for its version and interface; the calls of the loop (set the inputs,
step, read the outputs; set the states, a directional derivative) are resolved once from
its shared library and bound to fixed buffers, so that a step is the same few C calls in
either version. A new FMI version is its API file in fmu/c/, its modelDescription writer
and a binding here.
"""

from __future__ import annotations

import platform
import weakref
from collections.abc import Callable
from ctypes import Array, addressof, byref, c_bool, c_double, c_uint, create_string_buffer
from dataclasses import dataclass
from functools import partial
from typing import Any

from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
    printLogMessage,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.logging import addLoggerProxy

from selfmotion.fmu.model_description import model_description
from selfmotion.fmu.model_description3 import build_description, fmi3_model_description


def _route(env: int | None, name: bytes, status: int, category: bytes, message: bytes
           ) -> None:
    """fmpy's one logger proxy calls this for every FMI 2.0 FMU in the process: a message
    goes to the FMILog whose environment the FMU passes back, any other FMU's to fmpy's
    default printer (as if we were not there)."""
    log = _LOGS.get(env or 0)
    if log is None:
        printLogMessage(env, name, status, category, message)
    else:
        log.messages.append((status, category.decode(), message.decode()))


_LOGS: weakref.WeakValueDictionary[int, FMILog] = weakref.WeakValueDictionary()
"""Every live FMILog by the address of its environment."""
_ROUTE = fmi2CallbackLoggerTYPE(_route)
"""Lives as long as the process: the proxy's one logger (a freed one is a crash)."""


class FMILog:
    """The FMU's messages as (status, category, message), from FMI 2.0's callbacks
    (calloc/free and a logger) or FMI 3.0's logMessage.

    An FMI 2.0 logger's message has printf arguments that ctypes cannot read, so fmpy
    formats them in its proxy, which calls one logger for the whole process. Every FMILog
    shares that logger (`_route`), told apart by their componentEnvironment, so that
    messages reach their own log and the FMUs that fmpy opens itself keep its printer."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []
        self.environment = create_string_buffer(64)
        """The componentEnvironment its FMUs pass back: the key of `_LOGS`."""
        _LOGS[addressof(self.environment)] = self

        def log_message(env, status, category, message):  # noqa: ANN001
            self.messages.append((status, category.decode(), message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = _ROUTE
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks.componentEnvironment = addressof(self.environment)
        addLoggerProxy(byref(self.callbacks))  # the proxy's logger is `_route` again
        self.log_message = log_message

    def last(self) -> str:
        if not self.messages:
            return "(the FMU logged nothing)"
        _, category, message = self.messages[-1]
        return f"[{category}] {message}"


def _system() -> str:
    return {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}[platform.system()]


@dataclass(frozen=True)
class Binding:
    """One FMI version: its names and files, and the master's calls of it."""

    major: int
    """2 or 3: `--fmi`."""
    name: str
    """modelDescription.xml's fmiVersion."""
    api: str
    """Its API file over the core in fmu/c/ (a binary compiles one)."""
    headers: tuple[str, ...]
    """The standard's headers (fmu/c/include/)."""
    functions: tuple[str, str, str]
    """Its set-real, do-step and get-real functions (the compiled loop resolves them)."""
    build_folder: tuple[str, ...]
    """Where `selfmotion fmu build` writes its FMUs, under build/."""

    def platform_folder(self) -> str:
        """The binaries' folder name on this machine."""
        raise NotImplementedError

    def describe(self, *args: Any, source_files: list[str], **kwargs: Any) -> bytes:  # noqa: ANN401
        """modelDescription.xml (fmu/model_description.py's arguments)."""
        raise NotImplementedError

    def build_files(self, identifier: str, c_files: list[str]) -> dict[str, bytes]:
        """The files its sources/ folder has besides the C (a build description)."""
        return {}

    def open(self, kind: str, guid: str, unzipped: str, identifier: str, name: str,
             log: FMILog) -> Any:  # noqa: ANN401 - fmpy's FMU2Slave, FMU3Model, ...
        """An instance (`kind` "cs" or "me") of the extracted FMU, logging into `log`."""
        raise NotImplementedError

    def set_value(self, fmu: Any, vr: int, value: float | bool, boolean: bool) -> None:  # noqa: ANN401
        """One start value or parameter."""
        raise NotImplementedError

    def initialize(self, fmu: Any, start: float, values: Callable[[], None]) -> None:  # noqa: ANN401
        """Start time, then `values()` (the start values), then initialization."""
        raise NotImplementedError

    def setter(self, fmu: Any, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
        """Set-real of `values` at `vr`: a call with no argument."""
        raise NotImplementedError

    def getter(self, fmu: Any, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
        """Get-real into `values` from `vr`: a call with no argument."""
        raise NotImplementedError

    def stepper(self, fmu: Any) -> Callable[[float, float], int]:  # noqa: ANN401
        """doStep(t, h) → its status."""
        raise NotImplementedError

    def state_setter(self, fmu: Any) -> Callable[[Array, int], int]:  # noqa: ANN401
        """setContinuousStates(x, nx)."""
        return partial(getattr(fmu.dll, f"fmi{self.major}SetContinuousStates"), fmu.component)

    def directional(self, fmu: Any, unknowns: Array, out: Array) -> Callable[[int], int]:  # noqa: ANN401
        """The derivative of `unknowns` along the known of value reference k (seed 1) into
        `out`: d(k) → its status."""
        raise NotImplementedError

    def reset(self, fmu: Any) -> int:  # noqa: ANN401
        return getattr(fmu.dll, f"fmi{self.major}Reset")(fmu.component)


class FMI2(Binding):
    def platform_folder(self) -> str:
        """``linux64``, ``win64``, ``darwin64``."""
        return f"{_system()}{64 if platform.architecture()[0] == '64bit' else 32}"

    def describe(self, *args: Any, source_files: list[str], **kwargs: Any) -> bytes:  # noqa: ANN401
        return model_description(*args, **{**kwargs, "source_files": source_files})

    def open(self, kind: str, guid: str, unzipped: str, identifier: str, name: str,
             log: FMILog) -> Any:  # noqa: ANN401
        fmu = (FMU2Slave if kind == "cs" else FMU2Model)(
            guid=guid, unzipDirectory=unzipped, modelIdentifier=identifier, instanceName=name)
        fmu.instantiate(callbacks=log.callbacks)
        return fmu

    def set_value(self, fmu: Any, vr: int, value: float | bool, boolean: bool) -> None:  # noqa: ANN401
        if boolean:
            fmu.setBoolean([vr], [bool(value)])
        else:
            fmu.setReal([vr], [float(value)])

    def initialize(self, fmu: Any, start: float, values: Callable[[], None]) -> None:  # noqa: ANN401
        fmu.setupExperiment(startTime=start)
        values()
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()

    def setter(self, fmu: Any, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
        return partial(fmu.dll.fmi2SetReal, fmu.component, vr, len(vr), values)

    def getter(self, fmu: Any, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
        return partial(fmu.dll.fmi2GetReal, fmu.component, vr, len(vr), values)

    def stepper(self, fmu: Any) -> Callable[[float, float], int]:  # noqa: ANN401
        return lambda t, h: fmu.dll.fmi2DoStep(fmu.component, t, h, 1)

    def directional(self, fmu: Any, unknowns: Array, out: Array) -> Callable[[int], int]:  # noqa: ANN401
        seed = c_double(1.0)
        n = len(unknowns)
        return lambda k: fmu.dll.fmi2GetDirectionalDerivative(
            fmu.component, unknowns, n, byref(c_uint(k)), 1, byref(seed), out)


class FMI3(Binding):
    def platform_folder(self) -> str:
        """The platform tuple: ``x86_64-linux``, ``aarch64-darwin``, ``x86_64-windows``."""
        machine = platform.machine().lower()
        machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
        return f"{machine}-{'windows' if _system() == 'win' else _system()}"

    def describe(self, *args: Any, source_files: list[str], **kwargs: Any) -> bytes:  # noqa: ANN401
        return fmi3_model_description(*args, **kwargs)  # the sources: `build_files`

    def build_files(self, identifier: str, c_files: list[str]) -> dict[str, bytes]:
        return {"buildDescription.xml": build_description(identifier, c_files)}

    def open(self, kind: str, guid: str, unzipped: str, identifier: str, name: str,
             log: FMILog) -> Any:  # noqa: ANN401
        fmu = (FMU3Slave if kind == "cs" else FMU3Model)(
            guid=guid, unzipDirectory=unzipped, modelIdentifier=identifier, instanceName=name)
        fmu.instantiate(logMessage=log.log_message)
        return fmu

    def set_value(self, fmu: Any, vr: int, value: float | bool, boolean: bool) -> None:  # noqa: ANN401
        if boolean:
            fmu.setBoolean([vr], [bool(value)])
        else:
            fmu.setFloat64([vr], [float(value)])

    def initialize(self, fmu: Any, start: float, values: Callable[[], None]) -> None:  # noqa: ANN401
        values()
        fmu.enterInitializationMode(startTime=start)
        fmu.exitInitializationMode()

    def setter(self, fmu: Any, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
        n = len(vr)
        return partial(fmu.dll.fmi3SetFloat64, fmu.component, vr, n, values, n)

    def getter(self, fmu: Any, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
        n = len(vr)
        return partial(fmu.dll.fmi3GetFloat64, fmu.component, vr, n, values, n)

    def stepper(self, fmu: Any) -> Callable[[float, float], int]:  # noqa: ANN401
        flags = [c_bool() for _ in range(3)]
        last = c_double()
        refs = (*(byref(f) for f in flags), byref(last))
        return lambda t, h: fmu.dll.fmi3DoStep(fmu.component, t, h, True, *refs)

    def directional(self, fmu: Any, unknowns: Array, out: Array) -> Callable[[int], int]:  # noqa: ANN401
        seed = c_double(1.0)
        n = len(unknowns)
        return lambda k: fmu.dll.fmi3GetDirectionalDerivative(
            fmu.component, unknowns, n, byref(c_uint(k)), 1, byref(seed), 1, out, n)


BINDINGS = (
    FMI2(2, "2.0", "fmi2Functions.c",
         ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
         ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"), ()),
    FMI3(3, "3.0", "fmi3Functions.c",
         ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
         ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64"), ("fmi3",)),
)
"""The FMI versions this package builds and the master runs."""
VERSIONS = tuple(b.name for b in BINDINGS)
"""Their modelDescription.xml fmiVersion: "2.0", "3.0"."""


def binding(version: int | str) -> Binding:
    """The binding of FMI `version` (2 or "2.0", ...); ValueError naming the known ones."""
    for b in BINDINGS:
        if version in (b.major, b.name):
            return b
    raise ValueError(f"FMI {version}: one of {', '.join(VERSIONS)}")
