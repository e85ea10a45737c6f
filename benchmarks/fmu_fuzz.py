"""A stateful fuzzer of our FMUs' FMI layer, FMI 2.0 and 3.0 (docs/fmu.md, "The fuzzer").

    python benchmarks/fmu_fuzz.py [--fmu PATH | --preset NAME] [--fmi 2|3] [--sequences N]
                                  [--seed S] [--asan] [--calls K] [--timeout T] [--replay I]

The FMU is any this package builds, read from its modelDescription.xml: the plant (Model
Exchange and Co-Simulation, FMU states) or a controller (Co-Simulation only, no continuous
state; the QP's with its solver's memory: no FMU states, one instance per process), of FMI
2.0 or 3.0. Each sequence (seeded by S and its number, so any one can be replayed alone) makes
up to K random FMI calls through ctypes on the FMU's shared library: instantiate Model
Exchange and Co-Simulation instances (and refused instantiations: a wrong token, no name, an
interface type or option the FMU does not have, a second instance of a once-per-process
FMU), set up, enter and exit initialization, Get and Set of every type with valid and invalid
value references, value counts and values (NaN, ±inf, huge, subnormal), DoStep with any step
(0, negative, 1e16, 1.7e308, NaN, ...) and communication point, the Model Exchange and the
Co-Simulation calls on either type, FMI 3.0's calls of what the FMU does not have (clocks,
configuration mode, step mode, adjoint derivatives), directional derivatives, logging, FMU
states got, set, freed, serialized and deserialized (the bytes corrupted field by field or bit
by bit), reset, terminate, and calls with freed instances and freed states.

After every call it checks: the status is OK or Error (a valid status at all); a call the
state tables forbid in the instance's state (the fuzzer's own machine, stepped by each call's
outcome), one of the other interface type, or of a capability the FMU does not declare, is
refused; a refused call is logged and changes nothing but the machine state (now "error");
where the FMU has FMU states, the instance's whole state read through its serialized FMU
state is valid after every call (time finite, every value within its min/max, the machine
state the fuzzer's), and a deserialized state is accepted exactly when it is valid for the
instance; values read after OK are finite; after DoStep(t, h) the time is t + h; calls with a
freed instance return Error and log nothing. The sequences run in a worker process so that a
crash (or a sanitizer report) is a finding, not the end of the run, and a sequence that makes
no progress for T seconds is a hang. `--asan` compiles the FMU's binary from its own
sources/ with AddressSanitizer and UndefinedBehaviorSanitizer (fmu/build.py
`SANITIZE_FLAGS`) and preloads libasan into the worker.

Prints the counts: sequences, calls, findings (by kind), and the time taken; exit status 1
if anything was found.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import xml.etree.ElementTree as ET
import zipfile
from collections import Counter
from ctypes import (
    CDLL,
    CFUNCTYPE,
    POINTER,
    Structure,
    addressof,
    byref,
    c_bool,
    c_char_p,
    c_double,
    c_float,
    c_int,
    c_size_t,
    c_uint,
    c_void_p,
    cast,
    create_string_buffer,
    sizeof,
    string_at,
)
from pathlib import Path

from selfmotion.fmu import contract
from selfmotion.fmu.snapshot import INTERNAL_STEP, SNAPSHOT_MAGIC, snapshot_type

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
ME, CS = 0, 1
TYPE_NAMES = {ME: "ModelExchange", CS: "CoSimulation"}

# Machine states (the bits of ModelState in fmu/c/core.c; FMI 3.0's stepMode is stepComplete).
INSTANTIATED, INIT, EVENT, CONT, STEP_COMPLETE, STEP_FAILED, TERMINATED, ERR = (
    1 << k for k in range(8))
STATE_NAMES = {INSTANTIATED: "instantiated", INIT: "initializationMode", EVENT: "eventMode",
               CONT: "continuousTimeMode", STEP_COMPLETE: "stepComplete",
               STEP_FAILED: "stepFailed", TERMINATED: "terminated", ERR: "error"}
ANY = sum(STATE_NAMES)
INITIALIZED = ANY & ~INSTANTIATED
REACHABLE = {ME: INSTANTIATED | INIT | EVENT | CONT | TERMINATED | ERR,
             CS: INSTANTIATED | INIT | STEP_COMPLETE | TERMINATED | ERR}
"""Machine states an instance of each type can be in (StepFailed is never entered)."""

BOTH = (ME, CS)
ALLOWED: dict[str, tuple[tuple[int, ...], int]] = {
    # FMI 2.0 sections 3.2.3 and 4.2.4: the interface types and the states a call is
    # allowed in (StepInProgress, never entered here, left out), by the FMI 2.0 function's
    # name without its prefix; an FMI 3.0 function has the entry of the FMI 2.0 function of
    # the same meaning (FMI3_OPERATIONS), whose states FMI 3.0's tables give it too for the
    # states this FMU has. The oracle: a call outside these must return Error.
    "SetDebugLogging": (BOTH, ANY),
    "SetupExperiment": (BOTH, INSTANTIATED),
    "EnterInitializationMode": (BOTH, INSTANTIATED),
    "ExitInitializationMode": (BOTH, INIT),
    "Terminate": (BOTH, EVENT | CONT | STEP_COMPLETE | STEP_FAILED),
    "Reset": (BOTH, ANY),
    "GetReal": (BOTH, INITIALIZED),
    "GetInteger": (BOTH, INITIALIZED),
    "GetBoolean": (BOTH, INITIALIZED),
    "GetString": (BOTH, INITIALIZED),
    "SetReal": (BOTH, INSTANTIATED | INIT | EVENT | CONT | STEP_COMPLETE),
    "SetInteger": (BOTH, INSTANTIATED | INIT | EVENT | STEP_COMPLETE),
    "SetBoolean": (BOTH, INSTANTIATED | INIT | EVENT | STEP_COMPLETE),
    "SetString": (BOTH, INSTANTIATED | INIT | EVENT | STEP_COMPLETE),
    "GetFMUstate": (BOTH, ANY),
    "SetFMUstate": (BOTH, ANY),
    "FreeFMUstate": (BOTH, ANY),
    "SerializedFMUstateSize": (BOTH, ANY),
    "SerializeFMUstate": (BOTH, ANY),
    "DeSerializeFMUstate": (BOTH, ANY),
    "GetDirectionalDerivative": (BOTH, INITIALIZED),
    "EnterEventMode": ((ME,), EVENT | CONT),
    "NewDiscreteStates": ((ME,), EVENT),
    "EnterContinuousTimeMode": ((ME,), EVENT),
    "CompletedIntegratorStep": ((ME,), CONT),
    "SetTime": ((ME,), EVENT | CONT),
    "SetContinuousStates": ((ME,), CONT),
    "GetEventIndicators": ((ME,), INIT | EVENT | CONT | TERMINATED | ERR),
    "GetContinuousStates": ((ME,), INIT | EVENT | CONT | TERMINATED | ERR),
    "GetDerivatives": ((ME,), EVENT | CONT | TERMINATED | ERR),
    "GetNominalsOfContinuousStates": ((ME,), INSTANTIATED | EVENT | CONT | TERMINATED | ERR),
    "SetRealInputDerivatives": ((CS,), INSTANTIATED | INIT | STEP_COMPLETE),
    "GetRealOutputDerivatives": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED | ERR),
    "DoStep": ((CS,), STEP_COMPLETE),
    "CancelStep": ((CS,), 0),
    "GetStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "GetRealStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "GetIntegerStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "GetBooleanStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "GetStringStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    # FMI 3.0's queries of a live instance (numbers of states and event indicators, clocks
    # of which the FMU has none), and what the FMU does not have: never OK.
    "AnyState": (BOTH, ANY),
    "Unsupported": (BOTH, 0),
}

TRANSITIONS: dict[str, int | None] = {
    # The machine state after OK (ExitInitializationMode's depends on the interface type,
    # SetFMUstate's is the state's); calls not named here leave it as it is.
    "EnterInitializationMode": INIT, "ExitInitializationMode": None, "Terminate": TERMINATED,
    "Reset": INSTANTIATED, "EnterEventMode": EVENT, "EnterContinuousTimeMode": CONT,
    "SetFMUstate": None,
}

D = c_double
PD, PU, PI, PV = POINTER(c_double), POINTER(c_uint), POINTER(c_int), POINTER(c_void_p)
PB, PS = POINTER(c_bool), POINTER(c_size_t)
ARGTYPES2: dict[str, list] = {
    "fmi2SetDebugLogging": [c_int, c_size_t, POINTER(c_char_p)],
    "fmi2SetupExperiment": [c_int, D, D, c_int, D],
    "fmi2EnterInitializationMode": [], "fmi2ExitInitializationMode": [],
    "fmi2Terminate": [], "fmi2Reset": [],
    "fmi2GetReal": [PU, c_size_t, PD], "fmi2SetReal": [PU, c_size_t, PD],
    "fmi2GetInteger": [PU, c_size_t, PI], "fmi2SetInteger": [PU, c_size_t, PI],
    "fmi2GetBoolean": [PU, c_size_t, PI], "fmi2SetBoolean": [PU, c_size_t, PI],
    "fmi2GetString": [PU, c_size_t, POINTER(c_char_p)],
    "fmi2SetString": [PU, c_size_t, POINTER(c_char_p)],
    "fmi2GetFMUstate": [PV], "fmi2SetFMUstate": [c_void_p], "fmi2FreeFMUstate": [PV],
    "fmi2SerializedFMUstateSize": [c_void_p, PS],
    "fmi2SerializeFMUstate": [c_void_p, c_char_p, c_size_t],
    "fmi2DeSerializeFMUstate": [c_char_p, c_size_t, PV],
    "fmi2GetDirectionalDerivative": [PU, c_size_t, PU, c_size_t, PD, PD],
    "fmi2EnterEventMode": [], "fmi2NewDiscreteStates": [c_void_p],
    "fmi2EnterContinuousTimeMode": [], "fmi2CompletedIntegratorStep": [c_int, PI, PI],
    "fmi2SetTime": [D], "fmi2SetContinuousStates": [PD, c_size_t],
    "fmi2GetEventIndicators": [PD, c_size_t], "fmi2GetContinuousStates": [PD, c_size_t],
    "fmi2GetDerivatives": [PD, c_size_t], "fmi2GetNominalsOfContinuousStates": [PD, c_size_t],
    "fmi2SetRealInputDerivatives": [PU, c_size_t, PI, PD],
    "fmi2GetRealOutputDerivatives": [PU, c_size_t, PI, PD],
    "fmi2DoStep": [D, D, c_int], "fmi2CancelStep": [],
    "fmi2GetStatus": [c_int, PI], "fmi2GetRealStatus": [c_int, PD],
    "fmi2GetIntegerStatus": [c_int, PI], "fmi2GetBooleanStatus": [c_int, PI],
    "fmi2GetStringStatus": [c_int, POINTER(c_char_p)],
}
ARGTYPES3: dict[str, list] = {
    "fmi3SetDebugLogging": [c_bool, c_size_t, POINTER(c_char_p)],
    "fmi3EnterInitializationMode": [c_bool, D, D, c_bool, D],
    "fmi3ExitInitializationMode": [], "fmi3Terminate": [], "fmi3Reset": [],
    "fmi3GetFloat64": [PU, c_size_t, PD, c_size_t], "fmi3SetFloat64": [PU, c_size_t, PD, c_size_t],
    "fmi3GetFloat32": [PU, c_size_t, POINTER(c_float), c_size_t],
    "fmi3SetFloat32": [PU, c_size_t, POINTER(c_float), c_size_t],
    "fmi3GetInt32": [PU, c_size_t, PI, c_size_t], "fmi3SetInt32": [PU, c_size_t, PI, c_size_t],
    "fmi3GetBoolean": [PU, c_size_t, PB, c_size_t], "fmi3SetBoolean": [PU, c_size_t, PB, c_size_t],
    "fmi3GetString": [PU, c_size_t, POINTER(c_char_p), c_size_t],
    "fmi3SetString": [PU, c_size_t, POINTER(c_char_p), c_size_t],
    "fmi3GetFMUState": [PV], "fmi3SetFMUState": [c_void_p], "fmi3FreeFMUState": [PV],
    "fmi3SerializedFMUStateSize": [c_void_p, PS],
    "fmi3SerializeFMUState": [c_void_p, c_char_p, c_size_t],
    "fmi3DeserializeFMUState": [c_char_p, c_size_t, PV],
    "fmi3GetDirectionalDerivative": [PU, c_size_t, PU, c_size_t, PD, c_size_t, PD, c_size_t],
    "fmi3GetAdjointDerivative": [PU, c_size_t, PU, c_size_t, PD, c_size_t, PD, c_size_t],
    "fmi3EnterEventMode": [], "fmi3UpdateDiscreteStates": [PB, PB, PB, PB, PB, PD],
    "fmi3EvaluateDiscreteStates": [],
    "fmi3EnterContinuousTimeMode": [], "fmi3CompletedIntegratorStep": [c_bool, PB, PB],
    "fmi3SetTime": [D], "fmi3SetContinuousStates": [PD, c_size_t],
    "fmi3GetContinuousStateDerivatives": [PD, c_size_t], "fmi3GetEventIndicators": [PD, c_size_t],
    "fmi3GetContinuousStates": [PD, c_size_t], "fmi3GetNominalsOfContinuousStates": [PD, c_size_t],
    "fmi3GetNumberOfEventIndicators": [PS], "fmi3GetNumberOfContinuousStates": [PS],
    "fmi3DoStep": [D, D, c_bool, PB, PB, PB, PD],
    "fmi3EnterConfigurationMode": [], "fmi3ExitConfigurationMode": [], "fmi3EnterStepMode": [],
    "fmi3GetOutputDerivatives": [PU, c_size_t, PI, PD, c_size_t],
    "fmi3GetClock": [PU, c_size_t, PB],
    "fmi3GetIntervalDecimal": [PU, c_size_t, PD, PI],
    "fmi3GetNumberOfVariableDependencies": [c_uint, PS],
    "fmi3ActivateModelPartition": [c_uint, D],
}
FMI3_OPERATIONS = {
    # Each FMI 3.0 function's entry of ALLOWED (the rest: its own name without "fmi3").
    "fmi3GetFloat64": "GetReal", "fmi3SetFloat64": "SetReal", "fmi3GetFloat32": "GetReal",
    "fmi3SetFloat32": "SetReal", "fmi3GetInt32": "GetInteger", "fmi3SetInt32": "SetInteger",
    "fmi3GetFMUState": "GetFMUstate", "fmi3SetFMUState": "SetFMUstate",
    "fmi3FreeFMUState": "FreeFMUstate", "fmi3SerializedFMUStateSize": "SerializedFMUstateSize",
    "fmi3SerializeFMUState": "SerializeFMUstate",
    "fmi3DeserializeFMUState": "DeSerializeFMUstate",
    "fmi3UpdateDiscreteStates": "NewDiscreteStates",
    "fmi3GetContinuousStateDerivatives": "GetDerivatives",
    "fmi3GetNumberOfEventIndicators": "AnyState", "fmi3GetNumberOfContinuousStates": "AnyState",
    "fmi3EvaluateDiscreteStates": "AnyState", "fmi3GetClock": "AnyState",
    **{name: "Unsupported" for name in (
        "fmi3GetAdjointDerivative", "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
        "fmi3EnterStepMode", "fmi3GetOutputDerivatives", "fmi3GetIntervalDecimal",
        "fmi3GetNumberOfVariableDependencies", "fmi3ActivateModelPartition")},
}
MAKES_FMU_STATE = ("GetFMUstate", "DeSerializeFMUstate")
"""Calls that only an FMU with FMU states (canGetAndSetFMUstate) may answer with OK."""

INT_FIELDS = ("magic", "state", "type", "stopTimeDefined")

NASTY = (0.0, -0.0, 1.0, -1.0, 0.2, 1e-3, 1e-9, 1e-12, 1e-20, 5e-324, 1e16, 1e300, 1.7e308,
         -1.7e308, math.nan, math.inf, -math.inf)
NASTY_INTS = (-1, 0, 1, 2, 3, 4, 5, 7, 8, 16, 17, 32, 64, 128, 255, 256, 2**31 - 1, -2**31)
NASTY_VRS = (999, 2**31, 2**32 - 1)
STEPS = (0.0, -1e-3, 1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e16, 1.7e308, math.nan, math.inf,
         5e-324, 1e-9)


# ---------------------------------------------------------------------- the FMU's model

class ModelInfo:
    """What modelDescription.xml (FMI 2.0 or 3.0) says: the token, the interface types and
    capabilities, each variable's value reference, causality, min/max and start; and so the
    sizes of the FMU's state (x = the states in the order of their derivatives, u = the
    inputs, p = the parameters but internal_step). Where each settable variable is in it,
    `locate` finds out on the FMU itself."""

    def __init__(self, folder: Path) -> None:
        root = ET.parse(folder / "modelDescription.xml").getroot()
        self.fmi = 3 if root.get("fmiVersion", "").startswith("3") else 2
        self.token = root.get("instantiationToken" if self.fmi == 3 else "guid")
        interfaces = {t: root.find(TYPE_NAMES[t]) for t in BOTH}
        self.types = tuple(t for t, e in interfaces.items() if e is not None)
        cs = interfaces[CS] if interfaces[CS] is not None else interfaces[ME]
        self.identifier = cs.get("modelIdentifier")
        state = "FMUState" if self.fmi == 3 else "FMUstate"
        self.fmu_state = cs.get(f"canGetAndSet{state}") == "true"
        self.directional = cs.get("providesDirectionalDerivative" +
                                  ("s" if self.fmi == 3 else "")) == "true"
        self.once_per_process = any(e.get("canBeInstantiatedOnlyOncePerProcess") == "true"
                                    for e in interfaces.values() if e is not None)
        self.real: dict[int, dict] = {}
        self.boolean: dict[int, dict] = {}
        elements = list(root.find("ModelVariables"))
        state_of: list[str] = []  # each derivative's `derivative` attribute
        for sv in elements:
            vr = int(sv.get("valueReference"))
            typed = sv if self.fmi == 3 else next(iter(sv), None)
            kind = typed.tag if typed is not None else ""
            v = {"name": sv.get("name"), "causality": sv.get("causality", "local"),
                 "initial": sv.get("initial", ""), "start": typed.get("start")}
            if kind in ("Real", "Float64"):
                v.update(min=float(typed.get("min", "-inf")), max=float(typed.get("max", "inf")),
                         start=float(v["start"] or "nan"),
                         derivative=typed.get("derivative") is not None)
                self.real[vr] = v
                if v["derivative"]:
                    state_of.append(typed.get("derivative"))
            elif kind == "Boolean":
                v["start"] = float(v["start"] == "true")
                self.boolean[vr] = v
        if self.fmi == 3:  # `derivative` is the state's value reference
            self.states = [int(s) for s in state_of]
        else:  # its 1-based index in ModelVariables
            self.states = [int(elements[int(s) - 1].get("valueReference")) for s in state_of]
        # A state starts from its start parameter (fmu/contract.py `starts`), where it has one.
        by_name = {v["name"]: v for v in self.real.values()}
        n = len(self.states) // 2
        for vr, start in zip(self.states, contract.starts(n), strict=True):
            if start in by_name:
                self.real[vr]["start"] = by_name[start]["start"]
        self.time_vr = next((vr for vr, v in self.real.items()
                             if v["causality"] == "independent"), None)
        self.inputs = [vr for vr, v in self.real.items() if v["causality"] == "input"]
        self.params = [vr for vr, v in self.real.items()
                       if v["causality"] == "parameter" and v["name"] != INTERNAL_STEP]
        self.internal_step = next((vr for vr, v in self.real.items()
                                   if v["name"] == INTERNAL_STEP), None)
        self.settable = [*self.params, *([self.internal_step] if self.internal_step is not
                                         None else [])]
        self.calculated = [vr for vr, v in self.real.items()
                           if v["derivative"] or v["causality"] == "output"
                           and vr not in self.states]
        self.never_set = {vr for vr, v in self.real.items()
                          if v["derivative"] or v["causality"] in ("independent", "local",
                                                                   "calculatedParameter")
                          or v["causality"] == "output" and v["initial"] != "exact"}
        """Variables no Set may change (FMI 2.0 §3.2.3, FMI 3.0 §2.2.4.1)."""
        self.sizes = {"x": len(self.states), "u": len(self.inputs),
                      "p": len(self.params) + len(self.boolean)}
        self.layout = snapshot_type(*self.sizes.values())
        self.double_fields = ("time", "stopTime", "internalStep", "sampleTime",
                              *(f"{a}[{i}]" for a, n in self.sizes.items() for i in range(n)))
        # Filled by `locate`: each snapshot field's variable (value reference).
        self.fields: dict[str, int] = {f"x[{i}]": vr for i, vr in enumerate(self.states)}
        self.boolean_fields: dict[str, int] = {}

    def locate(self, lib: Library) -> str | None:
        """Finds each settable variable's field in the FMU's state: sets it, alone, to a
        value of its own on a fresh instance and sees which field took it. Returns why the
        state is not laid out as the fuzzer reads it (None if it is)."""
        probe = lib.instantiate(CS, b"probe", self.token.encode())
        if not probe:
            return "no Co-Simulation instance for the probe"
        try:
            fields = [f for f in self.double_fields if f[0] in "up" or f == "internalStep"]
            base = lib.snapshot(probe, self.layout)
            if base is None or base.magic != SNAPSHOT_MAGIC:
                magic = base.magic if base is not None else 0
                return (f"the state has magic {magic:#x} or another size; the fuzzer knows "
                        f"{sizeof(self.layout)} bytes and {SNAPSHOT_MAGIC:#x} "
                        f"(update fmu/snapshot.py)")
            for vr in [*self.inputs, *self.settable, *self.boolean]:
                boolean = vr in self.boolean
                v = self.boolean[vr] if boolean else self.real[vr]
                value = 1.0 - v["start"] if boolean else probe_value(v)
                if lib.set_values(probe, vr, value, boolean) != OK:
                    return f"{v['name']} cannot be set on a new instance: {lib.last_message}"
                s = lib.snapshot(probe, self.layout)
                took = [f for f in fields if get_field(s, f) != get_field(base, f)]
                if len(took) != 1 or get_field(s, took[0]) != value:
                    return f"setting {v['name']} to {value!r} changed {took or 'no field'}"
                (self.boolean_fields if boolean else self.fields)[took[0]] = vr
                if lib.set_values(probe, vr, v["start"], boolean) != OK:
                    return f"{v['name']} cannot be set back to its start"
            return self.layout_problem(lib.snapshot(probe, self.layout))
        finally:
            lib.free_instance(probe)

    def layout_problem(self, s: Structure) -> str | None:
        """Why the fresh instance's state `s` does not have the start values where the layout
        puts them (None if it does)."""
        for fields, table in ((self.fields, self.real), (self.boolean_fields, self.boolean)):
            for field, vr in fields.items():
                if get_field(s, field) != table[vr]["start"]:
                    return f"{field} = {get_field(s, field)!r}, {table[vr]['name']} starts at " \
                           f"{table[vr]['start']!r}"
        return None

    def invalid(self, s: Structure, fmu_type: int) -> str | None:
        """Why `s` is not a valid state for an instance of `fmu_type` (None if it is)."""
        if s.magic != SNAPSHOT_MAGIC:
            return f"magic = {s.magic:#x}"
        if s.type != fmu_type:
            return f"type = {s.type}"
        if s.state not in STATE_NAMES or not s.state & REACHABLE[fmu_type]:
            return f"state = {s.state}"
        if s.stopTimeDefined not in (0, 1):
            return f"stopTimeDefined = {s.stopTimeDefined}"
        if not (math.isfinite(s.time) and math.isfinite(s.stopTime)
                and math.isfinite(s.sampleTime)):
            return f"time = {s.time}, stopTime = {s.stopTime}, sampleTime = {s.sampleTime}"
        if (fmu_type == CS and s.stopTimeDefined
                and s.time > s.stopTime + 1e-9 * max(1.0, abs(s.stopTime))):
            return f"time = {s.time} > stopTime = {s.stopTime}"
        if not self.states and s.sampleTime > s.time + 1e-9 * max(1.0, abs(s.time)):
            return f"sampleTime = {s.sampleTime} > time = {s.time} (the inputs' sample is " \
                   f"later than the instance)"
        for field, vr in self.fields.items():
            value = get_field(s, field)
            v = self.real[vr]
            if not (math.isfinite(value) and v["min"] <= value <= v["max"]):
                return f"{field} ({v['name']}) = {value}"
        for field, vr in self.boolean_fields.items():
            if get_field(s, field) not in (0.0, 1.0):
                return f"{field} ({self.boolean[vr]['name']}) = {get_field(s, field)}"
        return None


def probe_value(v: dict) -> float:
    """A value of the variable `v` other than its start, within its min/max."""
    start = v["start"] if math.isfinite(v["start"]) else 0.0
    step = 2.0 ** -7 * max(1.0, abs(start))
    return start + step if start + step <= v["max"] else start - step


def get_field(s: Structure, field: str):
    name, _, index = field.partition("[")
    return getattr(s, name)[int(index[:-1])] if index else getattr(s, name)


def set_field(s: Structure, field: str, value) -> None:
    name, _, index = field.partition("[")
    if index:
        getattr(s, name)[int(index[:-1])] = value
    else:
        setattr(s, name, value)


# ---------------------------------------------------------------------- the worker

class Library:
    """The FMU's shared library: its API's functions typed (`f`, by name), the logger
    (keeps a count and the last message), instantiation and freeing; FMI 2.0's here,
    FMI 3.0's in `Library3`."""

    fmi = 2
    prefix = "fmi2"
    ARGTYPES = ARGTYPES2
    BAD_INSTANTIATIONS = 4
    # The logger is variadic; the FMU's messages come as ("%s", text) or ("%s: %s", function,
    # text), and the first variadic arguments arrive where further fixed ones would
    # (x86-64 and AArch64 Linux). Other formats are kept as they are.
    LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p, c_void_p,
                       c_void_p)
    DEAD_CALLS = ("fmi2Reset", "fmi2Terminate", "fmi2EnterInitializationMode", "fmi2CancelStep",
                  "fmi2EnterEventMode")

    def __init__(self, path: Path) -> None:
        self.dll = CDLL(str(path))
        self.f = {}
        for name, argtypes in self.ARGTYPES.items():
            fn = self.dll[name]
            fn.argtypes, fn.restype = [c_void_p, *argtypes], c_int
            self.f[name] = fn
        self.free_instance = self.dll[f"{self.prefix}FreeInstance"]
        self.free_instance.argtypes, self.free_instance.restype = [c_void_p], None
        self.errors_logged = 0
        self.messages_logged = 0
        self.last_message = ""
        self._logger = self.LOGGER(self.logger)  # kept alive for the process: the FMU holds it
        self.bind()

    def log(self, status: int, text: bytes) -> None:
        self.messages_logged += 1
        if status == ERROR:
            self.errors_logged += 1
        self.last_message = text.decode(errors="replace")

    def logger(self, env, name, status, category, message, a1, a2) -> None:  # noqa: ANN001
        if message == b"%s" and a1:
            text = string_at(a1)
        elif message == b"%s: %s" and a1 and a2:
            text = string_at(a1) + b": " + string_at(a2)
        else:
            text = message or b""
        self.log(status, text)

    def bind(self) -> None:
        self._instantiate = self.dll["fmi2Instantiate"]
        self._instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int,
                                      c_int]
        self._instantiate.restype = c_void_p
        libc = CDLL(None)
        self.callbacks = (c_void_p * 5)(cast(self._logger, c_void_p).value,
                                        cast(libc.calloc, c_void_p).value,
                                        cast(libc.free, c_void_p).value, None, None)

    def op(self, name: str) -> str:
        """The entry of ALLOWED of the function `name`."""
        return name[4:]

    def instantiate(self, fmu_type: int, name: bytes | None, token: bytes | None,
                    logging: bool = False, bad: int | None = None) -> int | None:
        """An instance, or None; `bad` (< BAD_INSTANTIATIONS) picks a wrong argument: 0 a
        wrong token, 1 none, 2 an empty name, then the API's own."""
        name, token = wrong(name, token, bad)
        if bad == 3:
            fmu_type = 7
        return self._instantiate(name, fmu_type, token, b"", self.callbacks, 0, int(logging))

    # ------------------------------------------------ uncounted calls of the oracle

    def set_values(self, ptr: int, vr: int, value: float, boolean: bool = False) -> int:
        """Sets one Real (or Boolean) variable."""
        if boolean:
            return self.f["fmi2SetBoolean"](ptr, (c_uint * 1)(vr), 1, (c_int * 1)(int(value)))
        return self.f["fmi2SetReal"](ptr, (c_uint * 1)(vr), 1, (c_double * 1)(value))

    def get_reals(self, ptr: int, vrs: list[int]) -> list[float] | None:
        out = (c_double * max(len(vrs), 1))()
        if self.f["fmi2GetReal"](ptr, (c_uint * max(len(vrs), 1))(*vrs), len(vrs), out) != OK:
            return None
        return list(out[:len(vrs)])

    def get_state(self, ptr: int, state: c_void_p) -> int:
        return self.f[f"{self.prefix}Get{self.state_word}"](ptr, byref(state))

    def free_state(self, ptr: int, state: c_void_p) -> int:
        return self.f[f"{self.prefix}Free{self.state_word}"](ptr, byref(state))

    def serialize(self, ptr: int, state: int, size: int) -> bytes | None:
        buffer = create_string_buffer(size)
        if self.f[f"{self.prefix}Serialize{self.state_word}"](ptr, state, buffer, size) != OK:
            return None
        return buffer.raw

    state_word = "FMUstate"

    def snapshot(self, ptr: int, layout: type[Structure]) -> Structure | None:
        """The instance's whole state, through a new FMU state (freed again)."""
        state = c_void_p()
        if self.get_state(ptr, state) != OK:
            return None
        data = self.serialize(ptr, state.value, sizeof(layout))
        self.free_state(ptr, state)
        return layout.from_buffer_copy(data) if data is not None else None


