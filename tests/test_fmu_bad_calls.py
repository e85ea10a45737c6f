"""Bad calls (docs/fmu.md): fmi2Error with a log message, then FMI 2.0's error state.

After fmi2Error an FMI 2.0 instance may only be inspected (fmi2GetXXX), restored
(fmi2SetFMUstate), reset or freed; every test checks that it is usable after that.
"""

from __future__ import annotations

import gc
import math
from ctypes import (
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
    create_string_buffer,
    pointer,
    sizeof,
)

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from selfmotion.fmu.fmi import FMILog
from selfmotion.fmu.snapshot import fmu_snapshot
from selfmotion.robot import PUMA560

from conftest import errors

ERROR = 3


def refused(call, *args) -> int:
    """Runs an FMI call that must fail; returns its status."""
    with pytest.raises(FMICallException) as info:
        call(*args)
    return info.value.status


def in_error_state(o) -> None:
    """The instance refuses to step, still answers getters, and fmi2Reset recovers it."""
    assert refused(o.fmu.doStep, 0.0, 1e-3) == ERROR
    assert "illegal call in state error" in errors(o.log)[-1]
    assert all(math.isfinite(v) for v in o.get("q[1]", "qd[1]"))
    o.fmu.reset()
    o.start({"q0[1]": 0.2})
    o.fmu.doStep(0.0, 1e-3)
    assert all(math.isfinite(v) for v in o.get("q[1]", "x[1]", "x[2]"))


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input(open_fmu, value: float) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.setReal, [o.vr["tau[2]"]], [value]) == ERROR
    assert "tau[2]" in errors(o.log)[-1] and "not finite" in errors(o.log)[-1]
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
    assert name in errors(o.log)[-1] and reason in errors(o.log)[-1]
    o.fmu.reset()
    o.start()
    assert all(math.isfinite(v) for v in o.get(name, "x[1]"))


def test_unknown_value_references(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.getReal, [999]) == ERROR
    assert "unknown value reference 999" in errors(o.log)[-1]
    in_error_state(o)
    for call, args in ((o.fmu.getBoolean, [[7]]), (o.fmu.setInteger, [[0], [1]]),
                       (o.fmu.getString, [[0]])):
        o.fmu.reset()
        o.start()
        assert refused(call, *args) == ERROR
        assert "unknown value reference" in errors(o.log)[-1]


def test_calls_in_the_wrong_state(open_fmu) -> None:
    o = open_fmu("cs")
    assert refused(o.fmu.doStep, 0.0, 1e-3) == ERROR
    assert "illegal call in state instantiated" in errors(o.log)[-1]
    o.fmu.reset()
    o.start()
    assert refused(o.fmu.setReal, [o.vr["L"]], [0.3]) == ERROR
    assert "can only be set before fmi2ExitInitializationMode" in errors(o.log)[-1]
    in_error_state(o)
    assert refused(o.fmu.setReal, [o.vr["x[1]"]], [0.3]) == ERROR
    assert "calculated by the FMU" in errors(o.log)[-1]
    in_error_state(o)
    o.fmu.terminate()
    assert refused(o.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "state terminated" in errors(o.log)[-1]


def test_model_exchange_bad_calls(open_fmu) -> None:
    me = open_fmu("me").start()
    do_step = me.fmu.dll.fmi2DoStep  # a Co-Simulation call on a Model Exchange instance
    do_step.argtypes, do_step.restype = [c_void_p, c_double, c_double, c_int], c_int
    assert do_step(me.fmu.component, 0.0, 1e-3, 1) == ERROR
    assert errors(me.log)[-1] == "fmi2DoStep: not a Co-Simulation instance"
    me.fmu.reset()
    me.start()
    me.fmu.enterContinuousTimeMode()
    nx = 2 * me.n
    x = (c_double * nx)(*([0.1] * nx))
    assert refused(me.fmu.setContinuousStates, x, nx - 1) == ERROR
    assert f"size {nx - 1}" in errors(me.log)[-1]
    me.fmu.reset()
    me.start()
    me.fmu.enterContinuousTimeMode()
    x[2] = math.nan
    assert refused(me.fmu.setContinuousStates, x, nx) == ERROR
    assert "x[2] = nan is not finite" in errors(me.log)[-1]


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size(open_fmu, h: float) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.doStep, 0.0, h) == ERROR
    assert "communicationStepSize" in errors(o.log)[-1]
    in_error_state(o)


