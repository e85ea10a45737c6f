"""A stateful fuzzer of the plant FMU's FMI 2.0 layer (docs/fmu.md, "The fuzzer").

    python benchmarks/fmu_fuzz.py [--sequences N] [--seed S] [--asan] [--fmu PATH]
                                  [--preset NAME] [--calls K] [--timeout T] [--replay I]

Each sequence (seeded by S and its number, so any one can be replayed alone) makes up to K
random FMI calls through ctypes on the FMU's shared library: instantiate Model Exchange and
Co-Simulation instances (and refused instantiations), set up, enter and exit initialization,
Set/Get Real, Boolean, Integer and String with valid and invalid value references and values
(NaN, ±inf, huge, subnormal), fmi2DoStep with any step (0, negative, 1e16, 1.7e308, NaN, ...),
the Model Exchange and the Co-Simulation calls on either type, directional derivatives,
logging, FMU states got, set, freed, serialized and deserialized (the bytes corrupted field by
field or bit by bit), reset, terminate, and calls with freed instances and freed states.

After every call it checks: the status is fmi2OK or fmi2Error (a valid fmi2Status at all);
a call the FMI 2.0 state tables forbid in the instance's state, or one of the other
interface type, is refused; a refused call is logged and changes nothing but the machine
state (now "error"); after fmi2OK the values read are finite and the instance's whole state
(read through its serialized FMU state) is valid: time finite, every value within its
min/max, the machine state one its type can be in; a deserialized state is accepted exactly
when it is valid for the instance; calls with a freed instance return fmi2Error and log
nothing. The sequences run in a worker process so that a crash (or a sanitizer report)
is a finding, not the end of the run, and a sequence that makes no progress for T seconds
is a hang. `--asan` builds the FMU with AddressSanitizer and UndefinedBehaviorSanitizer
(`build_fmu(sanitize=True)`) and preloads libasan into the worker. The FMU is any arm's
(`--preset`): its sizes, value references and state layout are read from its
modelDescription.xml.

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
    c_char_p,
    c_double,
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
from selfmotion.robot.parameters import RUNTIME_PARAMETERS

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
ME, CS = 0, 1
TYPE_NAMES = {ME: "ModelExchange", CS: "CoSimulation"}

# Machine states (the bits of ModelState in fmu/c/core.c).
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
    # allowed in (StepInProgress, never entered here, left out). The oracle: a call outside
    # these must return fmi2Error.
    "fmi2SetDebugLogging": (BOTH, ANY),
    "fmi2SetupExperiment": (BOTH, INSTANTIATED),
    "fmi2EnterInitializationMode": (BOTH, INSTANTIATED),
    "fmi2ExitInitializationMode": (BOTH, INIT),
    "fmi2Terminate": (BOTH, EVENT | CONT | STEP_COMPLETE | STEP_FAILED),
    "fmi2Reset": (BOTH, ANY),
    "fmi2GetReal": (BOTH, INITIALIZED),
    "fmi2GetInteger": (BOTH, INITIALIZED),
    "fmi2GetBoolean": (BOTH, INITIALIZED),
    "fmi2GetString": (BOTH, INITIALIZED),
    "fmi2SetReal": (BOTH, INSTANTIATED | INIT | EVENT | CONT | STEP_COMPLETE),
    "fmi2SetInteger": (BOTH, INSTANTIATED | INIT | EVENT | STEP_COMPLETE),
    "fmi2SetBoolean": (BOTH, INSTANTIATED | INIT | EVENT | STEP_COMPLETE),
    "fmi2SetString": (BOTH, INSTANTIATED | INIT | EVENT | STEP_COMPLETE),
    "fmi2GetFMUstate": (BOTH, ANY),
    "fmi2SetFMUstate": (BOTH, ANY),
    "fmi2FreeFMUstate": (BOTH, ANY),
    "fmi2SerializedFMUstateSize": (BOTH, ANY),
    "fmi2SerializeFMUstate": (BOTH, ANY),
    "fmi2DeSerializeFMUstate": (BOTH, ANY),
    "fmi2GetDirectionalDerivative": (BOTH, INITIALIZED),
    "fmi2EnterEventMode": ((ME,), EVENT | CONT),
    "fmi2NewDiscreteStates": ((ME,), EVENT),
    "fmi2EnterContinuousTimeMode": ((ME,), EVENT),
    "fmi2CompletedIntegratorStep": ((ME,), CONT),
    "fmi2SetTime": ((ME,), EVENT | CONT),
    "fmi2SetContinuousStates": ((ME,), CONT),
    "fmi2GetEventIndicators": ((ME,), INIT | EVENT | CONT | TERMINATED | ERR),
    "fmi2GetContinuousStates": ((ME,), INIT | EVENT | CONT | TERMINATED | ERR),
    "fmi2GetDerivatives": ((ME,), EVENT | CONT | TERMINATED | ERR),
    "fmi2GetNominalsOfContinuousStates": ((ME,), INSTANTIATED | EVENT | CONT | TERMINATED | ERR),
    "fmi2SetRealInputDerivatives": ((CS,), INSTANTIATED | INIT | STEP_COMPLETE),
    "fmi2GetRealOutputDerivatives": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED | ERR),
    "fmi2DoStep": ((CS,), STEP_COMPLETE),
    "fmi2CancelStep": ((CS,), 0),
    "fmi2GetStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "fmi2GetRealStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "fmi2GetIntegerStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "fmi2GetBooleanStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
    "fmi2GetStringStatus": ((CS,), STEP_COMPLETE | STEP_FAILED | TERMINATED),
}

D = c_double
PD, PU, PI, PV = POINTER(c_double), POINTER(c_uint), POINTER(c_int), POINTER(c_void_p)
ARGTYPES: dict[str, list] = {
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
    "fmi2SerializedFMUstateSize": [c_void_p, POINTER(c_size_t)],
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


INT_FIELDS = ("magic", "state", "type", "stopTimeDefined")

NASTY = (0.0, -0.0, 1.0, -1.0, 0.2, 1e-3, 1e-9, 1e-12, 1e-20, 5e-324, 1e16, 1e300, 1.7e308,
         -1.7e308, math.nan, math.inf, -math.inf)
NASTY_INTS = (-1, 0, 1, 2, 3, 4, 5, 7, 8, 16, 17, 32, 64, 128, 255, 256, 2**31 - 1, -2**31)
STEPS = (0.0, -1e-3, 1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e16, 1.7e308, math.nan, math.inf,
         5e-324, 1e-9)


# ---------------------------------------------------------------------- the FMU's model

class ModelInfo:
    """What modelDescription.xml says: GUID, value references, kinds, min/max, start values,
    and so the layout of the FMU's state: x = the states in the order of their derivatives,
    u = the inputs, p = the Real parameters but internal_step, then the Booleans (the order
    of `RUNTIME_PARAMETERS`; the worker checks it against the FMU's start values)."""

    def __init__(self, folder: Path) -> None:
        root = ET.parse(folder / "modelDescription.xml").getroot()
        self.guid = root.get("guid")
        self.identifier = root.find("CoSimulation").get("modelIdentifier")
        self.real: dict[int, dict] = {}
        self.boolean: dict[int, dict] = {}
        variables = list(root.find("ModelVariables"))
        derivative_of: list[int] = []  # 1-based ModelVariables indices of the states
        for sv in variables:
            vr = int(sv.get("valueReference"))
            real, boolean = sv.find("Real"), sv.find("Boolean")
            if real is not None:
                self.real[vr] = {
                    "name": sv.get("name"), "causality": sv.get("causality"),
                    "min": float(real.get("min", "-inf")), "max": float(real.get("max", "inf")),
                    "start": float(real.get("start", "nan")),
                    "derivative": real.get("derivative") is not None}
                if real.get("derivative") is not None:
                    derivative_of.append(int(real.get("derivative")))
            elif boolean is not None:
                self.boolean[vr] = {"name": sv.get("name"),
                                    "start": float(boolean.get("start") == "true")}
        self.n_real, self.n_boolean = len(self.real), len(self.boolean)
        self.states = [int(variables[i - 1].get("valueReference")) for i in derivative_of]
        # A state starts from its start parameter (fmu/contract.py `starts`).
        by_name = {v["name"]: v for v in self.real.values()}
        n = len(self.states) // 2
        for vr, start in zip(self.states, contract.starts(n), strict=True):
            self.real[vr]["start"] = by_name[start]["start"]
        self.inputs = [vr for vr, v in self.real.items() if v["causality"] == "input"]
        self.params = [vr for vr, v in self.real.items()
                       if v["causality"] == "parameter" and v["name"] != INTERNAL_STEP]
        self.internal_step = next(vr for vr, v in self.real.items()
                                  if v["name"] == INTERNAL_STEP)
        self.calculated = [vr for vr, v in self.real.items()
                           if v["derivative"] or v["causality"] == "output"
                           and vr not in self.states]
        sizes = {"x": len(self.states), "u": len(self.inputs),
                 "p": len(self.params) + self.n_boolean}
        self.layout = snapshot_type(*sizes.values())
        # Where each settable Real and each Boolean is in the snapshot.
        # p: the arm's runtime parameters in their order (Booleans among them), then the
        # states' start parameters (fmu/variables.py).
        index = {p.name: i for i, p in enumerate(RUNTIME_PARAMETERS)}
        index.update({name: len(RUNTIME_PARAMETERS) + k for k, name in enumerate(
            contract.starts(n))})
        self.fields = {**{f"x[{i}]": vr for i, vr in enumerate(self.states)},
                       **{f"u[{i}]": vr for i, vr in enumerate(self.inputs)},
                       **{f"p[{index[self.real[vr]['name']]}]": vr for vr in self.params},
                       "internalStep": self.internal_step}
        self.boolean_fields = {f"p[{index[self.boolean[vr]['name']]}]": vr
                               for vr in self.boolean}
        self.double_fields = ("time", "stopTime", "internalStep",
                              *(f"{a}[{i}]" for a, n in sizes.items() for i in range(n)))

    def layout_problem(self, s: Structure) -> str | None:
        """Why the fresh instance's state `s` does not have the start values where this
        layout puts them (None if it does)."""
        for field, vr in self.fields.items():
            if get_field(s, field) != self.real[vr]["start"]:
                return f"{field} = {get_field(s, field)!r}, {self.real[vr]['name']} starts at " \
                       f"{self.real[vr]['start']!r}"
        for field, vr in self.boolean_fields.items():
            if get_field(s, field) != self.boolean[vr]["start"]:
                return f"{field} = {get_field(s, field)!r}, {self.boolean[vr]['name']} " \
                       f"starts at {self.boolean[vr]['start']!r}"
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
        if not (math.isfinite(s.time) and math.isfinite(s.stopTime)):
            return f"time = {s.time}, stopTime = {s.stopTime}"
        if (fmu_type == CS and s.stopTimeDefined
                and s.time > s.stopTime + 1e-9 * max(1.0, abs(s.stopTime))):
            return f"time = {s.time} > stopTime = {s.stopTime}"
        for field, vr in self.fields.items():
            value = get_field(s, field)
            v = self.real[vr]
            if not (math.isfinite(value) and v["min"] <= value <= v["max"]):
                return f"{field} ({v['name']}) = {value}"
        for field, vr in self.boolean_fields.items():
            if get_field(s, field) not in (0.0, 1.0):
                return f"{field} ({self.boolean[vr]['name']}) = {get_field(s, field)}"
        return None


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
    """The FMU's shared library with typed functions and the callbacks (libc's
    calloc/free, a logger that keeps a count and the last message)."""

    # The logger is variadic; the FMU's messages come as ("%s", text) or ("%s: %s", function,
    # text), and the first variadic arguments arrive where further fixed ones would
    # (x86-64 and AArch64 Linux). Other formats are kept as they are.
    LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p, c_void_p,
                       c_void_p)

    def __init__(self, path: Path) -> None:
        self.dll = CDLL(str(path))
        self.f = {}
        for name, argtypes in ARGTYPES.items():
            fn = self.dll[name]
            fn.argtypes, fn.restype = [c_void_p, *argtypes], c_int
            self.f[name] = fn
        self.instantiate = self.dll["fmi2Instantiate"]
        self.instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
        self.instantiate.restype = c_void_p
        self.free_instance = self.dll["fmi2FreeInstance"]
        self.free_instance.argtypes, self.free_instance.restype = [c_void_p], None
        self.errors_logged = 0
        self.messages_logged = 0
        self.last_message = ""

        def logger(env, name, status, category, message, a1, a2):  # noqa: ANN001
            self.messages_logged += 1
            if status == ERROR:
                self.errors_logged += 1
            if message == b"%s" and a1:
                text = string_at(a1)
            elif message == b"%s: %s" and a1 and a2:
                text = string_at(a1) + b": " + string_at(a2)
            else:
                text = message or b""
            self.last_message = text.decode(errors="replace")

        self._logger = self.LOGGER(logger)  # kept alive for the process: the FMU holds it
        libc = CDLL(None)
        self.callbacks = (c_void_p * 5)(cast(self._logger, c_void_p).value,
                                        cast(libc.calloc, c_void_p).value,
                                        cast(libc.free, c_void_p).value, None, None)


