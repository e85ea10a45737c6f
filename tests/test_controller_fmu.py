"""The controllers as FMUs, the loop as an SSP (docs/fmu.md, "The controller FMUs").

The examples are exported once per session (the extended Jacobian, gradient projection,
pseudo-inverse, the QP with OSQP inside); the FMUs are checked against the master's own
compiled law, in fmpy, in the FMU Compliance Checker and fmusim, and the SSP in
OMSimulator (command line and its Python API, in a process with no selfmotion import)
against the native run.
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import subprocess
import sys
import textwrap
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssv
from fmpy.validation import validate_fmu

from selfmotion.cosim.cli import main
from selfmotion.cosim.config import ConfigError, load_config
from selfmotion.cosim.exchange.export import export
from selfmotion.cosim.run.master import prepare, run
from selfmotion.fmu.fmi import FMILog

from conftest import Opened, errors

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
TOOLS = ROOT.parent / "shared" / "tools" / "fmi-tools"
EXPORTED = {"extended-jacobian": "paper_fig5_extended_jacobian.toml",
            "gradient-projection": "paper_gradient_projection.toml",
            "pseudo-inverse": "paper_fig2_pinv.toml",
            "qp": "qp_osqp.toml"}
TOLERANCE = 1e-9
"""rad: the issue's agreement of q between the tools and the native run."""


def _quiet(message: str) -> None:
    """No log."""


@pytest.fixture(scope="session", params=list(EXPORTED))
def exported(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
             fmu_path: Path) -> tuple[str, dict[str, Path]]:
    """An example's loop exported: (its config file, {plant, controller, ssp})."""
    config = EXAMPLES / EXPORTED[request.param]
    cfg = load_config(config, [f"fmu.path={fmu_path}"])
    return str(config), export(cfg, tmp_path_factory.mktemp(request.param), log=_quiet)


@pytest.fixture(scope="session")
def native(tmp_path_factory: pytest.TempPathFactory, fmu_path: Path) -> dict:
    """results.csv of each exported example run natively, by config file (and its
    summary.json, by config file + ":summary")."""
    found = {}
    for name in EXPORTED.values():
        out = tmp_path_factory.mktemp("native")
        run(load_config(EXAMPLES / name, [f"fmu.path={fmu_path}", "output.plots=false"]),
            out, log=_quiet)
        found[str(EXAMPLES / name)] = np.genfromtxt(out / "results.csv", delimiter=",",
                                                    names=True)
        found[str(EXAMPLES / name) + ":summary"] = json.loads((out / "summary.json").read_text())
    return found


def _columns(rows: np.ndarray, prefix: str, n: int = 3) -> np.ndarray:
    return np.column_stack([rows[f"{prefix}{i + 1}"] for i in range(n)])


def test_the_fmu_is_valid_and_has_the_task_as_parameters(
        exported: tuple[str, dict[str, Path]]) -> None:
    controller = exported[1]["controller"]
    assert validate_fmu(str(controller)) == []
    md = read_model_description(str(controller))
    qp = load_config(exported[0]).controller.type == "qp"
    assert md.modelExchange is None
    assert md.coSimulation.providesDirectionalDerivative is not qp  # the QP's is not smooth
    assert md.coSimulation.canGetAndSetFMUstate is not qp  # the QP remembers
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "input"] == \
        ["q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]"]
    assert [v.name for v in md.modelVariables if v.causality == "output"][:3] == \
        ["tau[1]", "tau[2]", "tau[3]"]
    cfg = load_config(exported[0])
    parameters = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    plan = {name for name in parameters if name.startswith("plan.")}  # the QP's plan
    assert all(v.variability == "tunable" for name, v in parameters.items() if name not in plan)
    assert all(parameters[name].variability == "fixed" for name in plan)
    assert bool(plan) == (qp and load_config(exported[0]).qp.null_space_objective)
    assert float(parameters["controller.kp"].start) == cfg.controller.kp
    assert float(parameters["controller.kv"].start) == cfg.controller.damping
    assert float(parameters["trajectory.radius"].start) == cfg.trajectory.radius
    if cfg.controller.type != "pseudo-inverse":  # the laws that read the zones
        assert float(parameters["obstacles[1].center[2]"].start) == cfg.obstacles[0].center[1]
        assert float(parameters["virtual_obstacle.safety_distance"].start) == \
            cfg.virtual_obstacle.safety_distance
    assert not any(v.variability == "constant" for v in md.modelVariables)
    tau = [md.modelVariables.index(by_name[f"tau[{i}]"]) for i in (1, 2, 3)]
    depends = {u.variable.name: [d.name for d in u.dependencies]
               for u in md.outputs if md.modelVariables.index(u.variable) in tau}
    assert depends["tau[1]"] == ["q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]"]