def test_mismatching_communication_point(open_fmu) -> None:
    o = open_fmu("cs").start()
    o.fmu.doStep(0.0, 1e-3)
    assert refused(o.fmu.doStep, 0.5, 1e-3) == ERROR
    assert "does not match the FMU's time" in errors(o.log)[-1]
    in_error_state(o)


def test_step_past_stop_time(open_fmu) -> None:
    o = open_fmu("cs")
    o.fmu.setupExperiment(startTime=0.0, stopTime=1e-3)
    o.fmu.enterInitializationMode()
    o.fmu.exitInitializationMode()
    o.fmu.doStep(0.0, 1e-3)
    assert refused(o.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "stopTime" in errors(o.log)[-1]


def test_diverging_state_never_leaves_as_nan(open_fmu) -> None:
    o = open_fmu("cs").start({"q0[1]": 0.3})
    o.fmu.doStep(0.0, 1e-3)
    saved = o.fmu.getFMUstate()
    before = o.get("q[1]", "q[2]", "q[3]")
    o.fmu.setReal([o.vr["tau[1]"]], [1e306])
    assert refused(o.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "non-finite" in errors(o.log)[-1]
    assert o.get("q[1]", "q[2]", "q[3]") == before  # the step was not taken
    o.fmu.setFMUstate(saved)  # FMI 2.0: a saved state is the other way out of the error state
    o.fmu.setReal([o.vr["tau[1]"]], [1.0])
    o.fmu.doStep(1e-3, 1e-3)
    o.fmu.freeFMUstate(saved)
    assert all(math.isfinite(v) for v in o.get("q[1]", "x[1]"))


def _fails_to_instantiate(unzipped, **callbacks) -> None:  # noqa: ANN001, ANN003
    """fmi2Instantiate with a wrong GUID: one error message, logged through `callbacks`."""
    md = read_model_description(str(unzipped))
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=str(unzipped), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="wrong")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(**callbacks)
    fmu.freeLibrary()


def test_wrong_guid_and_null_callbacks(unzipped) -> None:
    md = read_model_description(str(unzipped))
    log = FMILog()
    _fails_to_instantiate(unzipped, callbacks=log.callbacks)
    assert "does not match" in errors(log)[-1] and md.guid in errors(log)[-1]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    assert fmu.fmi2Instantiate(b"x", 1, md.guid.encode(), b"", None, 0, 0) is None
    assert fmu.fmi2Instantiate(b"", 1, md.guid.encode(), b"", byref(log.callbacks), 0,
                               0) is None
    assert "instanceName" in errors(log)[-1]
    fmu.freeLibrary()


def test_each_log_gets_its_own_fmus_messages(unzipped) -> None:
    """fmpy's proxy formats every FMI 2.0 message through one logger for the process: a
    plant's message went to the log made last (the controller's), not to its own."""
    plant, controller = FMILog(), FMILog()
    _fails_to_instantiate(unzipped, callbacks=plant.callbacks)
    assert "does not match" in errors(plant)[-1] and controller.messages == []


def test_fmpy_logs_its_own_fmus_after_a_log_is_gone(unzipped, capfd) -> None:
    """A freed FMILog left its logger in fmpy's proxy: the next FMU that fmpy opened with
    its own callbacks (simulate_ssp after a run, in a notebook) crashed the process."""
    FMILog()
    gc.collect()
    _fails_to_instantiate(unzipped)
    assert "[ERROR] fmi2Instantiate" in capfd.readouterr().out


def test_null_pointers(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.fmi2GetReal, o.fmu.component, None, 1, None) == ERROR
    assert "vr = NULL" in errors(o.log)[-1]
    in_error_state(o)
    vr = (c_uint * 1)(o.vr["q[1]"])
    assert refused(o.fmu.fmi2GetReal, o.fmu.component, vr, 1, POINTER(c_double)()) == ERROR
    assert "value = NULL" in errors(o.log)[-1]
    assert refused(o.fmu.fmi2DoStep, None, 0.0, 1e-3, 1) == ERROR  # no instance, no log


def test_bad_serialized_state(open_fmu) -> None:
    o = open_fmu("cs").start()
    state = o.fmu.getFMUstate()
    data = bytearray(o.fmu.serializeFMUstate(state))
    data[0] ^= 0xFF
    assert refused(o.fmu.deSerializeFMUstate, bytes(data)) == ERROR
    assert "not a state of this FMU" in errors(o.log)[-1]
    o.fmu.setFMUstate(state)
    o.fmu.freeFMUstate(state)
    o.fmu.doStep(0.0, 1e-3)


def test_unsupported_input_derivatives(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.setRealInputDerivatives, [o.vr["tau[1]"]], [1], [0.5]) == ERROR
    assert "canInterpolateInputs" in errors(o.log)[-1]
    in_error_state(o)


def test_directional_derivative_of_a_parameter_is_refused(open_fmu) -> None:
    o = open_fmu("me").start()
    assert refused(o.fmu.getDirectionalDerivative, [o.vr["der(qd[1])"]], [o.vr["L"]],
                   [1.0]) == ERROR
    assert "known L must be a state or an input" in errors(o.log)[-1]
    assert np.isfinite(o.get("der(qd[1])")).all()


# ------------------------------------------------------------ FMU state validated (issue 13)

STEP_COMPLETE, EVENT_MODE, ERROR_STATE = 1 << 4, 1 << 2, 1 << 7


def snapshot(o) -> Structure:
    """The instance's whole state, read through its serialized FMU state (any state)."""
    state = o.fmu.getFMUstate()
    data = o.fmu.serializeFMUstate(state)
    o.fmu.freeFMUstate(state)
    layout = fmu_snapshot(o.fmu.unzipDirectory)
    assert len(data) == sizeof(layout)
    return layout.from_buffer_copy(data)


def bounds(o, name: str) -> str:
    """'[min, max]' of a variable as the FMU prints it (%g), from modelDescription.xml."""
    md = read_model_description(o.fmu.unzipDirectory)
    v = next(v for v in md.modelVariables if v.name == name)
    lo = float(v.min) if v.min is not None else -math.inf
    hi = float(v.max) if v.max is not None else math.inf
    return f"[{lo:g}, {hi:g}]"


def corrupted(o, field: str, value: float) -> bytes:
    s = snapshot(o)
    name, _, index = field.partition("[")
    if index:
        getattr(s, name)[int(index[:-1])] = value
    else:
        setattr(s, field, type(getattr(s, field))(value))
    return bytes(s)


def unchanged_but_in_error(o, before: Structure) -> None:
    after = snapshot(o)
    assert after.state == ERROR_STATE
    after.state = before.state
    assert bytes(after) == bytes(before)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("internalStep", math.nan, "internalStep (internal_step) = nan is not finite"),
    ("internalStep", 1e-12, "internalStep (internal_step) = 1e-12 is outside {internal_step}"),
    ("internalStep", 1e-20, "internalStep (internal_step) = 1e-20 is outside {internal_step}"),
    ("state", 17, "state = 17 is not a machine state"),
    ("state", EVENT_MODE, "state = eventMode is not a state of a Co-Simulation instance"),
    ("p[0]", -1.0, "p[0] (L) = -1 is outside {L}"),
    ("p[2]", -1.0, "p[2] (payload_mass) = -1 is outside {payload_mass}"),
    ("p[1]", math.inf, "p[1] (g) = inf is not finite"),
    ("p[3]", 0.5, "p[3] (rotor_inertia) = 0.5 is not a Boolean (0 or 1)"),
    ("x[1]", -math.inf, "x[1] (q[2]) = -inf is not finite"),
    ("u[2]", math.nan, "u[2] (tau[3]) = nan is not finite"),
    ("time", math.inf, "time = inf is not finite"),
    ("stopTime", math.nan, "stopTime = nan is not finite"),
    ("stopTimeDefined", 5, "stopTimeDefined = 5 is not 0 or 1"),
    ("type", 7, "type = 7 is not fmi2ModelExchange (0) or fmi2CoSimulation (1)"),
])
def test_deserialized_state_is_checked_field_by_field(open_fmu, field: str, value: float,
                                                      message: str) -> None:
    o = open_fmu("cs").start()
    before = snapshot(o)
    assert refused(o.fmu.deSerializeFMUstate, corrupted(o, field, value)) == ERROR
    expected = message.format(**{n: bounds(o, n) for n in ("internal_step", "L",
                                                           "payload_mass")})
    assert errors(o.log)[-1] == f"fmi2DeSerializeFMUstate: state field {expected}"
    unchanged_but_in_error(o, before)
    assert o.get("internal_step") == [1e-3]  # GetReal answers in the error state
    in_error_state(o)