class Instance:
    def __init__(self, ptr: int, fmu_type: int) -> None:
        self.ptr = ptr
        self.type = fmu_type
        self.oracle = c_void_p()  # the FMU state the oracle reads the instance through
        self.snap: Structure | None = None


class Sequence:
    """One random call sequence and its checks."""

    def __init__(self, lib: Library, info: ModelInfo, rng: random.Random, calls: int,
                 trace: bool = False) -> None:
        self.lib, self.info, self.rng, self.budget, self.trace = lib, info, rng, calls, trace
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
        f, size = self.lib.f, sizeof(self.info.layout)
        if f["fmi2GetFMUstate"](inst.ptr, byref(inst.oracle)) != OK:
            self.finding("oracle", "fmi2GetFMUstate refused on a live instance")
            return None
        buffer = create_string_buffer(size)
        if f["fmi2SerializeFMUstate"](inst.ptr, inst.oracle, buffer, size) != OK:
            self.finding("oracle", "fmi2SerializeFMUstate refused on a live instance")
            return None
        return self.info.layout.from_buffer_copy(buffer.raw)

    def call(self, inst: Instance | None, name: str, *args, ptr: int | None = None) -> int:
        """Calls `name` on `inst` and checks what every call must satisfy."""
        self.calls += 1
        self.op = name
        target = inst.ptr if inst else ptr
        if inst is not None and inst.snap is None:
            inst.snap = self.read(inst)
            if inst.snap is None:
                return ERROR
        before = inst.snap if inst else None
        errors = self.lib.errors_logged
        messages = self.lib.messages_logged
        status = self.lib.f[name](target, *args)
        self.ok += status == OK
        if self.trace:
            where = f"{TYPE_NAMES[inst.type]} {inst.ptr:#x}" if inst else f"{target}"
            said = self.lib.last_message[:120] if self.lib.messages_logged != messages else ""
            print(f"  {name}({where}, ...) = {status}  {said}", flush=True)
        if status not in range(6):
            self.finding("status", f"{name} returned {status}, not an fmi2Status")
        elif status not in (OK, ERROR):
            self.finding("status", f"{name} returned {status} (only fmi2OK or fmi2Error)")
        if inst is None:  # a freed or foreign pointer
            if status != ERROR:
                self.finding("dead instance", f"{name} on a pointer that is no live instance "
                             f"returned {status}")
            if self.lib.messages_logged != messages:
                self.finding("dead instance", f"{name} on a dead instance logged")
            return status
        types, states = ALLOWED[name]
        if status == OK and (inst.type not in types or not before.state & states):
            self.finding("state machine", f"{name} accepted on a {TYPE_NAMES[inst.type]} "
                         f"instance in {STATE_NAMES.get(before.state, before.state)}")
        after = self.read(inst)
        if after is None:
            return status
        reason = self.info.invalid(after, inst.type)
        if reason:
            self.finding("invalid instance state", f"after {name} = {status}: {reason}")
        if status == ERROR:
            if self.lib.errors_logged == errors:
                self.finding("unlogged error", f"{name} returned fmi2Error and logged nothing")
            if after.state != ERR:
                self.finding("error state", f"{name} returned fmi2Error, state is "
                             f"{STATE_NAMES.get(after.state, after.state)}")
            moved = self.info.layout.from_buffer_copy(bytes(after))
            moved.state = before.state
            if bytes(moved) != bytes(before):
                self.finding("refused call changed the instance", f"{name}: "
                             f"{describe_difference(before, after, self.info.double_fields)}")
        inst.snap = after
        return status

    # ------------------------------------------------------------- choices

    def value(self) -> float:
        r = self.rng.random()
        if r < 0.3:
            return self.rng.choice(NASTY)
        if r < 0.9:
            return self.rng.uniform(-3.0, 3.0)
        return math.copysign(10.0 ** self.rng.uniform(-320, 308), self.rng.random() - 0.5)

    def vr(self, count: int) -> int:
        r = self.rng.random()
        if r < 0.85:
            return self.rng.randrange(count) if count else 0
        return self.rng.choice((count, count + 1, 999, 2**31, 2**32 - 1))

    def live(self) -> Instance | None:
        return self.rng.choice(self.instances) if self.instances else None

    # ------------------------------------------------------------- operations

    def op_instantiate(self) -> None:
        fmu_type = self.rng.choice(BOTH)
        guid, name = self.info.guid.encode(), b"fuzz"
        bad = self.rng.random() < 0.15
        if bad:
            which = self.rng.randrange(4)
            guid = b"{wrong}" if which == 0 else None if which == 1 else guid
            name = b"" if which == 2 else name
            fmu_type = 7 if which == 3 else fmu_type
        self.calls += 1
        self.op = "fmi2Instantiate"
        ptr = self.lib.instantiate(name, fmu_type, guid, b"", self.lib.callbacks, 0,
                                   int(self.rng.random() < 0.1))
        if bad:
            if ptr:
                self.finding("instantiate", "a bad fmi2Instantiate returned an instance")
                self.lib.free_instance(ptr)
            return
        if not ptr:
            self.finding("instantiate", "fmi2Instantiate returned NULL")
            return
        inst = Instance(ptr, fmu_type)
        self.instances.append(inst)
        if ptr in self.dead_instances:
            self.dead_instances.remove(ptr)
        inst.snap = self.read(inst)

    def free(self, inst: Instance) -> None:
        """Frees the oracle's state, then the instance."""
        self.lib.f["fmi2FreeFMUstate"](inst.ptr, byref(inst.oracle))
        self.calls += 1
        self.op = "fmi2FreeInstance"
        self.lib.free_instance(inst.ptr)
        self.instances.remove(inst)
        self.dead_instances.append(inst.ptr)

    def op_free_instance(self) -> None:
        if self.instances and self.rng.random() < 0.7:
            self.free(self.live())
        elif self.dead_instances:  # a second fmi2FreeInstance
            ptr = self.rng.choice(self.dead_instances)
            if ptr not in self.live_pointers():
                self.calls += 1
                self.op = "fmi2FreeInstance (freed)"
                messages = self.lib.messages_logged
                self.lib.free_instance(ptr)
                if self.lib.messages_logged != messages:
                    self.finding("dead instance", "a second fmi2FreeInstance logged")

    def op_dead_call(self) -> None:
        """Any call with a freed instance, or with a pointer that was never an instance."""
        candidates = [p for p in self.dead_instances if p not in self.live_pointers()]
        if candidates and self.rng.random() < 0.8:
            ptr = self.rng.choice(candidates)
        else:
            self._foreign = create_string_buffer(4096)  # readable, but not an instance
            ptr = addressof(self._foreign)
        name = self.rng.choice(("fmi2Reset", "fmi2Terminate", "fmi2EnterInitializationMode",
                                "fmi2CancelStep", "fmi2EnterEventMode"))
        self.call(None, name, ptr=ptr)

    def op_setup(self, inst: Instance) -> None:
        start = self.value() if self.rng.random() < 0.3 else 0.0
        defined = self.rng.random() < 0.5
        stop = self.value() if self.rng.random() < 0.4 else start + self.rng.choice((1e-3, 1.0))
        self.call(inst, "fmi2SetupExperiment", 0, 0.0, start, int(defined), stop)

    def op_simple(self, inst: Instance, name: str) -> None:
        status = self.call(inst, name)
        expected = {"fmi2EnterInitializationMode": INIT, "fmi2Terminate": TERMINATED,
                    "fmi2Reset": INSTANTIATED, "fmi2EnterEventMode": EVENT,
                    "fmi2EnterContinuousTimeMode": CONT,
                    "fmi2ExitInitializationMode": EVENT if inst.type == ME else STEP_COMPLETE}
        if status == OK and name in expected and inst.snap and inst.snap.state != expected[name]:
            self.finding("transition", f"{name} = OK left the instance in "
                         f"{STATE_NAMES.get(inst.snap.state)}")

    def op_set_real(self, inst: Instance) -> None:
        n = self.rng.choice((0, 1, 1, 1, 2, 3))
        r = self.rng.random()
        pool = (self.info.inputs if r < 0.4 else self.info.states if r < 0.6 else
                [*self.info.params, self.info.internal_step] if r < 0.85 else None)
        vrs = [self.rng.choice(pool) if pool else self.vr(self.info.n_real) for _ in range(n)]
        values = [self.value() if self.rng.random() < 0.6 else self.rng.uniform(0, 0.5)
                  for _ in range(n)]
        vr, value = (c_uint * max(n, 1))(*vrs), (c_double * max(n, 1))(*values)
        if n and self.rng.random() < 0.05:
            value = None
        self.call(inst, "fmi2SetReal", vr, n, value)

    def op_get_real(self, inst: Instance) -> None:
        n = self.rng.choice((0, 1, 3, 8))
        vrs = [self.vr(self.info.n_real) for _ in range(n)]
        vr, out = (c_uint * max(n, 1))(*vrs), (c_double * max(n, 1))()
        if self.call(inst, "fmi2GetReal", vr, n, out) == OK:
            self.finite(out[:n], "fmi2GetReal")

    def op_boolean_integer_string(self, inst: Instance) -> None:
        kind = self.rng.choice(("Boolean", "Integer", "String"))
        get = self.rng.random() < 0.5
        n = self.rng.choice((0, 1, 2))
        count = self.info.n_boolean if kind == "Boolean" else 0
        vr = (c_uint * max(n, 1))(*[self.vr(count) for _ in range(n)])
        if kind == "String":
            values = (c_char_p * max(n, 1))(*([b"x"] * max(n, 1) if not get else []))
        else:
            values = (c_int * max(n, 1))(*[self.rng.choice((0, 1, 2, -1)) for _ in range(n)])
        self.call(inst, f"fmi2{'Get' if get else 'Set'}{kind}", vr, n, values)

    def op_do_step(self, inst: Instance) -> None:
        s = inst.snap
        t = s.time if s and self.rng.random() < 0.85 else self.value()
        if self.rng.random() < 0.7:
            h = self.rng.choice((1e-3, 1e-3, 1e-2, 1e-4))
        elif self.rng.random() < 0.7:
            h = self.rng.choice(STEPS)
        else:
            h = self.value()
        status = self.call(inst, "fmi2DoStep", t, h, 1)
        if status == OK and s and inst.snap:
            if inst.snap.time != t + h:
                self.finding("time", f"fmi2DoStep({t!r}, {h!r}) = OK, time {inst.snap.time!r}")

    def op_me(self, inst: Instance) -> None:
        name = self.rng.choice(("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives",
                                "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates",
                                "fmi2GetEventIndicators", "fmi2EnterEventMode",
                                "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
                                "fmi2CompletedIntegratorStep"))
        size = len(self.info.states)
        nx = self.rng.choice((size, size, size, size - 1, 0))
        x = (c_double * size)()
        if name == "fmi2SetTime":
            s = inst.snap
            self.call(inst, name, (s.time if s else 0.0) + self.rng.choice((0.0, 1e-3))
                      if self.rng.random() < 0.7 else self.value())
        elif name == "fmi2SetContinuousStates":
            for i in range(size):
                x[i] = self.value() if self.rng.random() < 0.2 else self.rng.uniform(-2, 2)
            self.call(inst, name, x, nx)
        elif name in ("fmi2GetDerivatives", "fmi2GetContinuousStates",
                      "fmi2GetNominalsOfContinuousStates"):
            if self.call(inst, name, x, nx) == OK:
                self.finite(x[:nx], name)
        elif name == "fmi2GetEventIndicators":
            self.call(inst, name, None if self.rng.random() < 0.5 else x,
                      self.rng.choice((0, 0, 1)))
        elif name == "fmi2NewDiscreteStates":
            info = create_string_buffer(64)
            self.call(inst, name, None if self.rng.random() < 0.05 else info)
        elif name == "fmi2CompletedIntegratorStep":
            a, b = c_int(), c_int()
            self.call(inst, name, 1, byref(a), None if self.rng.random() < 0.05 else byref(b))
        else:
            self.op_simple(inst, name)

    def op_cs(self, inst: Instance) -> None:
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
                if inst.snap and value.value != inst.snap.time:
                    self.finding("time", f"fmi2GetRealStatus = {value.value}, the time is "
                                 f"{inst.snap.time}")
        elif name == "fmi2GetStringStatus":
            self.call(inst, name, kind, byref(c_char_p()))
        else:
            vr = (c_uint * 1)(self.vr(self.info.n_real))
            self.call(inst, name, vr, 1, (c_int * 1)(1), (c_double * 1)(self.value()))

    def op_directional(self, inst: Instance) -> None:
        nu = self.rng.choice((0, 1, 2, len(self.info.states)))
        nk = self.rng.choice((0, 1, 2, len(self.info.states) + len(self.info.inputs)))
        unknowns = [self.vr(self.info.n_real) if self.rng.random() < 0.2
                    else self.rng.choice(self.info.calculated + self.info.states)
                    for _ in range(nu)]
        knowns = [self.vr(self.info.n_real) if self.rng.random() < 0.2
                  else self.rng.choice(self.info.states + self.info.inputs) for _ in range(nk)]
        seed = [self.value() if self.rng.random() < 0.1 else 1.0 for _ in range(nk)]
        out = (c_double * max(nu, 1))()
        status = self.call(inst, "fmi2GetDirectionalDerivative", (c_uint * max(nu, 1))(*unknowns),
                           nu, (c_uint * max(nk, 1))(*knowns), nk,
                           (c_double * max(nk, 1))(*seed), out)
        if status == OK:
            self.finite(out[:nu], "fmi2GetDirectionalDerivative")

    def op_logging(self, inst: Instance) -> None:
        names = [self.rng.choice((b"logEvents", b"logCalls", b"logStatusError", b"logNothing",
                                  None)) for _ in range(self.rng.choice((0, 1, 2)))]
        self.call(inst, "fmi2SetDebugLogging", int(self.rng.random() < 0.3), len(names),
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
        r = self.rng.random()
        if r < 0.25:  # get (new, or into an existing/stale one)
            target = c_void_p(None if self.rng.random() < 0.7 else self.state_pointer())
            given = target.value
            status = self.call(inst, "fmi2GetFMUstate", byref(target))
            if status == OK and given is not None and given not in self.states:
                self.finding("dead state", "fmi2GetFMUstate wrote into a state that is not live")
            if status == OK and given is None:
                self.states.append(target.value)
                if target.value in self.dead_states:
                    self.dead_states.remove(target.value)
        elif r < 0.45:
            ptr = self.state_pointer()
            status = self.call(inst, "fmi2SetFMUstate", ptr)
            if status == OK:
                if ptr not in self.states:
                    self.finding("dead state", "fmi2SetFMUstate accepted a state that is not "
                                 "live")
                else:
                    data = self.serialize_raw(inst, ptr)
                    if data is not None and inst.snap is not None:
                        if bytes(inst.snap) != data:
                            self.finding("set state", "the instance is not the state it "
                                         "was set to")
        elif r < 0.6:
            ptr = self.state_pointer()
            holder = c_void_p(ptr)
            status = self.call(inst, "fmi2FreeFMUstate", byref(holder))
            if status == OK and ptr is not None:
                if ptr not in self.states:
                    self.finding("dead state", "fmi2FreeFMUstate freed a state that is not live")
                else:
                    self.states.remove(ptr)
                    self.dead_states.append(ptr)
        elif r < 0.75:
            ptr = self.state_pointer()
            size = c_size_t()
            if self.call(inst, "fmi2SerializedFMUstateSize", ptr, byref(size)) == OK:
                if size.value != sizeof(self.info.layout):
                    self.finding("serialize", f"size {size.value}")
            n = sizeof(self.info.layout)
            if self.rng.random() < 0.1:
                n = self.rng.randrange(n)
            buffer = create_string_buffer(max(n, 1))
            if self.call(inst, "fmi2SerializeFMUstate", ptr, buffer, n) == OK:
                self.blobs.append(buffer.raw[:sizeof(self.info.layout)])
        else:
            self.op_deserialize(inst)

    def serialize_raw(self, inst: Instance, ptr: int) -> bytes | None:
        size = sizeof(self.info.layout)
        buffer = create_string_buffer(size)
        if self.lib.f["fmi2SerializeFMUstate"](inst.ptr, ptr, buffer, size) != OK:
            self.finding("serialize", "a live state could not be serialized")
            return None
        return buffer.raw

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
        if self.blobs and self.rng.random() < 0.8:
            data = self.rng.choice(self.blobs)
        elif inst.snap is not None:
            data = bytes(inst.snap)
        else:
            return
        data = self.corrupt(data)
        into = c_void_p(None if self.rng.random() < 0.8 else self.state_pointer())
        given = into.value
        status = self.call(inst, "fmi2DeSerializeFMUstate", data, len(data), byref(into))
        layout = self.info.layout
        valid = len(data) == sizeof(layout) and self.info.invalid(
            layout.from_buffer_copy(data), inst.type) is None
        if status == OK:
            if not valid:
                reason = (self.info.invalid(layout.from_buffer_copy(data), inst.type)
                          if len(data) == sizeof(layout) else f"{len(data)} bytes")
                self.finding("invalid state accepted", f"fmi2DeSerializeFMUstate: {reason}")
            if given is not None and given not in self.states:
                self.finding("dead state", "fmi2DeSerializeFMUstate wrote into a state that "
                             "is not live")
            if given is None:
                self.states.append(into.value)
                if into.value in self.dead_states:
                    self.dead_states.remove(into.value)
            back = self.serialize_raw(inst, into.value)
            if back is not None and back != data:
                self.finding("deserialize", "the state is not the bytes it was made from")
        elif valid and (given is None or given in self.states):
            self.finding("valid state refused", f"fmi2DeSerializeFMUstate: "
                         f"{self.lib.last_message}")

    def finite(self, values, name: str) -> None:
        if not all(math.isfinite(v) for v in values):
            self.finding("non-finite value", f"{name} = OK returned {list(values)}")

    # ------------------------------------------------------------- the loop

    def run(self) -> None:
        ops = [
            (3, lambda i: self.op_simple(i, "fmi2EnterInitializationMode")),
            (3, lambda i: self.op_simple(i, "fmi2ExitInitializationMode")),
            (3, self.op_setup), (1, lambda i: self.op_simple(i, "fmi2Terminate")),
            (2, lambda i: self.op_simple(i, "fmi2Reset")), (8, self.op_set_real),
            (5, self.op_get_real), (2, self.op_boolean_integer_string), (10, self.op_do_step),
            (6, self.op_me), (3, self.op_cs), (3, self.op_directional), (1, self.op_logging),
            (9, self.op_fmu_state),
        ]
        weights = [w for w, _ in ops]
        own = {ME: self.op_me, CS: self.op_do_step}  # mostly the instance's own interface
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
                state = inst.snap.state if inst.snap else 0
                walk = self.rng.random() < 0.6
                if walk and state == ERR:  # out of the error state, as a master would
                    if self.states and self.rng.random() < 0.3:
                        self.call(inst, "fmi2SetFMUstate", self.rng.choice(self.states))
                    else:
                        self.op_simple(inst, "fmi2Reset")
                elif walk and state in (INSTANTIATED, INIT):  # towards initialized
                    self.op_simple(inst, "fmi2EnterInitializationMode"
                                   if state == INSTANTIATED else "fmi2ExitInitializationMode")
                elif walk and state == EVENT and self.rng.random() < 0.5:
                    self.op_simple(inst, "fmi2EnterContinuousTimeMode")
                elif self.rng.random() < 0.3:
                    own[inst.type](inst)
                else:
                    self.rng.choices(ops, weights)[0][1](inst)
        for inst in list(self.instances):
            self.free(inst)
        # States outlive their instance: free the sequence's own with a fresh instance.
        if self.states:
            ptr = self.lib.instantiate(b"cleanup", CS, self.info.guid.encode(), b"",
                                       self.lib.callbacks, 0, 0)
            for s in self.states:
                holder = c_void_p(s)
                if self.lib.f["fmi2FreeFMUstate"](ptr, byref(holder)) != OK:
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
    lib = Library(folder / "binaries" / "linux64" / f"{info.identifier}.so")
    # The layout the corruptions assume must be the FMU's: its size, magic, and the start
    # values where the layout has them.
    layout = info.layout
    probe = lib.instantiate(b"probe", CS, info.guid.encode(), b"", lib.callbacks, 0, 0)
    state, size = c_void_p(), c_size_t()
    lib.f["fmi2GetFMUstate"](probe, byref(state))
    lib.f["fmi2SerializedFMUstateSize"](probe, state, byref(size))
    lib.f["fmi2FreeFMUstate"](probe, byref(state))
    data = create_string_buffer(sizeof(layout))
    lib.f["fmi2GetFMUstate"](probe, byref(state))
    lib.f["fmi2SerializeFMUstate"](probe, state, data, sizeof(layout))
    lib.f["fmi2FreeFMUstate"](probe, byref(state))
    lib.free_instance(probe)
    magic = layout.from_buffer_copy(data.raw).magic
    if size.value != sizeof(layout) or magic != SNAPSHOT_MAGIC:
        print(f"X the FMU's state has {size.value} bytes and magic {magic:#x}; the fuzzer "
              f"knows {sizeof(layout)} bytes and {SNAPSHOT_MAGIC:#x} (update fmu/snapshot.py)",
              flush=True)
        return 2
    problem = info.layout_problem(layout.from_buffer_copy(data.raw))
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


def prepare(fmu: Path | None, preset: str, asan: bool, folder: Path) -> Path:
    """The FMU extracted into `folder` (built first for the arm `preset` unless given); an
    FMU given as a folder is used as it is."""
    if fmu is not None and fmu.is_dir():
        return fmu
    if fmu is None:
        # The build needs CasADi; the worker does not.
        from selfmotion.fmu.build import build_fmu, default_path
        from selfmotion.robot.presets import preset as arm

        params = arm(preset)
        fmu = build_fmu(folder / default_path(params).name, params, sanitize=asan)
    unzipped = folder / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    return unzipped


def drive(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="fmu-fuzz-"))
    try:
        unzipped = prepare(Path(args.fmu) if args.fmu else None, args.preset, args.asan, tmp)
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
        print(f"fuzzed {mode} FMU: seed {args.seed}, {sequences} sequences, {calls} calls "
              f"({ok_calls} fmi2OK), {len(findings)} findings; {elapsed:.1f} s ({build:.1f} s "
              f"build, {(elapsed - build) / max(sequences, 1) * 1e3:.2f} ms a sequence)")
        for kind, n in counts.most_common():
            print(f"  {kind}: {n}")
        shown: dict[str, list[dict]] = {}
        for f in findings:  # the first two of each kind
            if len(shown.setdefault(f["kind"], [])) < 2:
                shown[f["kind"]].append(f)
        for f in [f for group in shown.values() for f in group]:
            print(f"  - [{f['kind']}] sequence {f.get('sequence')} ({f.get('op')}): "
                  f"{f['detail'].strip()[:400]}")
            print(f"    replay: python benchmarks/fmu_fuzz.py --seed {args.seed} --calls "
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
                        help="build the FMU with ASan+UBSan and preload libasan")
    parser.add_argument("--fmu", help="an FMU already built, or its extracted folder "
                        "(default: build one; with --asan it must be a sanitized build)")
    parser.add_argument("--preset", default="puma560",
                        help="the arm whose FMU is built when --fmu is not given "
                        "(default: puma560)")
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