def wrong(name: bytes | None, token: bytes | None, bad: int | None
          ) -> tuple[bytes | None, bytes | None]:
    """The instance name and token of the bad instantiation `bad` (0, 1, 2; else as given)."""
    return (b"" if bad == 2 else name), (b"{wrong}" if bad == 0 else None if bad == 1 else token)


class Library3(Library):
    """FMI 3.0's functions: instantiation per interface type, a logger of fixed arguments,
    value counts, Booleans as C's bool."""

    fmi = 3
    prefix = "fmi3"
    ARGTYPES = ARGTYPES3
    BAD_INSTANTIATIONS = 6
    LOGGER = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)
    DEAD_CALLS = ("fmi3Reset", "fmi3Terminate", "fmi3ExitInitializationMode",
                  "fmi3EnterEventMode", "fmi3EnterContinuousTimeMode")
    state_word = "FMUState"

    def logger(self, env, status, category, message) -> None:  # noqa: ANN001
        self.log(status, message or b"")

    def bind(self) -> None:
        for name, argtypes in {
                "ModelExchange": [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_void_p,
                                  self.LOGGER],
                "CoSimulation": [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool, c_bool,
                                 PU, c_size_t, c_void_p, self.LOGGER, c_void_p],
                "ScheduledExecution": [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_void_p,
                                       self.LOGGER, c_void_p, c_void_p, c_void_p]}.items():
            fn = self.dll[f"fmi3Instantiate{name}"]
            fn.argtypes, fn.restype = argtypes, c_void_p
            setattr(self, f"_{name}", fn)
        # The instance environment: memory of ours that the FMU must pass back, never free.
        self.environment = create_string_buffer(64)

    def op(self, name: str) -> str:
        return FMI3_OPERATIONS.get(name, name[4:])

    def instantiate(self, fmu_type: int, name: bytes | None, token: bytes | None,
                    logging: bool = False, bad: int | None = None) -> int | None:
        name, token = wrong(name, token, bad)
        env = addressof(self.environment)
        if bad == 5:
            return self._ScheduledExecution(name, token, b"", False, logging, env, self._logger,
                                            None, None, None)
        if fmu_type == ME:
            return self._ModelExchange(name, token, b"", False, logging, env, self._logger)
        required = (c_uint * 1)(1)
        return self._CoSimulation(name, token, b"", False, logging, bad == 3, False, required,
                                  int(bad == 4), env, self._logger, None)

    def set_values(self, ptr: int, vr: int, value: float, boolean: bool = False) -> int:
        if boolean:
            return self.f["fmi3SetBoolean"](ptr, (c_uint * 1)(vr), 1, (c_bool * 1)(bool(value)),
                                            1)
        return self.f["fmi3SetFloat64"](ptr, (c_uint * 1)(vr), 1, (c_double * 1)(value), 1)

    def get_reals(self, ptr: int, vrs: list[int]) -> list[float] | None:
        out = (c_double * max(len(vrs), 1))()
        if self.f["fmi3GetFloat64"](ptr, (c_uint * max(len(vrs), 1))(*vrs), len(vrs), out,
                                    len(vrs)) != OK:
            return None
        return list(out[:len(vrs)])