def test_tiny_internal_step_cannot_make_a_step_run_for_ever(open_fmu) -> None:
    o = open_fmu("cs").start()
    good = o.fmu.getFMUstate()
    assert refused(o.fmu.deSerializeFMUstate, corrupted(o, "internalStep", 1e-20)) == ERROR
    o.fmu.setFMUstate(good)  # back to the good state: the step takes 1 sub-step
    o.fmu.freeFMUstate(good)
    o.fmu.doStep(0.0, 1e-3)
    assert snapshot(o).time == 1e-3


def test_machine_state_17_cannot_open_the_parameters(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.deSerializeFMUstate, corrupted(o, "state", 17)) == ERROR
    assert "state field state = 17 is not a machine state" in errors(o.log)[-1]
    assert refused(o.fmu.setReal, [o.vr["L"]], [0.3]) == ERROR
    assert errors(o.log)[-1] == "fmi2SetReal: illegal call in state error"
    assert o.get("L") == [PUMA560.tool_length]


def test_co_simulation_state_past_its_stop_time_is_refused(open_fmu) -> None:
    o = open_fmu("cs")
    o.fmu.setupExperiment(startTime=0.0, stopTime=1.0)
    o.fmu.enterInitializationMode()
    o.fmu.exitInitializationMode()
    assert refused(o.fmu.deSerializeFMUstate, corrupted(o, "time", 2.0)) == ERROR
    assert errors(o.log)[-1] == ("fmi2DeSerializeFMUstate: state field time = 2 is past "
                                  "stopTime = 1")