def test_the_fmu_is_the_masters_law(exported: tuple[str, dict[str, Path]], fmu_path: Path,
                                    tmp_path: Path) -> None:
    """At random states and times, τ and the diagnostics equal the master's compiled law
    to the bit (the QP's: the same sequence of programs, warm-started alike, but its solve
    time), and the directional derivatives its central differences."""
    config, files = exported
    setup = prepare(load_config(config, [f"fmu.path={fmu_path}"]), log=_quiet)
    law = setup.controller
    law.reset()
    timed = [i for i, name in enumerate(law.diagnostic_names) if name == "qp_solve_us"]
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(files["controller"]) as z:
        z.extractall(folder)
    fmu = Opened(folder, "cs").start()
    names = ["tau[1]", "tau[2]", "tau[3]", *law.diagnostic_names]
    rng = np.random.default_rng(7)
    t = 0.0
    try:
        for _ in range(20):
            scale = 0.02 if timed else 0.2  # the QP: near its start, warm starts that work
            q, qd = setup.q0 + rng.normal(0, scale, 3), rng.normal(0, 5 * scale, 3)
            fmu.fmu.setReal([fmu.vr[f"q[{i + 1}]"] for i in range(3)], list(q))
            fmu.fmu.setReal([fmu.vr[f"qd[{i + 1}]"] for i in range(3)], list(qd))
            got = np.array(fmu.get(*names))
            expected = np.r_[law.torque(t, q, qd), law.diagnostics()]
            for i in timed:
                got[3 + i] = expected[3 + i]
            if timed:  # the QP: τ = A q̈ + Q summed in the same order in C and in numpy
                np.testing.assert_array_equal(got, expected)
                step = float(rng.uniform(0.001, 0.01))  # and no directional derivatives
                fmu.fmu.doStep(t, step)
                t += step
                continue
            np.testing.assert_array_equal(got, expected)
            e = 1e-6
            seed = np.zeros(6)
            seed[2] = 1.0
            dd = fmu.fmu.getDirectionalDerivative(
                [fmu.vr[n] for n in names[:3]], [fmu.vr[f"q[{i + 1}]"] for i in range(3)] +
                [fmu.vr[f"qd[{i + 1}]"] for i in range(3)], list(seed))
            fd = (law.torque(t, q + [0, 0, e], qd) - law.torque(t, q - [0, 0, e], qd)) / (2 * e)
            np.testing.assert_allclose(dd, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)))
            step = float(rng.uniform(0.01, 0.2))
            fmu.fmu.doStep(t, step)
            t += step
    finally:
        fmu.close()


def test_bad_calls_are_refused_and_logged(exported: tuple[str, dict[str, Path]],
                                          tmp_path: Path) -> None:
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(exported[1]["controller"]) as z:
        z.extractall(folder)
    log = FMILog()
    with pytest.raises(Exception, match="instantiate"):
        Opened(folder, "me", log=log)
    assert any("Co-Simulation FMU only" in m for m in errors(log)), errors(log)
    cases = [
        (lambda f: f.fmu.setReal([f.vr["tau[1]"]], [1.0]), "calculated by the FMU"),
        (lambda f: f.fmu.setReal([f.vr["controller.kp"]], [-1.0]), "outside"),
        (lambda f: f.fmu.doStep(0.0, -1e-3), "communicationStepSize"),
        (lambda f: f.fmu.doStep(0.5, 1e-3), "does not match the FMU's time"),
        (lambda f: f.fmu.setReal([10_000], [1.0]), "unknown value reference"),
    ]
    for call, message in cases:
        fmu = Opened(folder, "cs").start()
        try:
            with pytest.raises(Exception):  # noqa: B017 - fmpy raises Exception on fmi2Error
                call(fmu)
            assert any(message in m for m in errors(fmu.log)), errors(fmu.log)
        finally:
            fmu.close()
    fmu = Opened(folder, "cs").start()
    try:
        assert fmu.get("controller.kp") == [load_config(exported[0]).controller.kp]
        fmu.fmu.doStep(0.0, 0.25)
        if load_config(exported[0]).controller.type == "qp":  # it remembers: no FMU state,
            with pytest.raises(Exception):  # noqa: B017 - and one instance at a time
                fmu.fmu.getFMUstate()
            assert any("canGetAndSetFMUstate is false" in m for m in errors(fmu.log))
            log = FMILog()
            with pytest.raises(Exception, match="instantiate"):
                Opened(folder, "cs", "second", log=log)
            assert any("one instance at a time" in m for m in errors(log)), errors(log)
            return
        held = fmu.get("tau[1]", "tau[2]", "tau[3]")  # the sample of t = 0, held
        state = fmu.fmu.serializeFMUstate(fmu.fmu.getFMUstate())  # saved, restored
        fmu.fmu.doStep(0.25, 0.25)
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(state))
        assert fmu.get("tau[1]", "tau[2]", "tau[3]") == held  # the sample comes back too
        fmu.fmu.doStep(0.25, 0.1)  # back at t = 0.25: this step starts there
    finally:
        fmu.close()


def test_run_of_the_ssp_is_the_native_run(exported: tuple[str, dict[str, Path]],
                                          native: dict,
                                          tmp_path: Path) -> None:
    """`selfmotion run X.ssp`: the controller FMU in the master's loop, from the SSP's
    parameters, step and stop time, gives the native results and summary."""
    config, files = exported
    status = main(["run", str(files["ssp"]), "--out", str(tmp_path), "--quiet",
                   "--set", "output.plots=false"])
    rows = np.genfromtxt(tmp_path / "results.csv", delimiter=",", names=True)
    reference = native[config]
    assert rows.shape == reference.shape
    assert np.max(np.abs(_columns(rows, "q") - _columns(reference, "q"))) <= TOLERANCE
    summary = json.loads((tmp_path / "summary.json").read_text())
    qp = load_config(config).controller.type == "qp"
    assert summary["controller"] == "fmu" and summary["controller_linearisation"] == \
        ("finite differences" if qp else "directional derivatives")
    assert summary["controller_fmu_exported_from"] == load_config(config).controller.type
    expected = native[config + ":summary"]
    assert status == (0 if expected["verdict"]["pass"] else 5)  # Fig. 2 fails, as it should
    assert summary["verdict"] == expected["verdict"]
    for key in ("max_tracking_error_m", "min_clearance_m", "peak_torque_Nm"):
        assert summary[key] == pytest.approx(expected[key], rel=1e-9, abs=1e-12), key
    if qp:  # its figures, from the diagnostics of the FMU
        assert summary["qp"]["max_iterations"] == expected["qp"]["max_iterations"]
        assert summary["qp"]["infeasible_steps"] == expected["qp"]["infeasible_steps"]
    assert summary["stability"]["stable"] == expected["stability"]["stable"]
    # The QP's FMU has no derivatives: central differences of its answers, each within
    # OSQP's tolerance (1e-7), where the native QP differentiates its program on its
    # active set (docs/stability.md): 7e-5 apart here.
    assert summary["stability"]["spectral_radius"] == pytest.approx(
        expected["stability"]["spectral_radius"], rel=2e-4 if qp else 1e-6)