class Instance:
    def __init__(self, ptr: int, fmu_type: int) -> None:
        self.ptr = ptr
        self.type = fmu_type
        self.state = INSTANTIATED  # the fuzzer's own machine, stepped by each call's outcome
        self.time = 0.0  # the time of the instance as far as the fuzzer knows
        self.oracle = c_void_p()  # the FMU state the oracle reads the instance through
        self.snap: Structure | None = None


class Sequence:
    """One random call sequence and its checks."""

    def __init__(self, lib: Library, info: ModelInfo, rng: random.Random, calls: int,
                 trace: bool = False) -> None:
        self.lib, self.info, self.rng, self.budget, self.trace = lib, info, rng, calls, trace
        self.v3 = lib.fmi == 3
        self.p = lib.prefix
        self.instances: list[Instance] = []
        self.dead_instances: list[int] = []
        self.states: list[int] = []  # live FMU states made by the sequence's calls
        self.dead_states: list[int] = []
        self.blobs: list[bytes] = []  # serialized states seen
        self.calls = 0
        self.ok = 0
        self.findings: list[dict] = []
        self.op = ""

    # ------------------------------------------------------------- bookkeeping

    def finding(self, kind: str, detail: str) -> None:
        self.findings.append({"kind": kind, "op": self.op, "detail": detail,
                              "last_message": self.lib.last_message})
        if self.trace:
            print(f"  FINDING {kind}: {detail}", flush=True)

    def live_pointers(self) -> set[int]:
        return ({i.ptr for i in self.instances} | set(self.states)
                | {i.oracle.value for i in self.instances if i.oracle.value})

    def read(self, inst: Instance) -> Structure | None:
        """The instance's whole state through its oracle FMU state (not a counted call)."""
        if not self.info.fmu_state:
            return None
        lib, size = self.lib, sizeof(self.info.layout)
        if lib.get_state(inst.ptr, inst.oracle) != OK:
            self.finding("oracle", "getting the FMU state refused on a live instance")
            return None
        data = lib.serialize(inst.ptr, inst.oracle.value, size)
        if data is None:
            self.finding("oracle", "serializing the FMU state refused on a live instance")
            return None
        return self.info.layout.from_buffer_copy(data)

    def values(self, inst: Instance) -> list[float] | None:
        """The inputs and parameters as GetReal reads them (an FMU without FMU states),
        where the machine state allows it (not a counted call)."""
        if self.info.fmu_state or not inst.state & ALLOWED["GetReal"][1]:
            return None
        return self.lib.get_reals(inst.ptr, [*self.info.inputs, *self.info.settable])

    def call(self, inst: Instance | None, name: str, *args, ptr: int | None = None) -> int:
        """Calls the function `name` on `inst` and checks what every call must satisfy."""
        self.calls += 1
        self.op = name
        op = self.lib.op(name)
        target = inst.ptr if inst else ptr
        if inst is not None and inst.snap is None and self.info.fmu_state:
            inst.snap = self.read(inst)
            if inst.snap is None:
                return ERROR
        before = inst.snap if inst else None
        before_state = inst.state if inst else 0
        before_values = self.values(inst) if inst else None
        errors = self.lib.errors_logged
        messages = self.lib.messages_logged
        status = self.lib.f[name](target, *args)
        self.ok += status == OK
        if self.trace:
            where = f"{TYPE_NAMES[inst.type]} {inst.ptr:#x}" if inst else f"{target}"
            said = self.lib.last_message[:120] if self.lib.messages_logged != messages else ""
            print(f"  {name}({where}, ...) = {status}  {said}", flush=True)
        if status not in range(6):
            self.finding("status", f"{name} returned {status}, not a status")
        elif status not in (OK, ERROR):
            self.finding("status", f"{name} returned {status} (only OK or Error)")
        if inst is None:  # a freed or foreign pointer
            if status != ERROR:
                self.finding("dead instance", f"{name} on a pointer that is no live instance "
                             f"returned {status}")
            if self.lib.messages_logged != messages:
                self.finding("dead instance", f"{name} on a dead instance logged")
            return status
        types, states = ALLOWED[op]
        if status == OK and (inst.type not in types or not before_state & states):
            self.finding("state machine", f"{name} accepted on a {TYPE_NAMES[inst.type]} "
                         f"instance in {STATE_NAMES.get(before_state, before_state)}")
        if status == OK and (op in MAKES_FMU_STATE and not self.info.fmu_state
                             or op == "GetDirectionalDerivative" and not self.info.directional):
            self.finding("capability", f"{name} accepted, which the FMU does not declare")
        if status == ERROR:
            inst.state = ERR
            if self.lib.errors_logged == errors:
                self.finding("unlogged error", f"{name} returned Error and logged nothing")
        elif status == OK and op in TRANSITIONS:
            target_state = TRANSITIONS[op]
            if op == "ExitInitializationMode":
                target_state = EVENT if inst.type == ME else STEP_COMPLETE
            inst.state = target_state if target_state is not None else inst.state
        after = self.read(inst)
        if after is None:
            if status == ERROR and before_values is not None:
                now = self.values(inst)
                if now is not None and any(struct.pack("d", a) != struct.pack("d", b)
                                           for a, b in zip(before_values, now, strict=True)):
                    self.finding("refused call changed the instance", f"{name}: the inputs or "
                                 f"parameters read {before_values} -> {now}")
            return status
        if op == "SetFMUstate" and status == OK:
            inst.state = after.state
        reason = self.info.invalid(after, inst.type)
        if reason:
            self.finding("invalid instance state", f"after {name} = {status}: {reason}")
        if after.state != inst.state:
            self.finding("machine state", f"after {name} = {status} the instance is in "
                         f"{STATE_NAMES.get(after.state, after.state)}, not "
                         f"{STATE_NAMES.get(inst.state)}")
            inst.state = after.state if after.state in STATE_NAMES else inst.state
        if status == ERROR:
            moved = self.info.layout.from_buffer_copy(bytes(after))
            moved.state = before.state
            if bytes(moved) != bytes(before):
                self.finding("refused call changed the instance", f"{name}: "
                             f"{describe_difference(before, after, self.info.double_fields)}")
        inst.snap = after
        inst.time = after.time
        return status

    # ------------------------------------------------------------- choices

    def value(self) -> float:
        r = self.rng.random()
        if r < 0.3:
            return self.rng.choice(NASTY)
        if r < 0.9:
            return self.rng.uniform(-3.0, 3.0)
        return math.copysign(10.0 ** self.rng.uniform(-320, 308), self.rng.random() - 0.5)

    def vr(self, known: list[int]) -> int:
        """Mostly one of `known`, else one that is no variable of the type (or none)."""
        if known and self.rng.random() < 0.85:
            return self.rng.choice(known)
        return self.rng.choice((0, max(known, default=0) + 1, *NASTY_VRS))

    def live(self) -> Instance | None:
        return self.rng.choice(self.instances) if self.instances else None

    def count(self, n: int) -> int:
        """An array's length argument for `n` elements: mostly n (FMI 3.0's nValues)."""
        return n if self.rng.random() < 0.93 else self.rng.choice((0, n + 1, max(n - 1, 0)))

    # ------------------------------------------------------------- operations

    def op_instantiate(self) -> None:
        info = self.info
        fmu_type = self.rng.choice(BOTH)
        bad = self.rng.randrange(self.lib.BAD_INSTANTIATIONS) if self.rng.random() < 0.15 \
            else None
        if self.v3 and fmu_type == ME and bad in (3, 4):  # Co-Simulation's options
            bad = 5
        refused = (bad is not None or fmu_type not in info.types
                   or info.once_per_process and bool(self.instances))
        self.calls += 1
        self.op = f"{self.p}Instantiate{TYPE_NAMES[fmu_type] if self.v3 else ''}"
        errors = self.lib.errors_logged
        ptr = self.lib.instantiate(fmu_type, b"fuzz", info.token.encode(),
                                   self.rng.random() < 0.1, bad)
        if refused:
            if ptr:
                why = (f"bad argument {bad}" if bad is not None else "an interface type the "
                       "FMU does not have" if fmu_type not in info.types else
                       "a second instance of an FMU that allows one per process")
                self.finding("instantiate", f"an instantiation that must be refused ({why}) "
                             f"returned an instance")
                self.lib.free_instance(ptr)
            elif self.lib.errors_logged == errors:
                self.finding("unlogged error", f"{self.op} refused and logged nothing")
            return
        if not ptr:
            self.finding("instantiate", f"{self.op} returned NULL: {self.lib.last_message}")
            return
        inst = Instance(ptr, fmu_type)
        self.instances.append(inst)
        if ptr in self.dead_instances:
            self.dead_instances.remove(ptr)
        inst.snap = self.read(inst)

    def free(self, inst: Instance) -> None:
        """Frees the oracle's state, then the instance."""
        if inst.oracle.value:
            self.lib.free_state(inst.ptr, inst.oracle)
        self.calls += 1
        self.op = f"{self.p}FreeInstance"
        self.lib.free_instance(inst.ptr)
        self.instances.remove(inst)
        self.dead_instances.append(inst.ptr)

    def op_free_instance(self) -> None:
        if self.instances and self.rng.random() < 0.7:
            self.free(self.live())
        elif self.dead_instances:  # a second FreeInstance
            ptr = self.rng.choice(self.dead_instances)
            if ptr not in self.live_pointers():
                self.calls += 1
                self.op = f"{self.p}FreeInstance (freed)"
                messages = self.lib.messages_logged
                self.lib.free_instance(ptr)
                if self.lib.messages_logged != messages:
                    self.finding("dead instance", "a second FreeInstance logged")

    def op_dead_call(self) -> None:
        """Any call with a freed instance, or with a pointer that was never an instance."""
        candidates = [p for p in self.dead_instances if p not in self.live_pointers()]
        if candidates and self.rng.random() < 0.8:
            ptr = self.rng.choice(candidates)
        else:
            self._foreign = create_string_buffer(4096)  # readable, but not an instance
            ptr = addressof(self._foreign)
        self.call(None, self.rng.choice(self.lib.DEAD_CALLS), ptr=ptr)

    def experiment(self, inst: Instance) -> tuple[float, bool, float]:
        """A start time, whether a stop time is defined, and a stop time."""
        start = self.value() if self.rng.random() < 0.3 else 0.0
        defined = self.rng.random() < 0.5
        stop = self.value() if self.rng.random() < 0.4 else start + self.rng.choice((1e-3, 1.0))
        return start, defined, stop

    def op_setup(self, inst: Instance) -> None:
        """FMI 2.0's SetupExperiment; FMI 3.0's EnterInitializationMode, which has its
        arguments."""
        start, defined, stop = self.experiment(inst)
        if self.v3:
            status = self.call(inst, "fmi3EnterInitializationMode", self.rng.random() < 0.3,
                               1e-6, start, defined, stop)
        else:
            status = self.call(inst, "fmi2SetupExperiment", 0, 0.0, start, int(defined), stop)
        if status == OK and inst.snap is None:
            inst.time = start

    def op_simple(self, inst: Instance, name: str) -> None:
        """A call without arguments (FMI 3.0's EnterInitializationMode with a plain
        experiment)."""
        if name == "EnterInitializationMode" and self.v3:
            self.call(inst, "fmi3EnterInitializationMode", False, 0.0, inst.time, False, 0.0)
            return
        status = self.call(inst, self.p + name)
        if status == OK and name == "Reset" and inst.snap is None:
            inst.time = 0.0

    def reals(self, n: int) -> c_double:
        return (c_double * max(n, 1))()

    def op_set_real(self, inst: Instance) -> None:
        info = self.info
        n = self.rng.choice((0, 1, 1, 1, 2, 3))
        r = self.rng.random()
        pool = (info.inputs if r < 0.4 else info.states if r < 0.6 else
                info.settable if r < 0.85 else None)
        vrs = [self.rng.choice(pool) if pool else self.vr(list(info.real)) for _ in range(n)]
        values = [self.value() if self.rng.random() < 0.6 else self.rng.uniform(0, 0.5)
                  for _ in range(n)]
        vr, value = (c_uint * max(n, 1))(*vrs), (c_double * max(n, 1))(*values)
        if n and self.rng.random() < 0.05:
            value = None
        args = (vr, n, value, self.count(n)) if self.v3 else (vr, n, value)
        if self.call(inst, f"{self.p}SetFloat64" if self.v3 else "fmi2SetReal", *args) == OK:
            if info.never_set & set(vrs):
                self.finding("set", f"a Set of {[info.real[v]['name'] for v in vrs]} "
                             f"accepted: {sorted(info.never_set & set(vrs))} cannot be set")

    def op_get_real(self, inst: Instance) -> None:
        n = self.rng.choice((0, 1, 3, 8))
        vrs = [self.vr(list(self.info.real)) for _ in range(n)]
        vr, out = (c_uint * max(n, 1))(*vrs), self.reals(n)
        args = (vr, n, out, self.count(n)) if self.v3 else (vr, n, out)
        if self.call(inst, "fmi3GetFloat64" if self.v3 else "fmi2GetReal", *args) == OK:
            self.finite(out[:n], "GetReal")
            if self.info.time_vr in vrs and inst.snap is not None:
                got = out[vrs.index(self.info.time_vr)]
                if got != inst.snap.time:
                    self.finding("time", f"the time variable read {got}, the time is "
                                 f"{inst.snap.time}")

    def op_other_types(self, inst: Instance) -> None:
        """Get and Set of Booleans, and of the types the FMU has no variables of."""
        get = self.rng.random() < 0.5
        n = self.rng.choice((0, 1, 2))
        if self.v3:
            kind = self.rng.choice(("Boolean", "Boolean", "Int32", "Float32", "String"))
        else:
            kind = self.rng.choice(("Boolean", "Integer", "String"))
        known = list(self.info.boolean) if kind == "Boolean" else []
        vr = (c_uint * max(n, 1))(*[self.vr(known) for _ in range(n)])
        if kind == "String":
            values = (c_char_p * max(n, 1))(*([b"x"] * max(n, 1) if not get else []))
        elif kind == "Float32":
            values = (c_float * max(n, 1))(*[self.value() for _ in range(n)])
        elif kind == "Boolean" and self.v3:
            values = (c_bool * max(n, 1))(*[self.rng.random() < 0.5 for _ in range(n)])
        else:
            values = (c_int * max(n, 1))(*[self.rng.choice((0, 1, 2, -1)) for _ in range(n)])
        name = f"{self.p}{'Get' if get else 'Set'}{kind}"
        self.call(inst, name, vr, n, values, *((self.count(n),) if self.v3 else ()))

    def op_do_step(self, inst: Instance) -> None:
        t = inst.time if self.rng.random() < 0.85 else self.value()
        if self.rng.random() < 0.7:
            h = self.rng.choice((1e-3, 1e-3, 1e-2, 1e-4))
        elif self.rng.random() < 0.7:
            h = self.rng.choice(STEPS)
        else:
            h = self.value()
        if self.v3:
            flags = [c_bool(True) for _ in range(3)]
            last = c_double(math.nan)
            outs = [byref(f) for f in flags] + [byref(last)]
            if self.rng.random() < 0.05:
                outs[self.rng.randrange(4)] = None
            status = self.call(inst, "fmi3DoStep", t, h, self.rng.random() < 0.5, *outs)
            if status == OK:
                if any(f.value for f in flags):
                    self.finding("step", "fmi3DoStep = OK asked for event handling, "
                                 "termination or an early return")
                if last.value != t + h:
                    self.finding("time", f"fmi3DoStep({t!r}, {h!r}) = OK, lastSuccessfulTime "
                                 f"{last.value!r}")
        else:
            status = self.call(inst, "fmi2DoStep", t, h, 1)
        if status == OK:
            if inst.snap is not None and inst.snap.time != t + h:
                self.finding("time", f"DoStep({t!r}, {h!r}) = OK, time {inst.snap.time!r}")
            inst.time = t + h

    def op_me(self, inst: Instance) -> None:
        names = ("SetTime", "SetContinuousStates", "GetContinuousStates",
                 "GetNominalsOfContinuousStates", "GetEventIndicators", "EnterEventMode",
                 "EnterContinuousTimeMode", "CompletedIntegratorStep")
        names += (("GetContinuousStateDerivatives", "UpdateDiscreteStates",
                   "GetNumberOfContinuousStates", "GetNumberOfEventIndicators",
                   "EvaluateDiscreteStates") if self.v3 else
                  ("GetDerivatives", "NewDiscreteStates"))
        name = self.rng.choice(names)
        fn = self.p + name
        size = len(self.info.states)
        nx = self.rng.choice((size, size, size, size - 1, 0))
        x = (c_double * max(size, 1))()
        if name == "SetTime":
            t = inst.time + self.rng.choice((0.0, 1e-3)) if self.rng.random() < 0.7 \
                else self.value()
            if self.call(inst, fn, t) == OK and inst.snap is None:
                inst.time = t
        elif name == "SetContinuousStates":
            for i in range(size):
                x[i] = self.value() if self.rng.random() < 0.2 else self.rng.uniform(-2, 2)
            self.call(inst, fn, x, nx)
        elif name in ("GetDerivatives", "GetContinuousStateDerivatives", "GetContinuousStates",
                      "GetNominalsOfContinuousStates"):
            if self.call(inst, fn, x, nx) == OK:
                self.finite(x[:nx], name)
        elif name == "GetEventIndicators":
            self.call(inst, fn, None if self.rng.random() < 0.5 else x, self.rng.choice((0, 0, 1)))
        elif name == "NewDiscreteStates":
            info = create_string_buffer(64)
            self.call(inst, fn, None if self.rng.random() < 0.05 else info)
        elif name == "UpdateDiscreteStates":
            flags = [c_bool(True) for _ in range(5)]
            when = c_double(math.nan)
            outs = [byref(f) for f in flags] + [byref(when)]
            if self.rng.random() < 0.05:
                outs[self.rng.randrange(6)] = None
            if self.call(inst, fn, *outs) == OK and any(f.value for f in flags):
                self.finding("event", "fmi3UpdateDiscreteStates = OK set a flag of a change "
                             "the FMU cannot have (it has no discrete states)")
        elif name == "CompletedIntegratorStep":
            a, b = (c_bool(), c_bool()) if self.v3 else (c_int(), c_int())
            self.call(inst, fn, 1, byref(a), None if self.rng.random() < 0.05 else byref(b))
        elif name in ("GetNumberOfContinuousStates", "GetNumberOfEventIndicators"):
            got = c_size_t(12345)
            if self.call(inst, fn, None if self.rng.random() < 0.05 else byref(got)) == OK:
                expected = size if name == "GetNumberOfContinuousStates" else 0
                if got.value != expected:
                    self.finding("sizes", f"{fn} = {got.value}, the FMU has {expected}")
        else:
            self.op_simple(inst, name)

    def op_cs(self, inst: Instance) -> None:
        """FMI 2.0's Co-Simulation calls other than DoStep; FMI 3.0's calls of what the FMU
        does not have (step mode, output derivatives, configuration mode, clocks, ...)."""
        if self.v3:
            name = self.rng.choice(("fmi3EnterStepMode", "fmi3GetOutputDerivatives",
                                    "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
                                    "fmi3GetAdjointDerivative", "fmi3GetClock",
                                    "fmi3GetIntervalDecimal",
                                    "fmi3GetNumberOfVariableDependencies",
                                    "fmi3ActivateModelPartition"))
            vr, n = (c_uint * 2)(1, 2), self.rng.choice((0, 1, 2))
            args = {"fmi3GetOutputDerivatives": (vr, n, (c_int * 2)(1, 1), self.reals(2), n),
                    "fmi3GetAdjointDerivative": (vr, n, vr, n, self.reals(2), n, self.reals(2),
                                                 n),
                    "fmi3GetClock": (vr, n, (c_bool * 2)()),
                    "fmi3GetIntervalDecimal": (vr, n, self.reals(2), (c_int * 2)()),
                    "fmi3GetNumberOfVariableDependencies": (1, byref(c_size_t())),
                    "fmi3ActivateModelPartition": (1, 0.0)}.get(name, ())
            self.call(inst, name, *args)
            return
        name = self.rng.choice(("fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus",
                                "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
                                "fmi2GetStringStatus", "fmi2SetRealInputDerivatives",
                                "fmi2GetRealOutputDerivatives"))
        kind = self.rng.choice((0, 1, 2, 3, 9))
        if name == "fmi2CancelStep":
            self.call(inst, name)
        elif name in ("fmi2GetStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus"):
            self.call(inst, name, kind, byref(c_int()))
        elif name == "fmi2GetRealStatus":
            value = c_double(math.nan)
            if self.call(inst, name, kind, byref(value)) == OK:
                self.finite([value.value], name)
                if value.value != inst.time:
                    self.finding("time", f"fmi2GetRealStatus = {value.value}, the time is "
                                 f"{inst.time}")
        elif name == "fmi2GetStringStatus":
            self.call(inst, name, kind, byref(c_char_p()))
        else:
            vr = (c_uint * 1)(self.vr(list(self.info.real)))
            self.call(inst, name, vr, 1, (c_int * 1)(1), (c_double * 1)(self.value()))

    def op_directional(self, inst: Instance) -> None:
        info = self.info
        nu = self.rng.choice((0, 1, 2, len(info.states)))
        nk = self.rng.choice((0, 1, 2, len(info.states) + len(info.inputs)))
        unknowns = [self.vr(list(info.real)) if self.rng.random() < 0.2
                    else self.rng.choice(info.calculated + info.states) for _ in range(nu)]
        knowns = [self.vr(list(info.real)) if self.rng.random() < 0.2
                  else self.rng.choice(info.states + info.inputs) for _ in range(nk)]
        seed = [self.value() if self.rng.random() < 0.1 else 1.0 for _ in range(nk)]
        out = self.reals(nu)
        u, k = (c_uint * max(nu, 1))(*unknowns), (c_uint * max(nk, 1))(*knowns)
        s = (c_double * max(nk, 1))(*seed)
        if self.v3:
            args = (u, nu, k, nk, s, self.count(nk), out, self.count(nu))
        else:
            args = (u, nu, k, nk, s, out)
        if self.call(inst, f"{self.p}GetDirectionalDerivative", *args) == OK:
            self.finite(out[:nu], "GetDirectionalDerivative")

    def op_logging(self, inst: Instance) -> None:
        names = [self.rng.choice((b"logEvents", b"logCalls", b"logStatusError", b"logNothing",
                                  None)) for _ in range(self.rng.choice((0, 1, 2)))]
        self.call(inst, f"{self.p}SetDebugLogging", int(self.rng.random() < 0.3), len(names),
                  (c_char_p * max(len(names), 1))(*names))

    def state_pointer(self) -> int | None:
        """A live state, a freed one (not reused), a foreign one, or NULL."""
        r = self.rng.random()
        if r < 0.6 and self.states:
            return self.rng.choice(self.states)
        stale = [p for p in self.dead_states if p not in self.live_pointers()]
        if r < 0.85 and stale:
            return self.rng.choice(stale)
        if r < 0.95:
            self._foreign_state = create_string_buffer(sizeof(self.info.layout) + 64)
            return addressof(self._foreign_state)
        return None

    def op_fmu_state(self, inst: Instance) -> None:
        word = self.p + ("{}" + self.lib.state_word)
        r = self.rng.random()
        if r < 0.25:  # get (new, or into an existing/stale one)
            target = c_void_p(None if self.rng.random() < 0.7 else self.state_pointer())
            given = target.value
            status = self.call(inst, word.format("Get"), byref(target))
            if status == OK and given is not None and given not in self.states:
                self.finding("dead state", "GetFMUState wrote into a state that is not live")
            if status == OK and given is None:
                self.states.append(target.value)
                if target.value in self.dead_states:
                    self.dead_states.remove(target.value)
        elif r < 0.45:
            ptr = self.state_pointer()
            status = self.call(inst, word.format("Set"), ptr)
            if status == OK:
                if ptr not in self.states:
                    self.finding("dead state", "SetFMUState accepted a state that is not live")
                else:
                    data = self.serialize_raw(inst, ptr)
                    if data is not None and inst.snap is not None:
                        if bytes(inst.snap) != data:
                            self.finding("set state", "the instance is not the state it "
                                         "was set to")
        elif r < 0.6:
            ptr = self.state_pointer()
            holder = c_void_p(ptr)
            status = self.call(inst, word.format("Free"), byref(holder))
            if status == OK and ptr is not None:
                if ptr not in self.states:
                    self.finding("dead state", "FreeFMUState freed a state that is not live")
                else:
                    self.states.remove(ptr)
                    self.dead_states.append(ptr)
        elif r < 0.75:
            ptr = self.state_pointer()
            size = c_size_t()
            if self.call(inst, word.format("Serialized") + "Size", ptr, byref(size)) == OK:
                if size.value != sizeof(self.info.layout):
                    self.finding("serialize", f"size {size.value}")
            n = sizeof(self.info.layout)
            if self.rng.random() < 0.1:
                n = self.rng.randrange(n)
            buffer = create_string_buffer(max(n, 1))
            if self.call(inst, word.format("Serialize"), ptr, buffer, n) == OK:
                self.blobs.append(buffer.raw[:sizeof(self.info.layout)])
        else:
            self.op_deserialize(inst)

    def serialize_raw(self, inst: Instance, ptr: int) -> bytes | None:
        data = self.lib.serialize(inst.ptr, ptr, sizeof(self.info.layout))
        if data is None:
            self.finding("serialize", "a live state could not be serialized")
        return data

    def corrupt(self, data: bytes) -> bytes:
        r = self.rng.random()
        if r < 0.3:
            return data
        if r < 0.75:
            s = self.info.layout.from_buffer_copy(data)
            field = self.rng.choice((*INT_FIELDS, *self.info.double_fields))
            if field in INT_FIELDS:
                value = self.rng.choice(NASTY_INTS)
                value = value & 0xFFFFFFFF if field == "magic" else value
                set_field(s, field, value)
            else:
                set_field(s, field, self.value())
            return bytes(s)
        if r < 0.93:
            b = bytearray(data)
            for _ in range(self.rng.randrange(1, 4)):
                b[self.rng.randrange(len(b))] ^= 1 << self.rng.randrange(8)
            return bytes(b)
        return data[:self.rng.randrange(len(data))] if self.rng.random() < 0.5 else data + b"\0"

    def op_deserialize(self, inst: Instance) -> None:
        layout = self.info.layout
        if self.blobs and self.rng.random() < 0.8:
            data = self.rng.choice(self.blobs)
        elif inst.snap is not None:
            data = bytes(inst.snap)
        else:  # an FMU without FMU states: the layout's bytes
            data = bytes(layout())
        data = self.corrupt(data)
        into = c_void_p(None if self.rng.random() < 0.8 else self.state_pointer())
        given = into.value
        name = f"{self.p}{'Deserialize' if self.v3 else 'DeSerialize'}{self.lib.state_word}"
        status = self.call(inst, name, data, len(data), byref(into))
        valid = self.info.fmu_state and len(data) == sizeof(layout) and self.info.invalid(
            layout.from_buffer_copy(data), inst.type) is None
        if status == OK:
            if not valid:
                reason = (self.info.invalid(layout.from_buffer_copy(data), inst.type)
                          if len(data) == sizeof(layout) else f"{len(data)} bytes")
                self.finding("invalid state accepted", f"{name}: {reason}")
            if given is not None and given not in self.states:
                self.finding("dead state", f"{name} wrote into a state that is not live")
            if given is None:
                self.states.append(into.value)
                if into.value in self.dead_states:
                    self.dead_states.remove(into.value)
            back = self.serialize_raw(inst, into.value)
            if back is not None and back != data:
                self.finding("deserialize", "the state is not the bytes it was made from")
        elif valid and (given is None or given in self.states):
            self.finding("valid state refused", f"{name}: {self.lib.last_message}")

    def finite(self, values, name: str) -> None:
        if not all(math.isfinite(v) for v in values):
            self.finding("non-finite value", f"{name} = OK returned {list(values)}")

    # ------------------------------------------------------------- the loop

    def run(self) -> None:
        ops = [
            (3, lambda i: self.op_simple(i, "EnterInitializationMode")),
            (3, lambda i: self.op_simple(i, "ExitInitializationMode")),
            (3, self.op_setup), (1, lambda i: self.op_simple(i, "Terminate")),
            (2, lambda i: self.op_simple(i, "Reset")), (8, self.op_set_real),
            (5, self.op_get_real), (2, self.op_other_types), (10, self.op_do_step),
            (6, self.op_me), (3, self.op_cs), (3, self.op_directional), (1, self.op_logging),
            (9, self.op_fmu_state),
        ]
        weights = [w for w, _ in ops]
        own = {ME: self.op_me, CS: self.op_do_step}  # mostly the instance's own interface
        try:
            while self.calls < self.budget:
                r = self.rng.random()
                if not self.instances or r < 0.04:
                    self.op_instantiate()
                elif r < 0.06:
                    self.op_free_instance()
                elif r < 0.08:
                    self.op_dead_call()
                else:
                    inst = self.live()
                    walk = self.rng.random() < 0.6
                    if walk and inst.state == ERR:  # out of the error state, as a master would
                        if self.states and self.rng.random() < 0.3:
                            self.call(inst, f"{self.p}Set{self.lib.state_word}",
                                      self.rng.choice(self.states))
                        else:
                            self.op_simple(inst, "Reset")
                    elif walk and inst.state == INSTANTIATED:  # towards initialized
                        if self.v3 and self.rng.random() < 0.5:
                            self.op_setup(inst)
                        else:
                            self.op_simple(inst, "EnterInitializationMode")
                    elif walk and inst.state == INIT:
                        self.op_simple(inst, "ExitInitializationMode")
                    elif walk and inst.state == EVENT and self.rng.random() < 0.5:
                        self.op_simple(inst, "EnterContinuousTimeMode")
                    elif self.rng.random() < 0.3:
                        own[inst.type](inst)
                    else:
                        self.rng.choices(ops, weights)[0][1](inst)
        finally:  # also after a fuzzer error (the next sequence needs the one instance)
            self.cleanup()

    def cleanup(self) -> None:
        """Frees the sequence's instances, and its states with a fresh instance."""
        for inst in list(self.instances):
            self.free(inst)
        # States outlive their instance: free the sequence's own with a fresh instance.
        if self.states:
            ptr = self.lib.instantiate(CS, b"cleanup", self.info.token.encode())
            for s in self.states:
                if self.lib.free_state(ptr, c_void_p(s)) != OK:
                    self.finding("dead state", "a live state could not be freed")
            self.lib.free_instance(ptr)