@pytest.mark.parametrize(("source", "target"), [("cs", "me"), ("me", "cs")])
def test_fmu_state_of_the_other_type_is_refused(open_fmu, source: str, target: str) -> None:
    a, b = open_fmu(source, "a").start(), open_fmu(target, "b").start()
    names = {"cs": "Co-Simulation", "me": "Model Exchange"}
    state = a.fmu.getFMUstate()
    before = snapshot(b)
    assert refused(b.fmu.setFMUstate, state) == ERROR
    assert errors(b.log)[-1] == (
        f"fmi2SetFMUstate: state field type = {int(source == 'cs')}: a state of a "
        f"{names[source]} instance, this is a {names[target]} instance")
    unchanged_but_in_error(b, before)  # not in stepComplete or continuousTimeMode
    data = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    b.fmu.reset()
    assert refused(b.fmu.deSerializeFMUstate, data) == ERROR
    assert "a state of a " + names[source] in errors(b.log)[-1]


# ----------------------------------------------------------- sub-steps bounded (issue 13)

def test_huge_step_is_refused_before_the_sub_step_count_overflows(open_fmu) -> None:
    o = open_fmu("cs").start({"q0[1]": 0.3})
    before = snapshot(o)
    assert refused(o.fmu.doStep, 0.0, 1e16) == ERROR
    assert errors(o.log)[-1] == (
        "fmi2DoStep: communicationStepSize = 1e+16 needs 1e+19 RK4 sub-steps of internal_step "
        "= 0.001, more than the 10000 allowed in one step (MAX_SUBSTEPS): take shorter steps "
        "or a larger internal_step")
    unchanged_but_in_error(o, before)  # neither the state nor the time moved


def test_step_near_the_largest_double_twice(open_fmu) -> None:
    o = open_fmu("cs").start()
    assert refused(o.fmu.doStep, 0.0, 1.7e308) == ERROR
    assert "needs inf RK4 sub-steps" in errors(o.log)[-1]
    assert refused(o.fmu.doStep, 0.0, 1.7e308) == ERROR
    assert errors(o.log)[-1] == "fmi2DoStep: illegal call in state error"
    assert snapshot(o).time == 0.0