def test_a_parameter_set_between_steps_is_the_laws_for_that_config(
        exported: tuple[str, dict[str, Path]], fmu_path: Path, tmp_path: Path) -> None:
    """The task's numbers are tunable: kp and an obstacle's centre set between steps give
    the master's law for the config with those values, to the bit (the QP: kp alone, its
    planned self-motion is the exported task's; τ to its solver's tolerance, its programs
    warm-started from the step before)."""
    config, files = exported
    qp = load_config(config).controller.type in ("qp", "pseudo-inverse")  # zones: not these
    changed = ["controller.kp=9000", *([] if qp else ["obstacles.0.center=[0.2274,0.1163]"])]
    kv = 9000 ** 0.5  # the config's default Kv = √Kp; the FMU's controller.kv is its own
    law = prepare(load_config(config, [f"fmu.path={fmu_path}", *changed]), log=_quiet).controller
    law.reset()
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(files["controller"]) as z:
        z.extractall(folder)
    fmu = Opened(folder, "cs").start()
    try:
        fmu.fmu.doStep(0.0, 0.3)
        names = ("controller.kp", "controller.kv", "obstacles[1].center[1]",
                 "obstacles[1].center[2]")
        fmu.fmu.setReal([fmu.vr[name] for name in names[:2 if qp else 4]],
                        [9000.0, kv, 0.2274, 0.1163][:2 if qp else 4])
        q, qd = np.array([0.15, 0.02, 1.33]), np.array([0.1, -0.2, 0.3])
        fmu.fmu.setReal([fmu.vr[f"q[{i + 1}]"] for i in range(3)], list(q))
        fmu.fmu.setReal([fmu.vr[f"qd[{i + 1}]"] for i in range(3)], list(qd))
        got = np.array(fmu.get("tau[1]", "tau[2]", "tau[3]"))
    finally:
        fmu.close()
    expected = law.torque(0.3, q, qd)
    if load_config(config).controller.type == "qp":
        np.testing.assert_allclose(got, expected, rtol=1e-6)
    else:
        np.testing.assert_array_equal(got, expected)


def test_an_enormous_input_does_not_break_the_qps_next_steps(
        exported: tuple[str, dict[str, Path]], fmu_path: Path, tmp_path: Path) -> None:
    """q[1] = 1e308 poisons OSQP's iterate: that step falls back (the last good q̈), and the
    next starts cold, so steps at normal inputs solve again, in the FMU as in the master."""
    config, files = exported
    if load_config(config).controller.type != "qp":
        pytest.skip("the QP's warm start")
    q0 = prepare(load_config(config, [f"fmu.path={fmu_path}"]), log=_quiet).q0
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(files["controller"]) as z:
        z.extractall(folder)
    fmu = Opened(folder, "cs").start()
    fallback = []
    try:
        t = 0.0
        for q in (q0, q0 + [1e308, 0.0, 0.0], q0, q0, q0):
            fmu.fmu.setReal([fmu.vr[f"q[{i + 1}]"] for i in range(3)], list(q))
            fallback.append(fmu.get("qp_fallback")[0])
            fmu.fmu.doStep(t, 1e-3)
            t += 1e-3
    finally:
        fmu.close()
    assert fallback == [0.0, 1.0, 0.0, 0.0, 0.0]


def _edited(ssp: Path, out: Path, values: dict[str, float]) -> Path:
    """The SSP with these values in its controller's parameter set, as a user edits it."""
    import xml.etree.ElementTree as ET

    from selfmotion.cosim.exchange.ssp import NS

    with zipfile.ZipFile(ssp) as a, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as b:
        for item in a.infolist():
            data = a.read(item.filename)
            if item.filename == "resources/controller.ssv":
                root = ET.fromstring(data)
                for parameter in root.iter(f"{{{NS['ssv']}}}Parameter"):
                    if parameter.get("name") in values:
                        next(iter(parameter)).set("value", repr(values[parameter.get("name")]))
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            b.writestr(item, data)
    return out


def _mat(path: Path) -> dict[str, np.ndarray]:
    """An OMSimulator result (.mat, Dymola's layout), each signal at its last sample of
    each time (a CS result holds each communication point twice)."""
    import scipy.io

    m = scipy.io.loadmat(str(path), chars_as_strings=False)
    names = ["".join(m["name"][:, k]).rstrip() for k in range(m["name"].shape[1])]
    data = m["data_2"]
    t = data[0]
    last = len(t) - 1 - np.unique(t[::-1], return_index=True)[1]
    return {name: np.sign(col) * data[abs(col) - 1][np.sort(last)]
            for name, (table, col) in zip(names, m["dataInfo"][:2].T, strict=True)
            if table in (0, 2)}


def _tool(name: str) -> Path | None:
    path = TOOLS / "bin" / name
    return path if path.is_file() else None


def _q_error(signals: dict[str, np.ndarray], reference: np.ndarray) -> float:
    t = next(v for k, v in signals.items() if k == "time")
    q = np.column_stack([next(v for k, v in signals.items() if k.endswith(f"plant.q[{i}]"))
                         for i in (1, 2, 3)])
    assert t[-1] == pytest.approx(reference["time"][-1])
    return float(np.max(np.abs(np.column_stack(
        [np.interp(reference["time"], t, q[:, i]) for i in range(3)])
        - _columns(reference, "q"))))