def describe_difference(a: Structure, b: Structure, double_fields: tuple[str, ...]) -> str:
    changed = [f for f in (*INT_FIELDS, *double_fields) if f != "state" and
               struct.pack("d" if f in double_fields else "i", get_field(a, f))
               != struct.pack("d" if f in double_fields else "i", get_field(b, f))]
    return ", ".join(f"{f}: {get_field(a, f)!r} -> {get_field(b, f)!r}" for f in changed)


def sequence_rng(seed: int, index: int) -> random.Random:
    return random.Random(f"fmu-fuzz:{seed}:{index}")


def worker(args: argparse.Namespace) -> int:
    """Runs sequences start..end-1 and reports each on stdout (B, F, E lines)."""
    folder = Path(args.unzipped)
    info = ModelInfo(folder)
    lib = (Library3 if info.fmi == 3 else Library)(binary(folder, info))
    # The layout the corruptions assume must be the FMU's: its size, magic, and each
    # variable's field, found on the FMU.
    problem = info.locate(lib) if info.fmu_state else None
    if problem:
        print(f"X the FMU's state is not laid out as the fuzzer reads it: {problem}", flush=True)
        return 2
    out = sys.stdout
    for index in range(args.start, args.end):
        out.write(f"B {index}\n")
        out.flush()
        seq = Sequence(lib, info, sequence_rng(args.seed, index), args.calls, trace=args.trace)
        try:
            seq.run()
        except Exception:  # noqa: BLE001 - a fuzzer bug is reported, not hidden
            seq.findings.append({"kind": "fuzzer error", "op": seq.op,
                                 "detail": traceback.format_exc(limit=3)})
        for f in seq.findings:
            f["sequence"] = index
            out.write("F " + json.dumps(f) + "\n")
        out.write(f"E {index} {seq.calls} {seq.ok}\n")
        out.flush()
    out.write("DONE\n")
    out.flush()
    return 0