def test_step_whose_end_time_is_not_finite(open_fmu) -> None:
    o = open_fmu("cs")
    o.fmu.setupExperiment(startTime=1.7e308)
    o.fmu.enterInitializationMode()
    o.fmu.exitInitializationMode()
    assert refused(o.fmu.doStep, 1.7e308, 1.7e308) == ERROR
    assert errors(o.log)[-1] == ("fmi2DoStep: the step to t + h = inf would make the time "
                                  "non-finite")
    assert snapshot(o).time == 1.7e308


def test_step_needing_more_than_max_substeps(open_fmu) -> None:
    o = open_fmu("cs").start()
    o.fmu.doStep(0.0, 10.0)  # 10 s / 1 ms: exactly MAX_SUBSTEPS = 10000
    assert refused(o.fmu.doStep, 10.0, 100.0) == ERROR  # 1e5 sub-steps
    assert errors(o.log)[-1].startswith(
        "fmi2DoStep: communicationStepSize = 100 needs 1e+05 RK4 sub-steps of internal_step = "
        "0.001, more than the 10000 allowed")
    assert snapshot(o).time == 10.0


# ------------------------------------------------- calls of the other interface (issue 13)

EVENT_INFO = c_int * 8  # fmi2EventInfo: five fmi2Booleans and a double, padded
STATES = [POINTER(c_double), c_size_t]


def states(o) -> list:
    """An array of the instance's 2n states and its size."""
    return [(c_double * (2 * o.n))(), 2 * o.n]


# Each call: its argument types after the instance, and its arguments for an instance o.
ME_ONLY = {
    "fmi2SetTime": ([c_double], lambda o: [0.0]),
    "fmi2SetContinuousStates": (STATES, states),
    "fmi2GetDerivatives": (STATES, states),
    "fmi2GetContinuousStates": (STATES, states),
    "fmi2GetNominalsOfContinuousStates": (STATES, states),
    "fmi2GetEventIndicators": ([POINTER(c_double), c_size_t], lambda o: [None, 0]),
    "fmi2EnterEventMode": ([], lambda o: []),
    "fmi2NewDiscreteStates": ([POINTER(c_int)], lambda o: [EVENT_INFO()]),
    "fmi2EnterContinuousTimeMode": ([], lambda o: []),
    "fmi2CompletedIntegratorStep": ([c_int, POINTER(c_int), POINTER(c_int)],
                                    lambda o: [1, pointer(c_int()), pointer(c_int())]),
}
VR_ORDER_VALUE = [POINTER(c_uint), c_size_t, POINTER(c_int), POINTER(c_double)]
CS_ONLY = {
    "fmi2DoStep": ([c_double, c_double, c_int], lambda o: [0.0, 1e-3, 1]),
    "fmi2CancelStep": ([], lambda o: []),
    "fmi2GetStatus": ([c_int, POINTER(c_int)], lambda o: [0, pointer(c_int())]),
    "fmi2GetRealStatus": ([c_int, POINTER(c_double)], lambda o: [2, pointer(c_double())]),
    "fmi2GetIntegerStatus": ([c_int, POINTER(c_int)], lambda o: [0, pointer(c_int())]),
    "fmi2GetBooleanStatus": ([c_int, POINTER(c_int)], lambda o: [3, pointer(c_int())]),
    "fmi2GetStringStatus": ([c_int, POINTER(c_char_p)], lambda o: [0, pointer(c_char_p())]),
    "fmi2SetRealInputDerivatives": (VR_ORDER_VALUE, lambda o: [
        (c_uint * 1)(o.vr["tau[1]"]), 1, (c_int * 1)(1), (c_double * 1)(0.5)]),
    "fmi2GetRealOutputDerivatives": (VR_ORDER_VALUE, lambda o: [
        (c_uint * 1)(o.vr["x[1]"]), 1, (c_int * 1)(1), (c_double * 1)()]),
}


def raw_call(o, name: str, argtypes: list, args: list) -> int:
    """An FMI call through its own function object (fmpy's may lack the argtypes)."""
    f = o.fmu.dll[name]
    f.argtypes, f.restype = [c_void_p, *argtypes], c_int
    return f(o.fmu.component, *args)