@pytest.mark.skipif(_tool("OMSimulator") is None, reason="OMSimulator is not on this machine")
def test_omsimulator_runs_the_ssp_as_it_is(exported: tuple[str, dict[str, Path]],
                                           native: dict,
                                           tmp_path: Path) -> None:
    config, files = exported
    cfg = load_config(config)
    result = subprocess.run([str(_tool("OMSimulator")), str(files["ssp"]), "--mode=cs",
                             f"--stopTime={cfg.duration}", f"--tempDir={tmp_path}",
                             f"--resultFile={tmp_path / 'r.mat'}"],
                            capture_output=True, text=True, cwd=tmp_path, timeout=300)
    problems = [line for line in result.stdout.splitlines()
                if line.startswith(("error", "warning")) and "schema" not in line]
    assert result.returncode == 0 and not problems, result.stdout + result.stderr
    assert _q_error(_mat(tmp_path / "r.mat"), native[config]) <= TOLERANCE


@pytest.mark.skipif(_tool("OMSimulator") is None, reason="OMSimulator is not on this machine")
def test_omsimulator_runs_an_edited_parameter_set_as_the_master_does(
        exported: tuple[str, dict[str, Path]], native: dict, tmp_path: Path) -> None:
    """An obstacle's centre changed in the SSP's controller.ssv: OMSimulator, `selfmotion
    run` of that SSP and the native run of the config with that change (from the SSP's
    start: the start is the exported one, min-h of the exported task) agree to 1e-9 rad.
    Not the QP: its planned self-motion is the exported task's; the pseudo-inverse reads
    no zone: its kp and kv are changed instead."""
    config, files = exported
    cfg = load_config(config)
    if cfg.controller.type == "qp":
        pytest.skip("the QP's planned self-motion is planned at the export")
    edits, change = ({"controller.kp": 9000.0, "controller.kv": 9000 ** 0.5},
                     ["--set", "controller.kp=9000", "--set", f"controller.kv={9000 ** 0.5!r}"]) \
        if cfg.controller.type == "pseudo-inverse" else \
        ({"obstacles[1].center[1]": 0.2274, "obstacles[1].center[2]": 0.1163},
         ["--set", "obstacles.0.center=[0.2274,0.1163]"])
    ssp = _edited(files["ssp"], tmp_path / "edited.ssp", edits)
    result = subprocess.run([str(_tool("OMSimulator")), str(ssp), "--mode=cs",
                             f"--stopTime={cfg.duration}", f"--tempDir={tmp_path}",
                             f"--resultFile={tmp_path / 'r.mat'}"],
                            capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 0 and "error:" not in result.stdout, result.stdout
    with zipfile.ZipFile(files["ssp"]) as z:
        plant = z.read("resources/plant.ssv").decode()
    q0 = [float(plant.split(f'name="q0[{i}]">')[1].split('value="')[1].split('"')[0])
          for i in (1, 2, 3)]
    runs = {}
    for label, args in (("ssp", [str(ssp)]), ("native", [
            config, *change, "--set", f"plant.q0={json.dumps(q0)}", "--set",
            f"fmu.path={json.dumps(str(files['plant']))}"])):
        main(["run", *args, "--out", str(tmp_path / label), "--quiet", "--set",
              "output.plots=false"])
        runs[label] = np.genfromtxt(tmp_path / label / "results.csv", delimiter=",",
                                    names=True)
    assert np.max(np.abs(_columns(runs["ssp"], "q") - _columns(runs["native"], "q"))) \
        <= TOLERANCE
    assert _q_error(_mat(tmp_path / "r.mat"), runs["native"]) <= TOLERANCE
    edited = json.loads((tmp_path / "ssp" / "summary.json").read_text())
    assert edited["max_tracking_error_m"] != \
        native[config + ":summary"]["max_tracking_error_m"]  # the edit took effect


def test_the_laws_inputs_start_where_the_arm_does(exported: tuple[str, dict[str, Path]]
                                                 ) -> None:
    """The controller FMU's inputs q[i] start at the exported start (the plant's q0[i] in
    the SSP), q̇ at 0: a master that evaluates the law before its first exchange (libcosim)
    sees the arm where it is, not at q = 0 (a planar arm's singular straight pose)."""
    _, files = exported
    md = read_model_description(str(files["controller"]))
    with zipfile.ZipFile(files["ssp"]) as z:
        plant = z.read("resources/plant.ssv").decode()
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "input"}
    for i in (1, 2, 3):
        q0 = float(plant.split(f'name="q0[{i}]">')[1].split('value="')[1].split('"')[0])
        assert starts[f"q[{i}]"] == q0 and starts[f"qd[{i}]"] == 0.0 and q0 != 0.0


LIBCOSIM_LOOP = textwrap.dedent("""
    # The SSP in libcosim (libcosimpy), as a user runs it: q of the plant at every step.
    import sys
    import numpy as np
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.WARNING)
    ssp, step, stop, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    execution = CosimExecution.from_ssp_file(ssp, step_size=int(round(step * 1e9)))
    plant = {s.name.decode(): s.index for s in execution.slave_infos()}["plant"]
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows, n = [], sum(f"tau[{i}]" in vr for i in range(1, 100))
    for k in range(1, int(round(stop / step)) + 1):
        execution.step()
        q = observer.last_real_values(plant, [vr[f"q[{i}]"] for i in range(1, n + 1)])
        rows.append([k * step, *q])
    np.savetxt(out, np.array(rows), delimiter=",")
""")


def _libcosim() -> bool:
    return subprocess.run([sys.executable, "-c", "import libcosimpy.CosimExecution"],
                          capture_output=True).returncode == 0


def _jacobi(config: str, fmu_path: Path, out: Path) -> np.ndarray:
    """results.csv of the native run of `config` with Jacobi coupling."""
    run(load_config(config, [f"fmu.path={fmu_path}", "output.plots=false",
                             "cosim.coupling='jacobi'"]), out, log=_quiet)
    return np.genfromtxt(out / "results.csv", delimiter=",", names=True)