def binary(folder: Path, info: ModelInfo) -> Path:
    """The extracted FMU's shared library for this machine."""
    platform = "x86_64-linux" if info.fmi == 3 else "linux64"
    return folder / "binaries" / platform / f"{info.identifier}.so"


# ---------------------------------------------------------------------- the driver

def sanitizer_env() -> dict[str, str]:
    """Environment for a Python process that loads the ASan+UBSan library."""
    gcc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("gcc")
    if gcc is None:
        raise SystemExit("--asan needs gcc (to find libasan.so)")
    libasan = subprocess.run([gcc, "-print-file-name=libasan.so"], capture_output=True,
                             text=True).stdout.strip()
    if not os.path.isabs(libasan):
        raise SystemExit(f"--asan: {gcc} has no libasan.so")
    env = dict(os.environ)
    env["LD_PRELOAD"] = libasan
    env["ASAN_OPTIONS"] = "detect_leaks=0:abort_on_error=0:exitcode=86"
    env["UBSAN_OPTIONS"] = "halt_on_error=1:print_stacktrace=1:exitcode=87"
    return env


def source_files(folder: Path, info: ModelInfo) -> list[str]:
    """The C files of the extracted FMU's sources/ (modelDescription.xml's SourceFiles in
    FMI 2.0, sources/buildDescription.xml in FMI 3.0)."""
    if info.fmi == 3:
        root = ET.parse(folder / "sources" / "buildDescription.xml").getroot()
        return [f.get("name") for f in root.iter("SourceFile")]
    root = ET.parse(folder / "modelDescription.xml").getroot()
    return [f.get("name") for f in root.find(TYPE_NAMES[info.types[-1]]).iter("File")]


