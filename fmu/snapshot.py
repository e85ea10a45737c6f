"""The layout of a serialized FMU state (`Snapshot` in fmu/c/core.c), for the tests
and the fuzzer that read and corrupt one field by field. Standard library only.

The layout depends on the arm: NX = 2n states, NU = n inputs and NP parameters (config.h).
`fmu_snapshot(folder)` sizes it from an extracted FMU's modelDescription.xml.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from ctypes import Structure, c_double, c_int, c_uint
from functools import cache
from pathlib import Path

SNAPSHOT_MAGIC = 0x33464D53
""""SMF3": the first field of a state this layout describes."""
INTERNAL_STEP = "internal_step"
"""The FMU's one parameter that is not an entry of the model's p (a field of its own)."""


@cache
def snapshot_type(nx: int, nu: int, np: int) -> type[Structure]:
    """The Snapshot of an FMU with `nx` states, `nu` inputs and `np` parameters (an array
    of none has one unused entry: C has no empty arrays)."""
    fields = [("magic", c_uint), ("state", c_int), ("type", c_int), ("stopTimeDefined", c_int),
              ("time", c_double), ("stopTime", c_double), ("internalStep", c_double),
              ("sampleTime", c_double), ("x", c_double * max(nx, 1)),
              ("u", c_double * max(nu, 1)), ("p", c_double * max(np, 1))]
    return type(f"Snapshot{nx}x{nu}u{np}p", (Structure,), {
        "_fields_": fields, "__doc__": "A serialized FMU state, as fmi2SerializeFMUstate "
                                      "writes it."})


def sizes(model_description: Path) -> tuple[int, int, int]:
    """NX, NU, NP of an FMU from its modelDescription.xml: the variables that have a
    derivative, the inputs, and the parameters other than internal_step."""
    variables = ET.parse(model_description).getroot().findall("ModelVariables/*")
    nx = sum(real is not None and real.get("derivative") is not None
             for real in (sv.find("Real") for sv in variables))
    nu = sum(sv.get("causality") == "input" for sv in variables)
    np = sum(sv.get("causality") == "parameter" and sv.get("name") != INTERNAL_STEP
             for sv in variables)
    return nx, nu, np


def fmu_snapshot(folder: Path | str) -> type[Structure]:
    """The Snapshot of the extracted FMU in `folder`."""
    return snapshot_type(*sizes(Path(folder) / "modelDescription.xml"))