@pytest.mark.skipif(not _libcosim(), reason="libcosim (libcosimpy) is not installed")
def test_libcosim_runs_the_ssp_as_the_native_jacobi_run(exported: tuple[str, dict[str, Path]],
                                                       fmu_path: Path, tmp_path: Path) -> None:
    """libcosim's fixed-step master steps every component, then passes the outputs: Jacobi
    (cosim.coupling = "jacobi"); it applies both parameter sets (the start as the plant's
    parameters q0[i]) and agrees with the native Jacobi run to 1e-9 rad, with no warning."""
    config, files = exported
    cfg = load_config(config)
    done = subprocess.run([sys.executable, "-c", LIBCOSIM_LOOP, str(files["ssp"]),
                           str(cfg.cosim.step), str(cfg.duration), str(tmp_path / "q.csv")],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "warning" not in done.stderr.lower(), done.stderr[-3000:]
    q = np.loadtxt(tmp_path / "q.csv", delimiter=",")
    native = _jacobi(config, fmu_path, tmp_path / "native")
    assert len(q) == len(native) - 1
    assert np.max(np.abs(q[:, 1:] - _columns(native, "q")[1:])) <= TOLERANCE


def fmpy_parameters(ssp: Path) -> ParameterSet:
    """The SSP's two parameter sets as one, named as FMPy's `simulate_ssp` expects them
    (the component in front: `plant.q0[1]`, `law.controller.kp`)."""
    parameters = ParameterSet(name="loop")
    for component, source in (("plant", "resources/plant.ssv"),
                              ("law", "resources/controller.ssv")):
        for p in read_ssv(str(ssp), source).parameters:
            parameters.parameters.append(Parameter(
                name=f"{component}.{p.name}", type=p.type,
                value=float(p.value) if p.type == "Real" else p.value == "true"))
    return parameters


def test_fmpy_runs_the_ssp_with_its_parameter_sets(exported: tuple[str, dict[str, Path]],
                                                   tmp_path: Path) -> None:
    """FMPy's `simulate_ssp` reads the SSP (1.0) and applies its parameter sets when given
    them (with the components' names in front, as it expects). Its master differs from
    every other: its connectors start at 0, so the controller's first sample is q = 0, and
    its row k holds the state after the step from t_k. The start it applies is the SSP's:
    its first row is within a step's motion of q0."""
    from fmpy.ssp.simulation import simulate_ssp

    config, files = exported
    cfg = load_config(config)
    rows = simulate_ssp(str(files["ssp"]), stop_time=0.01, step_size=cfg.cosim.step,
                        parameter_set=fmpy_parameters(files["ssp"]))
    with zipfile.ZipFile(files["ssp"]) as z:
        plant = z.read("resources/plant.ssv").decode()
    q0 = [float(plant.split(f'name="q0[{i}]">')[1].split('value="')[1].split('"')[0])
          for i in (1, 2, 3)]
    first = np.array([rows[f"plant.q[{i}]"][0] for i in (1, 2, 3)])
    assert np.max(np.abs(first - q0)) < 1e-4 and np.any(first != 0.0)


USERS_LOOP = textwrap.dedent("""
    # A user's loop: the two FMUs connected with OMSimulator's Python API.
    import sys
    from OMSimulator import SSP, CRef
    plant, controller, q0, step, stop, result = sys.argv[1:7]
    model = SSP()
    model.addResource(plant, new_name="resources/plant.fmu")
    model.addResource(controller, new_name="resources/controller.fmu")
    model.addComponent(CRef("default", "plant"), "resources/plant.fmu")
    model.addComponent(CRef("default", "controller"), "resources/controller.fmu")
    for i in (1, 2, 3):
        for name in (f"q[{i}]", f"qd[{i}]"):
            model.addConnection(CRef("default", "plant", name), CRef("default", "controller", name))
        model.addConnection(CRef("default", "controller", f"tau[{i}]"),
                            CRef("default", "plant", f"tau[{i}]"))
    for i, value in enumerate(q0.split(",")):
        model.setValue(CRef("default", "plant", f"q0[{i + 1}]"), float(value))
    model.export(result + ".ssp")
    loop = SSP(result + ".ssp").instantiate()
    loop.setFixedStepSize(float(step))
    loop.setStopTime(float(stop))
    loop.setResultFile(result)
    loop.initialize()
    loop.simulate()
    loop.terminate()
    loop.delete()
    assert not any(m.startswith("selfmotion") for m in sys.modules), "selfmotion imported"
""")


def _python_api() -> bool:
    if not (TOOLS / "lib" / "OMSimulator").is_dir():
        return False
    env = {**os.environ, "PYTHONPATH": str(TOOLS / "lib")}
    return subprocess.run([sys.executable, "-c", "import OMSimulator"], env=env,
                          capture_output=True).returncode == 0


@pytest.mark.skipif(not _python_api(), reason="OMSimulator's Python API (and lxml) is not "
                    "on this machine")
def test_a_users_loop_in_omsimulators_python_api(exported: tuple[str, dict[str, Path]],
                                                 native: dict,
                                                 fmu_path: Path, tmp_path: Path) -> None:
    config, files = exported
    cfg = load_config(config)
    q0 = ",".join(repr(float(q)) for q in prepare(
        load_config(config, [f"fmu.path={fmu_path}"]), log=_quiet).q0)
    result = tmp_path / "users_loop.mat"
    env = {**os.environ, "PYTHONPATH": str(TOOLS / "lib")}
    done = subprocess.run([sys.executable, "-c", USERS_LOOP, str(files["plant"]),
                           str(files["controller"]), q0, str(cfg.cosim.step),
                           str(cfg.duration), str(result)], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "error" not in done.stdout.lower(), done.stdout
    assert _q_error(_mat(result), native[config]) <= TOLERANCE


def _inputs_csv(path: Path, rows: np.ndarray) -> Path:
    names = [f"q[{i}]" for i in (1, 2, 3)] + [f"qd[{i}]" for i in (1, 2, 3)]
    keys = ["time", "q1", "q2", "q3", "qd1", "qd2", "qd3"]
    with path.open("w") as f:
        f.write(",".join(f'"{n}"' for n in ["time", *names]) + "\n")
        for r in rows:
            f.write(",".join(repr(float(r[k])) for k in keys) + "\n")
    return path


@pytest.mark.skipif(_tool("fmuCheck.linux64") is None or _tool("fmusim") is None or
                    subprocess.run([str(TOOLS / "bin" / "fmusim"), "--help"],
                                   capture_output=True).returncode == 127,
                    reason="fmuCheck and fmusim are not on this machine or cannot start")
def test_compliance_checker_and_fmusim_run_it(exported: tuple[str, dict[str, Path]],
                                              native: dict, fmu_path: Path,
                                              tmp_path: Path) -> None:
    """Co-Simulation with the native run's q, q̇ as inputs: no warning, no error, and the
    master's law at the time and inputs of the step before each output (both tools set the
    inputs at the start of a step and read the outputs at its end, and a controller FMU's
    outputs are its sample of the inputs at the time they were set; docs/fmu.md)."""
    config, files = exported
    reference = native[config][::20]
    law = prepare(load_config(config, [f"fmu.path={fmu_path}"]), log=_quiet).controller
    q, qd = _columns(reference, "q"), _columns(reference, "qd")
    held = np.maximum(np.arange(len(reference)) - 1, 0)
    expected = law.torques(reference["time"][held], q[held], qd[held])
    inputs = _inputs_csv(tmp_path / "inputs.csv", reference)
    stop = str(reference["time"][-1])
    runs = {
        "fmuCheck": [str(_tool("fmuCheck.linux64")), "-k", "cs", "-s", stop, "-h", "0.02",
                     "-i", str(inputs), "-o", str(tmp_path / "fmuCheck.csv"), "-l", "3",
                     str(files["controller"])],
        "fmusim": [str(_tool("fmusim")), "--interface-type", "cs", "--stop-time", stop,
                   "--output-interval", "0.02", "--input-file", str(inputs),
                   "--output-file", str(tmp_path / "fmusim.csv"), str(files["controller"])],
    }
    for tool, command in runs.items():
        done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path,
                              timeout=300)
        log = done.stdout + done.stderr
        assert done.returncode == 0, f"{tool}: {log}"
        if tool == "fmuCheck":  # what the FMU logged, what the checker found
            assert all(f in log for f in ("0 warning(s) and error(s)", "0 Warning(s)",
                                          "0 Error(s)")), log
        else:
            assert "[Error]" not in log and "[Warning]" not in log, log
        out = np.genfromtxt(tmp_path / f"{tool}.csv", delimiter=",", names=True,
                            deletechars="")
        names = out.dtype.names
        tau = np.column_stack([out[next(n for n in names if n.strip('"') == f"tau[{i}]")]
                               for i in (1, 2, 3)])
        assert len(tau) == len(expected), tool
        assert np.max(np.abs(tau - expected)) <= 1e-6 * np.max(np.abs(expected)), tool


@pytest.mark.parametrize(("overrides", "message"), [
    (["controller.type=qp", "qp.solver=daqp"], "qp.solver = .daqp.: the QP.s FMU carries"),
    (["controller.type=qp", "qp.polishing=true"], "qp.polishing = true: .*does not polish"),
    (["cosim.coupling=jacobi"], "couple by Gauss-Seidel"),
])
def test_export_refuses_what_it_cannot_export(overrides: list[str], message: str,
                                              fmu_path: Path, tmp_path: Path) -> None:
    cfg = load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml",
                      [f"fmu.path={fmu_path}", *overrides])
    with pytest.raises(ConfigError, match=message):
        export(cfg, tmp_path, log=_quiet)
    assert main(["export", str(EXAMPLES / "paper_fig5_extended_jacobian.toml"), "--out",
                 str(tmp_path), "--set", f"fmu.path={fmu_path}",
                 *[a for o in overrides for a in ("--set", o)]]) == 2
    assert not list(tmp_path.glob("*.ssp"))