def prepare(fmu: Path | None, preset: str, fmi: int, asan: bool, folder: Path) -> Path:
    """The FMU extracted into `folder` (the plant of the arm `preset`, FMI `fmi`, built
    first unless given; with `asan`, its binary compiled again from its sources with the
    sanitizers)."""
    if fmu is None:
        # The build needs CasADi; the worker does not.
        from selfmotion.fmu.build import build_fmu, default_path
        from selfmotion.robot.presets import preset as arm

        params = arm(preset)
        fmu = build_fmu(folder / default_path(params, fmi).name, params, sanitize=asan, fmi=fmi)
        asan = False  # built so
    unzipped = folder / "unzipped"
    if fmu.is_dir():
        shutil.copytree(fmu, unzipped)
    else:
        with zipfile.ZipFile(fmu) as z:
            z.extractall(unzipped)
    if asan:
        from selfmotion.fmu.build import compile_binary

        info = ModelInfo(unzipped)
        compile_binary(unzipped / "sources", source_files(unzipped, info),
                       binary(unzipped, info), sanitize=True)
    return unzipped


def drive(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="fmu-fuzz-"))
    try:
        unzipped = prepare(Path(args.fmu) if args.fmu else None, args.preset, args.fmi,
                           args.asan, tmp)
        info = ModelInfo(unzipped)
        env = sanitizer_env() if args.asan else dict(os.environ)
        built = time.perf_counter()
        if args.replay is not None:
            cmd = worker_command(args, unzipped, args.replay, args.replay + 1, trace=True)
            return subprocess.run(cmd, env=env).returncode
        counts = Counter()
        findings: list[dict] = []
        calls = sequences = ok_calls = 0
        next_index, end = 0, args.sequences
        while next_index < end:
            chunk_end = end
            log = tmp / "stderr.txt"
            with open(log, "w") as err:
                proc = subprocess.Popen(worker_command(args, unzipped, next_index, chunk_end),
                                        stdout=subprocess.PIPE, stderr=err, env=env, bufsize=0)
                current, hung = None, False
                lines = Lines(proc.stdout.fileno())
                while True:
                    line = lines.next(args.timeout)
                    if line is None:  # no progress: a hang in the current sequence
                        proc.kill()
                        proc.wait()
                        hung = True
                        findings.append({"kind": "hang", "sequence": current,
                                         "detail": f"no progress for {args.timeout} s"})
                        break
                    if line == "":  # the worker died
                        proc.wait()
                        break
                    tag, _, rest = line.partition(" ")
                    if tag == "B":
                        current = int(rest)
                    elif tag == "F":
                        findings.append(json.loads(rest))
                    elif tag == "E":
                        index, n, n_ok = map(int, rest.split())
                        sequences += 1
                        calls += n
                        ok_calls += n_ok
                        current = None
                        next_index = index + 1
                    elif tag == "X":
                        raise SystemExit(rest)
                    elif tag == "DONE":
                        proc.wait()
                        break
            if proc.returncode not in (0, None) and current is not None and not hung:
                report = log.read_text(errors="replace")
                findings.append({"kind": f"crash (exit {proc.returncode})", "sequence": current,
                                 "detail": sanitizer_summary(report)})
            if current is not None:  # the sequence that crashed or hung counts as run
                sequences += 1
                next_index = current + 1
            elif proc.returncode not in (0, None):
                raise SystemExit(f"the worker failed outside a sequence:\n"
                                 f"{log.read_text(errors='replace')[-3000:]}")
        elapsed = time.perf_counter() - started
        for f in findings:
            counts[f["kind"]] += 1
        mode = "ASan+UBSan" if args.asan else "release"
        build = built - started
        print(f"fuzzed {mode} FMI {info.fmi}.0 FMU {info.identifier} ({describe(info)}): seed "
              f"{args.seed}, {sequences} sequences, {calls} calls ({ok_calls} OK), "
              f"{len(findings)} findings; {elapsed:.1f} s ({build:.1f} s build, "
              f"{(elapsed - build) / max(sequences, 1) * 1e3:.2f} ms a sequence)")
        for kind, n in counts.most_common():
            print(f"  {kind}: {n}")
        shown: dict[str, list[dict]] = {}
        for f in findings:  # the first two of each kind
            if len(shown.setdefault(f["kind"], [])) < 2:
                shown[f["kind"]].append(f)
        for f in [f for group in shown.values() for f in group]:
            print(f"  - [{f['kind']}] sequence {f.get('sequence')} ({f.get('op')}): "
                  f"{f['detail'].strip()[:400]}")
            fmu = f"--fmu {args.fmu}" if args.fmu else f"--preset {args.preset} --fmi {args.fmi}"
            print(f"    replay: python benchmarks/fmu_fuzz.py {fmu} --seed {args.seed} --calls "
                  f"{args.calls}{' --asan' if args.asan else ''} --replay {f.get('sequence')}")
        return 1 if findings else 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class Lines:
    """Lines from a pipe with a timeout (select on the descriptor, no hidden buffer)."""

    def __init__(self, fd: int) -> None:
        self.fd, self.buffer = fd, b""

    def next(self, timeout: float) -> str | None:
        """The next line; "" at end of file; None if none came within `timeout` s."""
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buffer:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.fd], [], [], max(left, 0.0))
            if not ready:
                return None
            chunk = os.read(self.fd, 1 << 16)
            if not chunk:
                return ""
            self.buffer += chunk
        line, _, self.buffer = self.buffer.partition(b"\n")
        return line.decode(errors="replace")


