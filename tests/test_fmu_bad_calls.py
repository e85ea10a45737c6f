"""Bad calls (docs/fmu.md): fmi2Error with a log message, then FMI 2.0's error state.

After fmi2Error an FMI 2.0 instance may only be inspected (fmi2GetXXX), restored
(fmi2SetFMUstate), reset or freed; every test checks that it is usable after that.
"""

from __future__ import annotations

import math
from ctypes import POINTER, byref, c_double, c_int, c_uint, c_void_p

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from cosim.components import FMILog

ERROR = 3


def refused(call, *args) -> int:
    """Runs an FMI call that must fail; returns its status."""
    with pytest.raises(FMICallException) as info:
        call(*args)
    return info.value.status


def in_error_state(o) -> None:
    """The instance refuses to step, still answers getters, and fmi2Reset recovers it."""
    assert refused(o.fmu.doStep, 0.0, 1e-3) == ERROR
    assert "illegal call in state error" in o.log.errors()[-1]
    assert all(math.isfinite(v) for v in o.get("q[1]", "qd[1]"))
    o.fmu.reset()
    o.start({"q[1]": 0.2})
    o.fmu.doStep(0.0, 1e-3)
    assert all(math.isfinite(v) for v in o.get("q[1]", "x[1]", "x[2]"))


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input(open_fmu, value: float) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.setReal, [o.vr["tau[2]"]], [value]) == ERROR
    assert "tau[2]" in o.log.errors()[-1] and "not finite" in o.log.errors()[-1]
    assert o.get("tau[2]") == [0.0]  # nothing was set
    in_error_state(o)


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("L", math.nan, "not finite"),
    ("g", math.inf, "not finite"),
    ("payload_mass", -1.0, "outside"),
    ("internal_step", 0.0, "outside"),
])
def test_bad_parameter(open_fmu, name: str, value: float, reason: str) -> None:
    o = open_fmu("cs")
    o.fmu.setupExperiment(startTime=0.0)
    assert refused(o.fmu.setReal, [o.vr[name]], [value]) == ERROR
    assert name in o.log.errors()[-1] and reason in o.log.errors()[-1]
    o.fmu.reset()
    o.start()
    assert all(math.isfinite(v) for v in o.get(name, "x[1]"))


def test_unknown_value_references(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.getReal, [999]) == ERROR
    assert "unknown value reference 999" in o.log.errors()[-1]
    in_error_state(o)
    for call, args in ((o.fmu.getBoolean, [[7]]), (o.fmu.setInteger, [[0], [1]]),
                       (o.fmu.getString, [[0]])):
        o.fmu.reset()
        o.start()
        assert refused(call, *args) == ERROR
        assert "unknown value reference" in o.log.errors()[-1]


def test_calls_in_the_wrong_state(open_fmu) -> None:
    o = open_fmu("cs")
    assert refused(o.fmu.doStep, 0.0, 1e-3) == ERROR
    assert "illegal call in state instantiated" in o.log.errors()[-1]
    o.fmu.reset()
    o.start()
    assert refused(o.fmu.setReal, [o.vr["L"]], [0.3]) == ERROR
    assert "can only be set before fmi2ExitInitializationMode" in o.log.errors()[-1]
    in_error_state(o)
    assert refused(o.fmu.setReal, [o.vr["x[1]"]], [0.3]) == ERROR
    assert "calculated by the FMU" in o.log.errors()[-1]
    in_error_state(o)
    o.fmu.terminate()
    assert refused(o.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "state terminated" in o.log.errors()[-1]


def test_model_exchange_bad_calls(open_fmu) -> None:
    me = open_fmu("me").start()
    do_step = me.fmu.dll.fmi2DoStep  # a Co-Simulation call on a Model Exchange instance
    do_step.argtypes, do_step.restype = [c_void_p, c_double, c_double, c_int], c_int
    assert do_step(me.fmu.component, 0.0, 1e-3, 1) == ERROR
    assert "illegal call in state eventMode" in me.log.errors()[-1]
    me.fmu.reset()
    me.start()
    me.fmu.enterContinuousTimeMode()
    x = (c_double * 6)(*([0.1] * 6))
    assert refused(me.fmu.setContinuousStates, x, 5) == ERROR
    assert "size 5" in me.log.errors()[-1]
    me.fmu.reset()
    me.start()
    me.fmu.enterContinuousTimeMode()
    x[2] = math.nan
    assert refused(me.fmu.setContinuousStates, x, 6) == ERROR
    assert "x[2] = nan is not finite" in me.log.errors()[-1]


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size(open_fmu, h: float) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.doStep, 0.0, h) == ERROR
    assert "communicationStepSize" in o.log.errors()[-1]
    in_error_state(o)