def test_a_controller_fmu_of_the_wrong_kind_is_refused(fmu_path: Path, tmp_path: Path
                                                       ) -> None:
    """The plant FMU as a controller, a missing file, a missing controller.fmu."""
    config = EXAMPLES / "paper_fig5_extended_jacobian.toml"
    for overrides, message in (
            ([f"controller_fmu.path={fmu_path}"], "not a controller FMU of an arm of 3 joints"),
            ([f"controller_fmu.path={tmp_path / 'none.fmu'}"], "no such file")):
        cfg = load_config(config, [f"fmu.path={fmu_path}", "controller.type=fmu", *overrides])
        with pytest.raises(ConfigError, match=message):
            prepare(cfg, log=_quiet)
    with pytest.raises(ConfigError, match="controller_fmu.path"):
        load_config(config, ["controller.type=fmu"])
    with pytest.raises(ConfigError, match='set type = "fmu"'):
        load_config(config, [f"controller_fmu.path={fmu_path}"])


def test_an_ssp_that_is_not_an_export_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("SystemStructure.ssd", "<x/>")
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2


@pytest.fixture(scope="module")
def pinv_ssp(tmp_path_factory: pytest.TempPathFactory, fmu_path: Path) -> Path:
    """The Fig. 2 loop's SSP, to take apart."""
    cfg = load_config(EXAMPLES / "paper_fig2_pinv.toml", [f"fmu.path={fmu_path}"])
    return export(cfg, tmp_path_factory.mktemp("pinv"), log=_quiet)["ssp"]


