"""FMI 3.0: the plant and a controller as FMI 3.0 FMUs (fmu/c/fmi3Functions.c over the
layer's core), against their FMI 2.0 twins, in fmpy, fmusim and OMSimulator."""

from __future__ import annotations

import math
import struct
import subprocess
from ctypes import byref, c_bool, c_double, c_int32, c_size_t, c_uint8, c_uint32, c_void_p
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu
from test_controller_fmu import EXAMPLES, TOLERANCE, _mat, _q_error, _tool
from test_fmu_symbols import assert_exports_its_api_only

from selfmotion.cosim.config import load_config

START = {"q0[1]": 0.3, "q0[2]": -0.5, "qd0[3]": 1.0}
"""The start parameters of the states (fmu/contract.py `starts`)."""
"""A start away from rest, for the plant alone."""


def test_fmpy_validates_them(plant3: Path, loop3: dict[str, Path]) -> None:
    for fmu in (plant3, loop3["plant"], loop3["controller"]):
        assert validate_fmu(str(fmu)) == [], fmu
    md = read_model_description(str(plant3))
    assert md.fmiVersion == "3.0" and md.modelExchange and md.coSimulation
    vrs = [v.valueReference for v in md.modelVariables]
    assert len(set(vrs)) == len(vrs)  # unique across types
    assert next(v for v in md.modelVariables if v.name == "time").causality == "independent"


def test_their_binaries_export_fmi3_functions_only(plant3: Path, loop3: dict[str, Path],
                                                  tmp_path: Path) -> None:
    for kind, fmu in (("plant", plant3), ("controller", loop3["controller"])):
        assert_exports_its_api_only(fmu, 3, tmp_path / kind)


def test_the_plant_is_its_fmi2_twin(plant3: Path, fmu_path: Path) -> None:
    """Co-Simulation to the bit; Model Exchange under the same solver to round-off."""
    names = ["q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]", "x[1]", "x[2]"]
    for kind, tol in (("CoSimulation", 0.0), ("ModelExchange", 1e-12)):
        runs = [simulate_fmu(str(f), fmi_type=kind, stop_time=0.5, output_interval=1e-3,
                             start_values=START, output=names) for f in (plant3, fmu_path)]
        assert len(runs[0]) == len(runs[1]) == 501
        for name in names:
            np.testing.assert_allclose(runs[0][name], runs[1][name], rtol=0, atol=tol,
                                       err_msg=f"{kind} {name}")