def test_mismatching_communication_point(open_fmu) -> None:
    o = open_fmu("cs").start()
    o.fmu.doStep(0.0, 1e-3)
    assert refused(o.fmu.doStep, 0.5, 1e-3) == ERROR
    assert "does not match the FMU's time" in o.log.errors()[-1]
    in_error_state(o)


def test_step_past_stop_time(open_fmu) -> None:
    o = open_fmu("cs")
    o.fmu.setupExperiment(startTime=0.0, stopTime=1e-3)
    o.fmu.enterInitializationMode()
    o.fmu.exitInitializationMode()
    o.fmu.doStep(0.0, 1e-3)
    assert refused(o.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "stopTime" in o.log.errors()[-1]


def test_diverging_state_never_leaves_as_nan(open_fmu) -> None:
    o = open_fmu("cs").start({"q[1]": 0.3})
    o.fmu.doStep(0.0, 1e-3)
    saved = o.fmu.getFMUstate()
    before = o.get("q[1]", "q[2]", "q[3]")
    o.fmu.setReal([o.vr["tau[1]"]], [1e306])
    assert refused(o.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "non-finite" in o.log.errors()[-1]
    assert o.get("q[1]", "q[2]", "q[3]") == before  # the step was not taken
    o.fmu.setFMUstate(saved)  # FMI 2.0: a saved state is the other way out of the error state
    o.fmu.setReal([o.vr["tau[1]"]], [1.0])
    o.fmu.doStep(1e-3, 1e-3)
    o.fmu.freeFMUstate(saved)
    assert all(math.isfinite(v) for v in o.get("q[1]", "x[1]"))


def test_wrong_guid_and_null_callbacks(unzipped) -> None:
    md = read_model_description(str(unzipped))
    log = FMILog()
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=str(unzipped), modelIdentifier="Puma560Planar",
                    instanceName="wrong")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(callbacks=log.callbacks)
    assert "does not match" in log.errors()[-1] and md.guid in log.errors()[-1]
    assert fmu.fmi2Instantiate(b"x", 1, md.guid.encode(), b"", None, 0, 0) is None
    assert fmu.fmi2Instantiate(b"", 1, md.guid.encode(), b"", byref(log.callbacks), 0,
                               0) is None
    assert "instanceName" in log.errors()[-1]
    fmu.freeLibrary()


def test_null_pointers(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.fmi2GetReal, o.fmu.component, None, 1, None) == ERROR
    assert "vr = NULL" in o.log.errors()[-1]
    in_error_state(o)
    vr = (c_uint * 1)(o.vr["q[1]"])
    assert refused(o.fmu.fmi2GetReal, o.fmu.component, vr, 1, POINTER(c_double)()) == ERROR
    assert "value = NULL" in o.log.errors()[-1]
    assert refused(o.fmu.fmi2DoStep, None, 0.0, 1e-3, 1) == ERROR  # no instance, no log


def test_bad_serialized_state(open_fmu) -> None:
    o = open_fmu("cs").start()
    state = o.fmu.getFMUstate()
    data = bytearray(o.fmu.serializeFMUstate(state))
    data[0] ^= 0xFF
    assert refused(o.fmu.deSerializeFMUstate, bytes(data)) == ERROR
    assert "not a state of this FMU" in o.log.errors()[-1]
    o.fmu.setFMUstate(state)
    o.fmu.freeFMUstate(state)
    o.fmu.doStep(0.0, 1e-3)


def test_unsupported_input_derivatives(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.setRealInputDerivatives, [o.vr["tau[1]"]], [1], [0.5]) == ERROR
    assert "canInterpolateInputs" in o.log.errors()[-1]
    in_error_state(o)


def test_directional_derivative_of_a_parameter_is_refused(open_fmu) -> None:
    o = open_fmu("me").start()
    assert refused(o.fmu.getDirectionalDerivative, [o.vr["der(qd[1])"]], [o.vr["L"]],
                   [1.0]) == ERROR
    assert "known L must be a state or an input" in o.log.errors()[-1]
    assert np.isfinite(o.get("der(qd[1])")).all()