def _ssp_with(ssp: Path, out: Path, **members: bytes) -> Path:
    """A copy of the SSP with `members` (name with '/' as '__', '.' as '_') replaced."""
    replaced = {name.replace("__", "/").replace("_ssd", ".ssd").replace("_ssv", ".ssv")
                .replace("_json", ".json").replace("_fmu", ".fmu"): data
                for name, data in members.items()}
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as new:
        for name in z.namelist():
            new.writestr(name, replaced.pop(name, None) or z.read(name))
    assert not replaced, replaced
    return out


@pytest.mark.parametrize(("change", "message"), [
    (lambda z: {"SystemStructure_ssd": z.read("SystemStructure.ssd").replace(
        b'stepSize="', b'stepSize="abc" x="')}, "stepSize='abc' is not a positive number"),
    (lambda z: {"resources__plant_ssv": z.read("resources/plant.ssv").replace(
        b'name="q0[1]"', b'name="q[x]"')}, "q[x] = "),
    (lambda z: {"resources__controller_ssv": z.read("resources/controller.ssv").replace(
        b'<ssv:Real value="12500.0"', b'<ssv:Real value="x12500.0"')},
     "parameter 'controller.kp': Real value 'x12500.0' is not a number"),
    (lambda z: {"resources__selfmotion_json": json.dumps(
        {**json.loads(z.read("resources/selfmotion.json")), "plant": 5}).encode()},
     "is not a run's config"),
    (lambda z: {"resources__selfmotion_json": b"[" * 100_000 + b"]" * 100_000},
     "nested too deeply"),
    (lambda z: {"SystemStructure_ssd": re.sub(rb"<ssd:Connections>.*</ssd:Connections>",
                                              b"<ssd:Connections />",
                                              z.read("SystemStructure.ssd"), flags=re.S)},
     "SystemStructure.ssd lacks the connection"),
    (lambda z: {"SystemStructure_ssd": z.read("SystemStructure.ssd").replace(
        b'startElement="plant" startConnector="q[1]" endElement="law"',
        b'startElement="law" startConnector="tau[1]" endElement="law"')},
     "SystemStructure.ssd lacks the connection plant.q[1] -> law.q[1]"),
    (lambda z: {"SystemStructure_ssd": z.read("SystemStructure.ssd").replace(
        b'source="resources/controller.fmu"', b'source="resources/other.fmu"')},
     "SystemStructure.ssd: components"),
])
def test_a_malformed_ssp_is_refused_saying_why(pinv_ssp: Path, tmp_path: Path, change,  # noqa: ANN001
                                               message: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """An SSP is a file someone sends: each of these was a traceback (exit 1)."""
    with zipfile.ZipFile(pinv_ssp) as z:
        bad = _ssp_with(pinv_ssp, tmp_path / "bad.ssp", **change(z))
    assert main(["run", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


def test_an_ssp_chooses_no_path(pinv_ssp: Path, fmu_path: Path, tmp_path: Path,
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """An exported SSP holds nothing of the machine it was made on (no FMU path, no output
    folder), and an SSP's output.folder is never used: without --out the run goes to
    runs/<name> in the working folder (an absolute folder in it was written to)."""
    with zipfile.ZipFile(pinv_ssp) as z:
        config = json.loads(z.read("resources/selfmotion.json"))
    assert "path" not in config.get("fmu", {}) and "folder" not in config["output"]
    assert str(fmu_path.parent) not in json.dumps(config)
    elsewhere = tmp_path / "elsewhere"
    planted = _ssp_with(pinv_ssp, tmp_path / "planted.ssp", resources__selfmotion_json=json.dumps(
        {**config, "output": {**config["output"], "folder": str(elsewhere)}}).encode())
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["run", str(planted), "--quiet", "--set", "cosim.duration=0.05",
                 "--set", "output.plots=false"]) == 0
    assert not elsewhere.exists()
    assert (work / "runs" / config["name"] / "results.csv").is_file()


def test_an_ssps_members_are_read_within_bounds(pinv_ssp: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """Members are never read whole: a description above MAX_DESCRIPTION_BYTES or an FMU
    above MAX_FMU_BYTES is refused, naming it (a 3 GiB member was a MemoryError)."""
    from selfmotion.cosim.exchange import ssp

    with zipfile.ZipFile(pinv_ssp) as z:
        sizes = {name: z.getinfo(name).file_size for name in z.namelist()}
    description = max(("SystemStructure.ssd", "resources/plant.ssv",
                       "resources/controller.ssv", "resources/selfmotion.json"), key=sizes.get)
    fmu = max(("resources/plant.fmu", "resources/controller.fmu"), key=sizes.get)
    for bound, member in (("MAX_DESCRIPTION_BYTES", description), ("MAX_FMU_BYTES", fmu)):
        with monkeypatch.context() as m:
            m.setattr(ssp, bound, sizes[member] - 1)
            assert main(["run", str(pinv_ssp), "--out", str(tmp_path / "out"),
                         "--quiet"]) == 2
            assert f"{member}: larger than" in capsys.readouterr().err


def _damaged(ssp: Path, out: Path, damage: str) -> Path:
    """A copy of the SSP with its first member's (SystemStructure.ssd's) bytes damaged."""
    data = bytearray(ssp.read_bytes())
    name_length, extra_length = struct.unpack("<HH", data[26:30])
    start, size = 30 + name_length + extra_length, struct.unpack("<I", data[18:22])[0]
    central = data.find(b"PK\x01\x02")  # the first member's central directory entry
    if damage == "deflate":  # garbage where the compressed stream is
        data[start:start + size] = bytes(b ^ 0x5A for b in data[start:start + size])
    elif damage == "truncated":  # a stream that ends before its last block, sizes kept
        stream = zlib.compressobj(9, zlib.DEFLATED, -15)
        part = stream.compress(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))[:size]
        data[start:start + size] = part + bytes(size - len(part))
    elif damage == "encrypted":
        data[6] |= 1
        data[central + 8] |= 1
    else:  # a compression method zipfile has not (99: AES)
        data[8:10] = data[central + 10:central + 12] = struct.pack("<H", 99)
    out.write_bytes(data)
    return out


@pytest.mark.parametrize("damage", ["deflate", "truncated", "encrypted", "method"])
def test_a_damaged_ssp_archive_is_refused_saying_why(pinv_ssp: Path, tmp_path: Path,
                                                     damage: str,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """Each was a traceback (zlib.error, RuntimeError, NotImplementedError; exit 1)."""
    bad = _damaged(pinv_ssp, tmp_path / "bad.ssp", damage)
    assert main(["run", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "cannot be read as an SSP (a zip archive)" in err, err


def _fmu_with(fmu: bytes, members: dict[str, bytes]) -> bytes:
    """The FMU (its bytes) with `members` replaced or added."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(fmu)) as z, zipfile.ZipFile(out, "w",
                                                                zipfile.ZIP_DEFLATED) as new:
        for name in z.namelist():
            new.writestr(name, members.pop(name, None) or z.read(name))
        for name, data in members.items():
            new.writestr(name, data)
    return out.getvalue()


def _untyped(md: bytes) -> bytes:
    """A ScalarVariable without its type element in front of the first."""
    i = md.index(b"<ScalarVariable")
    return md[:i] + b'<ScalarVariable name="x" valueReference="999"></ScalarVariable>' + md[i:]


@pytest.mark.parametrize(("component", "change", "message"), [
    ("plant", lambda md: md.replace(b'modelIdentifier="Puma560Planar"',
                                    b'modelIdentifier="/tmp/selfmotion-planted"'),
     "modelIdentifier '/tmp/selfmotion-planted' is not a C name"),
    ("controller", _untyped, "not a valid FMI 2.0 model description"),
])
def test_an_ssps_fmus_are_untrusted(pinv_ssp: Path, tmp_path: Path, component: str,
                                    change, message: str,  # noqa: ANN001
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A modelIdentifier that is a path (the binary was loaded from outside the SSP), a
    variable with no type (StopIteration): refused, named, exit 2."""
    with zipfile.ZipFile(pinv_ssp) as z:
        fmu = z.read(f"resources/{component}.fmu")
    with zipfile.ZipFile(io.BytesIO(fmu)) as z:
        md = change(z.read("modelDescription.xml"))
    bad = _ssp_with(pinv_ssp, tmp_path / "bad.ssp", **{
        f"resources__{component}_fmu": _fmu_with(fmu, {"modelDescription.xml": md})})
    assert main(["run", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


def test_an_ssps_fmus_are_read_and_extracted_within_bounds(
        pinv_ssp: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The FMUs inside an SSP are bounded too: a model description above the bound (a 1 GiB
    one in a 215 kB SSP took 2.2 GB of memory) and members above MAX_EXTRACTED_BYTES
    together (a 2 GiB member was written to disk) are refused, named, exit 2."""
    from selfmotion.cosim.exchange import ssp
    from selfmotion.fmu import files

    with zipfile.ZipFile(pinv_ssp) as z:
        fmu = z.read("resources/controller.fmu")
    with zipfile.ZipFile(io.BytesIO(fmu)) as z:
        md = z.read("modelDescription.xml")
    padded = md.replace(b"<ModelVariables>", b"<!--" + b" " * 2**20 + b"--><ModelVariables>")
    bomb = _ssp_with(pinv_ssp, tmp_path / "bomb.ssp", resources__controller_fmu=_fmu_with(
        fmu, {"modelDescription.xml": padded}))
    out = ["--out", str(tmp_path / "out"), "--quiet"]
    with monkeypatch.context() as m:
        m.setattr(ssp, "MAX_DESCRIPTION_BYTES", 2**20)
        assert main(["run", str(bomb), *out]) == 2
    assert "modelDescription.xml: larger than 1,048,576 bytes" in capsys.readouterr().err
    with monkeypatch.context() as m:
        m.setattr(files, "MAX_EXTRACTED_BYTES", 2**16)
        assert main(["run", str(pinv_ssp), *out]) == 2
    assert "more than an FMU may have" in capsys.readouterr().err


def test_the_task_set_on_an_ssp_run_is_the_fmus(exported: tuple[str, dict[str, Path]],
                                                fmu_path: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """--set of the task's numbers on an SSP's run goes to the controller FMU's parameters:
    the run is the native one of the config with them; the number of zones, compiled in,
    cannot change."""
    config, files = exported
    gains = ["--set", "controller.kp=9000", "--set", f"controller.kv={9000 ** 0.5!r}",
             "--set", "output.plots=false", "--quiet"]
    main(["run", str(files["ssp"]), "--out", str(tmp_path / "ssp"), *gains])
    main(["run", config, "--out", str(tmp_path / "native"), "--set", f"fmu.path={fmu_path}",
          *gains])
    ssp, native = (np.genfromtxt(tmp_path / f / "results.csv", delimiter=",", names=True)
                   for f in ("ssp", "native"))
    assert np.max(np.abs(_columns(ssp, "q") - _columns(native, "q"))) <= TOLERANCE
    if load_config(config).controller.type == "pseudo-inverse":
        return  # it reads no zone
    capsys.readouterr()
    assert main(["run", str(files["ssp"]), "--out", str(tmp_path / "out"), "--set",
                 "virtual_obstacle.enabled=false"]) == 2
    assert "the number of zones is compiled in" in capsys.readouterr().err


def test_export_keeps_to_its_folder(fmu_path: Path, tmp_path: Path) -> None:
    config = str(EXAMPLES / "paper_fig2_pinv.toml")
    (tmp_path / "afile").write_text("x")
    for out in ("/", str(tmp_path / "afile")):
        assert main(["export", config, "--out", out, "--set", f"fmu.path={fmu_path}"]) == 2
