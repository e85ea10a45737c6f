"""The FMU as importing tools see it: fmpy's validation, simulate_fmu, the XML, the sources."""

from __future__ import annotations

import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from selfmotion.cosim.cli import main
from selfmotion.fmu.build import binary_name, generation_time, platform_folder, write_sources
from selfmotion.robot import PRESETS, PUMA560, ArmModel


def source_files(fmu: Path, interface: str) -> list[str]:
    """<SourceFiles> of an interface (fmpy does not read FMI 2 source lists)."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return [f.get("name") for f in root.find(interface).find("SourceFiles")]


START = {"q0[1]": 0.3, "q0[2]": -0.5, "q0[3]": 0.2, "qd0[1]": 0.1}
"""The states start from their start parameters (fmu/contract.py `starts`)."""


def test_validates_without_problems(fmu_path: Path) -> None:
    assert validate_fmu(str(fmu_path)) == []


def test_model_description_declares_the_contract(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path), validate=True)
    assert md.fmiVersion == "2.0"
    assert md.variableNamingConvention == "structured"
    variables = {v.name: v for v in md.modelVariables}
    expected = {
        "tau[1]": ("input", "N.m"), "q[1]": ("output", "rad"), "qd[3]": ("output", "rad/s"),
        "x[2]": ("output", "m"), "L": ("parameter", "m"), "g": ("parameter", "m/s2"),
        "payload_mass": ("parameter", "kg"), "internal_step": ("parameter", "s"),
    }
    for name, (causality, unit) in expected.items():
        assert variables[name].causality == causality
        assert variables[name].unit == unit
        assert variables[name].description
    assert variables["rotor_inertia"].type == "Boolean"
    assert variables["rotor_inertia"].start == "true"
    assert variables["q[1]"].initial == "calculated" and variables["q[1]"].start is None
    assert (variables["q0[1]"].causality, variables["q0[1]"].variability,
            variables["q0[1]"].unit, variables["qd0[3]"].unit) == \
        ("parameter", "fixed", "rad", "rad/s")
    assert variables["joint[3].x[2]"].causality == "output"
    n = PUMA560.n
    assert len(md.derivatives) == 2 * n and len(md.outputs) == 2 * n + 2 + 2 * n
    assert {d.variable.derivative.name for d in md.derivatives} == {
        f"{b}[{i}]" for b in ("q", "qd") for i in (1, 2, 3)}
    assert (md.modelName, md.description) == (PUMA560.model_identifier, PUMA560.description)
    assert md.version and md.generationDateAndTime.endswith("Z")
    for interface in (md.coSimulation, md.modelExchange):
        assert interface.modelIdentifier == PUMA560.model_identifier
        assert interface.canGetAndSetFMUstate and interface.canSerializeFMUstate
        assert interface.providesDirectionalDerivative
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
    assert f"binaries/{platform_folder()}/{binary_name(PUMA560.model_identifier)}" in names
    for interface in ("CoSimulation", "ModelExchange"):
        files = source_files(fmu_path, interface)
        assert set(files) == {"core.c", "fmi2Functions.c", "model.c", "variables.c",
                              "equations.c"}
        assert {f"sources/{f}" for f in files} <= names


def test_model_structure_is_the_equations_sparsity(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))

    def on(unknowns) -> dict[str, set[str]]:
        return {u.variable.name: {d.name for d in u.dependencies} for u in unknowns}

    run, initial = on(md.outputs), on(md.initialUnknowns)
    assert on(md.derivatives)["der(q[2])"] == {"qd[2]"}
    assert on(md.derivatives)["der(qd[1])"] == {
        f"{b}[{i}]" for b in ("q", "qd", "tau") for i in (1, 2, 3)}
    assert initial["der(qd[1])"] == {  # before initialization the states' start parameters
        *(f"{b}[{i}]" for b in ("q0", "qd0", "tau") for i in (1, 2, 3)),
        "L", "g", "payload_mass", "rotor_inertia"}  # the payload sits at the tool point
    assert run["q[1]"] == set() and initial["q[1]"] == {"q0[1]"}  # a state is a known after
    assert run["joint[1].x[1]"] == run["joint[1].x[2]"] == initial["joint[1].x[2]"] == set()
    assert run["joint[2].x[1]"] == {"q[1]"} and initial["joint[2].x[1]"] == {"q0[1]"}
    assert initial["joint[3].x[2]"] == {"q0[1]", "q0[2]"}  # the joints do not move with L
    assert run["x[1]"] == {"q[1]", "q[2]", "q[3]"}
    assert initial["x[1]"] == {"q0[1]", "q0[2]", "q0[3]", "L"}


def test_guid_changes_with_the_arm(tmp_path: Path) -> None:
    arms = [*PRESETS.values(), PUMA560.with_(tool_length=0.3), PUMA560]
    guids = [write_sources(tmp_path / str(i), ArmModel(p))[0] for i, p in enumerate(arms)]
    assert len(set(guids[:-1])) == len(guids) - 1  # every arm, every start value its own
    assert guids[-1] == guids[0]  # and the same arm the same


def test_generation_time_is_iso_8601_utc(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    assert generation_time() == "2023-11-14T22:13:20Z"
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", generation_time())


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_simulate_fmu(fmu_path: Path, fmi_type: str) -> None:
    result = simulate_fmu(str(fmu_path), fmi_type=fmi_type, stop_time=0.5, output_interval=0.01,
                          start_values=START, input=_torque_input())
    assert result["time"][-1] == pytest.approx(0.5)
    for name in ("q[1]", "q[2]", "q[3]", "x[1]", "x[2]"):
        assert np.all(np.isfinite(result[name]))
    assert result["q[1]"][0] == pytest.approx(0.3)
    assert abs(result["q[1]"][-1] - 0.3) > 0.05  # the arm moves under gravity


def test_cs_and_me_agree(fmu_path: Path) -> None:
    common = dict(stop_time=0.5, output_interval=0.01, start_values=START, relative_tolerance=1e-8)
    cs = simulate_fmu(str(fmu_path), fmi_type="CoSimulation", step_size=1e-3, **common)
    me = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", **common)
    for name in ("q[1]", "q[2]", "q[3]"):
        np.testing.assert_allclose(cs[name], me[name], atol=1e-6)


def _torque_input() -> np.ndarray:
    t = np.linspace(0.0, 0.5, 51)
    return np.array(list(zip(t, 5 * np.sin(4 * t), np.zeros_like(t), np.zeros_like(t),
                             strict=True)),
                    dtype=[("time", float), ("tau[1]", float), ("tau[2]", float),
                           ("tau[3]", float)])


def test_sources_compile_on_their_own(fmu_path: Path, tmp_path: Path) -> None:
    """What another platform does: compile sources/ and simulate with that binary."""
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(folder)
    binary = folder / "binaries" / platform_folder() / binary_name(PUMA560.model_identifier)
    binary.unlink()
    sources = [str(folder / "sources" / f) for f in source_files(fmu_path, "CoSimulation")]
    subprocess.run(["cc", "-shared", "-fPIC", "-O1", "-o", str(binary), *sources, "-lm"],
                   check=True, capture_output=True)
    assert binary.is_file()
    result = simulate_fmu(str(folder), stop_time=0.1, start_values=START)
    original = simulate_fmu(str(fmu_path), stop_time=0.1, start_values=START)
    np.testing.assert_allclose(result["q[1]"], original["q[1]"], rtol=1e-12)



def test_build_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "nested" / "plant.fmu"
    assert main(["fmu", "build", "--out", str(out)]) == 0
    assert out.is_file() and str(out.resolve()) in capsys.readouterr().out


def test_build_without_compiler_names_the_problem(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("CC", "no-such-compiler")
    assert main(["fmu", "build", "--out", str(tmp_path / "p.fmu")]) == 1
    assert "no-such-compiler" in capsys.readouterr().err
    assert not (tmp_path / "p.fmu").exists()
    assert shutil.which("cc")