@pytest.mark.parametrize("name", list(ME_ONLY))
def test_model_exchange_call_on_a_co_simulation_instance(open_fmu, name: str) -> None:
    o = open_fmu("cs").start()
    before = snapshot(o)
    argtypes, args = ME_ONLY[name]
    assert raw_call(o, name, argtypes, args(o)) == ERROR
    assert errors(o.log)[-1] == f"{name}: not a Model Exchange instance"
    unchanged_but_in_error(o, before)


@pytest.mark.parametrize("name", list(CS_ONLY))
def test_co_simulation_call_on_a_model_exchange_instance(open_fmu, name: str) -> None:
    o = open_fmu("me").start()
    o.fmu.enterContinuousTimeMode()
    before = snapshot(o)
    argtypes, args = CS_ONLY[name]
    assert raw_call(o, name, argtypes, args(o)) == ERROR
    assert errors(o.log)[-1] == f"{name}: not a Co-Simulation instance"
    unchanged_but_in_error(o, before)


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_directional_derivative_where_the_standard_allows_it(open_fmu, kind: str) -> None:
    o = open_fmu(kind)
    unknown, known = [o.vr["der(qd[1])"]], [o.vr["tau[1]"]]
    assert refused(o.fmu.getDirectionalDerivative, unknown, known, [1.0]) == ERROR
    assert errors(o.log)[-1] == ("fmi2GetDirectionalDerivative: illegal call in state "
                                  "instantiated")
    o.fmu.reset()
    o.fmu.setupExperiment(startTime=0.0)
    o.fmu.enterInitializationMode()
    values = [o.fmu.getDirectionalDerivative(unknown, known, [1.0])]  # initializationMode
    o.fmu.exitInitializationMode()
    values.append(o.fmu.getDirectionalDerivative(unknown, known, [1.0]))  # event/stepComplete
    if kind == "me":
        o.fmu.enterContinuousTimeMode()
        values.append(o.fmu.getDirectionalDerivative(unknown, known, [1.0]))
    o.fmu.terminate()
    values.append(o.fmu.getDirectionalDerivative(unknown, known, [1.0]))  # terminated
    assert all(v == values[0] and v[0] > 0 for v in values)


# ------------------------------------------------ freed instances and states (issue 13)

def test_second_free_instance_is_ignored(open_fmu) -> None:
    o = open_fmu("cs").start()
    free_instance = o.fmu.dll["fmi2FreeInstance"]
    free_instance.argtypes, free_instance.restype = [c_void_p], None
    free_instance(o.fmu.component)
    o.log.messages.clear()
    free_instance(o.fmu.component)  # freed: found in no registry, so nothing is read
    assert raw_call(o, "fmi2Reset", [], []) == ERROR  # a call on the freed instance
    assert o.log.messages == []  # its logger and environment may be gone: nothing logged
    # (the fixture frees it a third time)


def test_set_fmu_state_with_a_freed_state_is_refused(open_fmu) -> None:
    o = open_fmu("cs").start()
    state = o.fmu.getFMUstate()
    stale = c_void_p(state.value)
    o.fmu.freeFMUstate(state)
    assert state.value is None
    before = snapshot(o)
    assert refused(o.fmu.setFMUstate, stale) == ERROR
    assert errors(o.log)[-1] == (
        f"fmi2SetFMUstate: FMUstate = {hex(stale.value)} is not a live FMU state of this FMU "
        "(already freed, or not made by fmi2GetFMUstate or fmi2DeSerializeFMUstate)")
    unchanged_but_in_error(o, before)
    o.fmu.reset()
    assert refused(o.fmu.freeFMUstate, stale) == ERROR  # a second free of the state
    assert errors(o.log)[-1].startswith(f"fmi2FreeFMUstate: *FMUstate = {hex(stale.value)} "
                                         "is not a live FMU state")
    o.fmu.reset()
    never_ours = create_string_buffer(sizeof(fmu_snapshot(o.fmu.unzipDirectory)))
    assert refused(o.fmu.setFMUstate, c_void_p(addressof(never_ours))) == ERROR
    assert "is not a live FMU state" in errors(o.log)[-1]
