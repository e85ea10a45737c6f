"""The FMI calls the master makes, for FMI 2.0 and FMI 3.0 FMUs alike (through fmpy).

An FMU is opened with fmpy's class for its version and interface; the calls of the loop
(set the inputs, step, read the outputs; set the states, a directional derivative) are
resolved once from its shared library and bound to fixed buffers, so that a step is the
same few C calls in either version.
"""

from __future__ import annotations

from collections.abc import Callable
from ctypes import Array, byref, c_bool, c_double, c_uint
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
)
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.logging import addLoggerProxy

VERSIONS = ("2.0", "3.0")
"""The FMI versions the master runs."""


class FMILog:
    """The FMU's messages as (status, category, message), from FMI 2.0's callbacks
    (calloc/free and a logger) or FMI 3.0's logMessage."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []

        def logger(env, name, status, category, message):  # noqa: ANN001
            self.messages.append((status, category.decode(), message.decode()))

        def log_message(env, status, category, message):  # noqa: ANN001
            self.messages.append((status, category.decode(), message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self.callbacks))  # formats the logger's printf arguments
        self.log_message = log_message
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


def open_fmu(version: str, kind: str, guid: str, unzipped: str, identifier: str, name: str,
             log: FMILog) -> Any:  # noqa: ANN401 - fmpy's FMU2Slave, FMU3Model, ...
    """An instance (`kind` "cs" or "me") of the extracted FMU, logging into `log`."""
    cls = {("2.0", "cs"): FMU2Slave, ("2.0", "me"): FMU2Model, ("3.0", "cs"): FMU3Slave,
           ("3.0", "me"): FMU3Model}[version, kind]
    fmu = cls(guid=guid, unzipDirectory=unzipped, modelIdentifier=identifier,
              instanceName=name)
    if version == "2.0":
        fmu.instantiate(callbacks=log.callbacks)
    else:
        fmu.instantiate(logMessage=log.log_message)
    return fmu


def set_value(fmu: Any, version: str, vr: int, value: float | bool,  # noqa: ANN401
              boolean: bool) -> None:
    """One start value or parameter."""
    if boolean:
        fmu.setBoolean([vr], [bool(value)])
    elif version == "2.0":
        fmu.setReal([vr], [float(value)])
    else:
        fmu.setFloat64([vr], [float(value)])


def initialize(fmu: Any, version: str, start: float, values: Callable[[], None]  # noqa: ANN401
               ) -> None:
    """Start time, then `values()` (the start values), then initialization."""
    if version == "2.0":
        fmu.setupExperiment(startTime=start)
        values()
        fmu.enterInitializationMode()
    else:
        values()
        fmu.enterInitializationMode(startTime=start)
    fmu.exitInitializationMode()


def setter(fmu: Any, version: str, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
    """fmi2SetReal / fmi3SetFloat64 of `values` at `vr`: a call with no argument."""
    n = len(vr)
    if version == "2.0":
        return partial(fmu.dll.fmi2SetReal, fmu.component, vr, n, values)
    return partial(fmu.dll.fmi3SetFloat64, fmu.component, vr, n, values, n)


def getter(fmu: Any, version: str, vr: Array, values: Array) -> Callable[[], int]:  # noqa: ANN401
    """fmi2GetReal / fmi3GetFloat64 into `values` from `vr`: a call with no argument."""
    n = len(vr)
    if version == "2.0":
        return partial(fmu.dll.fmi2GetReal, fmu.component, vr, n, values)
    return partial(fmu.dll.fmi3GetFloat64, fmu.component, vr, n, values, n)


def stepper(fmu: Any, version: str) -> Callable[[float, float], int]:  # noqa: ANN401
    """doStep(t, h) → its status."""
    if version == "2.0":
        return lambda t, h: fmu.dll.fmi2DoStep(fmu.component, t, h, 1)
    flags = [c_bool() for _ in range(3)]
    last = c_double()
    refs = (*(byref(f) for f in flags), byref(last))
    return lambda t, h: fmu.dll.fmi3DoStep(fmu.component, t, h, True, *refs)


def state_setter(fmu: Any, version: str) -> Callable[[Array, int], int]:  # noqa: ANN401
    """setContinuousStates(x, nx)."""
    name = "fmi2SetContinuousStates" if version == "2.0" else "fmi3SetContinuousStates"
    return partial(getattr(fmu.dll, name), fmu.component)


def directional(fmu: Any, version: str, unknowns: Array, out: Array  # noqa: ANN401
                ) -> Callable[[int], int]:
    """The derivative of `unknowns` along the known of value reference k (seed 1) into
    `out`: d(k) → its status."""
    seed = c_double(1.0)
    n = len(unknowns)
    if version == "2.0":
        return lambda k: fmu.dll.fmi2GetDirectionalDerivative(
            fmu.component, unknowns, n, byref(c_uint(k)), 1, byref(seed), out)
    return lambda k: fmu.dll.fmi3GetDirectionalDerivative(
        fmu.component, unknowns, n, byref(c_uint(k)), 1, byref(seed), 1, out, n)


def reset(fmu: Any, version: str) -> int:  # noqa: ANN401
    return (fmu.dll.fmi2Reset if version == "2.0" else fmu.dll.fmi3Reset)(fmu.component)