def test_bad_calls_are_refused_and_logged(plant3: Path, tmp_path: Path) -> None:
    md = read_model_description(str(plant3))
    folder = extract(str(plant3), str(tmp_path / "unzipped"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages: list[str] = []
    everything: list[str] = []

    def log(env, status, category, message) -> None:  # noqa: ANN001
        messages.append(message.decode())
        everything.append(message.decode())

    fmu = FMU3Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
    fmu.instantiate(logMessage=log)
    try:
        time_only = (c_uint32 * 1)(vr["time"])
        assert fmu.dll.fmi3GetFloat64(fmu.component, time_only, c_size_t(1), (c_double * 1)(),
                                      c_size_t(1)) == 3  # not before initialization
        assert any("illegal call in state instantiated" in m for m in messages), messages
        fmu.reset()
        fmu.enterInitializationMode(startTime=0.0)
        refused = (c_uint32 * 2)(vr["tau[1]"], vr["time"])  # a refused set sets nothing
        assert fmu.dll.fmi3SetFloat64(fmu.component, refused, c_size_t(2),
                                      (c_double * 2)(5.0, 1.0), c_size_t(2)) == 3
        assert fmu.getFloat64([vr["tau[1]"]]) == [0.0]  # (in the error state)
        fmu.reset()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        assert fmu.getFloat64([vr["time"], vr["q[1]"]]) == [0.0, 0.0]
        fmu.doStep(0.0, 0.1)
        assert fmu.getFloat64([vr["q[2]"], vr["time"]])[1] == pytest.approx(0.1)
        assert fmu.getBoolean([vr["rotor_inertia"]]) == [True]
        dll = fmu.dll
        cases = [
            (lambda: dll.fmi3GetInt32(fmu.component, (c_uint32 * 1)(vr["q[1]"]), c_size_t(1),
                                      (c_int32 * 1)(), c_size_t(1)), "no Int32 variables"),
            (lambda: dll.fmi3GetFloat64(fmu.component, (c_uint32 * 1)(vr["q[1]"]),
                                        c_size_t(1), (c_double * 2)(), c_size_t(2)),
             "nValues = 2 for 1 value references"),
            (lambda: dll.fmi3EnterConfigurationMode(fmu.component), "no structural parameters"),
            (lambda: dll.fmi3EnterStepMode(fmu.component), "hasEventMode is false"),
            (lambda: dll.fmi3GetFloat64(fmu.component, (c_uint32 * 1)(0), c_size_t(1),
                                        (c_double * 1)(), c_size_t(1)), "unknown value"),
        ]
        for call, message in cases:  # raw calls: their status, 3 = fmi3Error
            messages.clear()
            assert call() == 3, message
            assert any(message in m for m in messages), messages
            fmu.reset()
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
    finally:
        fmu.freeInstance()
    model = FMU3Model(guid=md.guid, unzipDirectory=folder,
                      modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    model.instantiate(logMessage=log)
    try:
        model.enterInitializationMode(startTime=0.0)
        model.exitInitializationMode()
        model.enterContinuousTimeMode()
        dx = model.getDirectionalDerivative([vr["der(qd[1])"]], [vr["tau[1]"]], [1.0])
        assert dx[0] > 0  # torque accelerates its own joint
    finally:
        model.freeInstance()
    assert everything and not [m for m in everything if "fmi2" in m]  # FMI 3.0's terms only


def test_messages_name_the_fmi3_functions(plant3: Path, tmp_path: Path) -> None:
    """An FMI 3.0 refusal names the FMI 3.0 function, its arguments, value references as the
    caller gave them and FMI 3.0's states; no message names anything of FMI 2.0."""
    md = read_model_description(str(plant3))
    folder = extract(str(plant3), str(tmp_path / "unzipped"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages: list[str] = []
    everything: list[str] = []

    def log(env, status, category, message) -> None:  # noqa: ANN001
        messages.append(message.decode())
        everything.append(message.decode())

    wrong = FMU3Slave(guid="{0}", unzipDirectory=folder,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="wrong")
    with pytest.raises(Exception, match="instantiate"):
        wrong.instantiate(logMessage=log)
    wrong.freeLibrary()
    assert messages[-1] == (f'fmi3InstantiateCoSimulation: instantiationToken "{{0}}" does '
                            f'not match this FMU\'s "{md.guid}"')
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="three")
    fmu.instantiate(logMessage=log)
    dll, c = fmu.dll, fmu.component

    def one(name: str | int) -> c_uint32 * 1:
        return (c_uint32 * 1)(vr[name] if isinstance(name, str) else name)

    def get(vrs) -> int:  # noqa: ANN001
        return dll.fmi3GetFloat64(c, vrs, c_size_t(1), (c_double * 1)(), c_size_t(1))

    def set_(vrs, value: float) -> int:  # noqa: ANN001
        return dll.fmi3SetFloat64(c, vrs, c_size_t(1), (c_double * 1)(value), c_size_t(1))

    def refused(status: int, expected: str) -> None:
        assert status == 3, expected
        assert messages[-1] == expected
        messages.clear()
        fmu.reset()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()

    try:
        fmu.enterInitializationMode(startTime=0.0)
        refused(dll.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0),
                "fmi3EnterInitializationMode: illegal call in state initializationMode")
        refused(dll.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0),
                "fmi3EnterInitializationMode: illegal call in state stepMode")
        boolean = vr["rotor_inertia"]
        refused(get(one(boolean)), f"fmi3GetFloat64: value reference {boolean} is not of type "
                "Float64")
        refused(get(one(4242)), "fmi3GetFloat64: unknown value reference 4242")
        refused(get(one(0)), "fmi3GetFloat64: unknown value reference 0")
        refused(dll.fmi3GetBoolean(c, one("q[1]"), c_size_t(1), (c_bool * 1)(), c_size_t(1)),
                f"fmi3GetBoolean: value reference {vr['q[1]']} is not of type Boolean")
        refused(set_(one("L"), 0.3), f"fmi3SetFloat64: L (vr {vr['L']}) can only be set before "
                "fmi3ExitInitializationMode")
        refused(set_(one("time"), 1.0), f"fmi3SetFloat64: time (vr {vr['time']}) is the "
                "independent variable and cannot be set")
        refused(set_(one("tau[2]"), math.nan), f"fmi3SetFloat64: tau[2] (vr {vr['tau[2]']}) = "
                "nan is not finite")
        refused(dll.fmi3GetContinuousStateDerivatives(c, (c_double * 6)(), c_size_t(6)),
                "fmi3GetContinuousStateDerivatives: not a Model Exchange instance")
        refused(fmu.dll.fmi3DoStep(c, 0.5, 1e-3, True, byref(c_bool()), byref(c_bool()),
                                   byref(c_bool()), byref(c_double())),
                "fmi3DoStep: currentCommunicationPoint = 0.5 does not match the FMU's time 0")
        state = fmu.getFMUState()
        data = bytearray(fmu.serializeFMUState(state))
        stale = c_void_p(state.value)
        fmu.freeFMUState(state)
        refused(dll.fmi3SetFMUState(c, stale),
                f"fmi3SetFMUState: FMUState = {hex(stale.value)} is not a live FMU state of "
                "this FMU (already freed, or not made by fmi3GetFMUState or "
                "fmi3DeserializeFMUState)")
        data[8:12] = struct.pack("i", 7)  # the field `type`
        refused(dll.fmi3DeserializeFMUState(c, (c_uint8 * len(data))(*data), c_size_t(len(data)),
                                            byref(c_void_p())),
                "fmi3DeserializeFMUState: state field type = 7 is not Model Exchange (0) or "
                "Co-Simulation (1)")
    finally:
        fmu.freeInstance()
    assert everything and not [m for m in everything if "fmi2" in m]


def _fmusim_ok() -> bool:
    tool = _tool("fmusim")
    return tool is not None and subprocess.run([str(tool), "--help"],
                                               capture_output=True).returncode != 127


@pytest.mark.skipif(not _fmusim_ok(), reason="fmusim is not on this machine or cannot start")
def test_fmusim_runs_them_as_their_fmi2_twins(plant3: Path, fmu_path: Path,
                                             loop3: dict[str, Path], tmp_path: Path) -> None:
    runs = {}
    for label, fmu, kind in (("cs3", plant3, ["cs"]), ("cs2", fmu_path, ["cs"]),
                             ("me3", plant3, ["me", "--solver", "cvode"])):
        out = tmp_path / f"{label}.csv"
        done = subprocess.run([str(_tool("fmusim")), "--interface-type", *kind,
                               "--stop-time", "0.5", "--output-interval", "1e-3",
                               "--output-file", str(out), str(fmu)],
                              capture_output=True, text=True, timeout=300)
        log = done.stdout + done.stderr
        assert done.returncode == 0 and "[Error]" not in log and "[Warning]" not in log, log
        runs[label] = np.genfromtxt(out, delimiter=",", names=True)
    assert len(runs["cs3"]) == len(runs["me3"]) == 501
    for name in runs["cs2"].dtype.names:
        np.testing.assert_array_equal(runs["cs3"][name], runs["cs2"][name], err_msg=name)
    done = subprocess.run([str(_tool("fmusim")), "--interface-type", "cs", "--stop-time",
                           "0.1", "--output-interval", "1e-3", "--output-file",
                           str(tmp_path / "controller.csv"), str(loop3["controller"])],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "[Error]" not in done.stdout + done.stderr, done.stdout


@pytest.mark.skipif(_tool("OMSimulator") is None, reason="OMSimulator is not on this machine")
def test_omsimulator_runs_the_fmi3_loop(loop3: dict[str, Path], fmu_path: Path,
                                        tmp_path: Path) -> None:
    from selfmotion.cosim.run.master import run

    native = tmp_path / "native"
    run(load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml",
                    [f"fmu.path={fmu_path}", "output.plots=false"]), native, log=lambda m: None)
    reference = np.genfromtxt(native / "results.csv", delimiter=",", names=True)
    done = subprocess.run([str(_tool("OMSimulator")), str(loop3["ssp"]), "--mode=cs",
                           "--stopTime=2", f"--tempDir={tmp_path}",
                           f"--resultFile={tmp_path / 'r.mat'}"], capture_output=True,
                          text=True, cwd=tmp_path, timeout=300)
    problems = [line for line in done.stdout.splitlines()
                if line.startswith(("error", "warning")) and "schema" not in line]
    assert done.returncode == 0 and not problems, done.stdout
    assert _q_error(_mat(tmp_path / "r.mat"), reference) <= TOLERANCE


def test_the_master_runs_the_fmi3_loop(loop3: dict[str, Path], fmu_path: Path,
                                       tmp_path: Path) -> None:
    """`selfmotion run X.ssp` of FMI 3.0 FMUs: the native results, to the bit."""
    from selfmotion.cosim.cli import main
    from selfmotion.cosim.run.master import run

    run(load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml",
                    [f"fmu.path={fmu_path}", "output.plots=false"]), tmp_path / "native",
        log=lambda m: None)
    assert main(["run", str(loop3["ssp"]), "--out", str(tmp_path / "ssp"), "--quiet",
                 "--set", "output.plots=false"]) == 0
    rows = [np.genfromtxt(tmp_path / folder / "results.csv", delimiter=",", names=True)
            for folder in ("native", "ssp")]
    for name in ("q1", "q2", "q3", "tau1", "y"):
        np.testing.assert_array_equal(rows[1][name], rows[0][name], err_msg=name)