def describe(info: ModelInfo) -> str:
    """The FMU's interface types and what it does not have, in a few words."""
    said = [" and ".join(TYPE_NAMES[t] for t in info.types)]
    said += [] if info.fmu_state else ["no FMU states"]
    said += [] if info.directional else ["no directional derivatives"]
    said += ["one instance per process"] if info.once_per_process else []
    return "; ".join(said)


def sanitizer_summary(report: str) -> str:
    lines = report.splitlines()
    keep = [s for s in lines if "ERROR: AddressSanitizer" in s or "runtime error" in s
            or "SUMMARY" in s or s.strip().startswith("#")]
    return "\n".join(keep[:25]) or report[-2000:]


def worker_command(args: argparse.Namespace, unzipped: Path, start: int, end: int,
                   trace: bool = False) -> list[str]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--unzipped",
           str(unzipped), "--seed", str(args.seed), "--calls", str(args.calls), "--start",
           str(start), "--end", str(end)]
    return cmd + (["--trace"] if trace else [])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sequences", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--calls", type=int, default=60, help="calls per sequence")
    parser.add_argument("--asan", action="store_true",
                        help="compile the FMU's binary with ASan+UBSan and preload libasan")
    parser.add_argument("--fmu", help="an FMU of this package (a plant or a controller, FMI "
                        "2.0 or 3.0), or its extracted folder (default: build the plant)")
    parser.add_argument("--preset", default="puma560",
                        help="the arm whose plant FMU is built when --fmu is not given "
                        "(default: puma560)")
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                        help="the FMI version of the plant built when --fmu is not given")
    parser.add_argument("--timeout", type=float, default=20.0,
                        help="s without progress before a sequence counts as a hang")
    parser.add_argument("--replay", type=int, help="run one sequence, printing every call")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--unzipped", help=argparse.SUPPRESS)
    parser.add_argument("--start", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--end", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--trace", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    return worker(args) if args.worker else drive(args)


if __name__ == "__main__":
    sys.exit(main())
