"""The FMU's binary driven from C with dlopen, and under valgrind: FMI 2.0 (c/run_fmu.c)
and FMI 3.0 (c/run_fmu3.c, the same calls through FMI 3.0's API, the same angles)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from selfmotion.fmu import build_fmu
from selfmotion.fmu.build import platform_folder
from selfmotion.robot import PUMA560

from test_fmu_accuracy import run_cs

HARNESS = {2: Path(__file__).parent / "c" / "run_fmu.c",
           3: Path(__file__).parent / "c" / "run_fmu3.c"}
STEPS = 300


@pytest.fixture(scope="module")
def unzipped3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The PUMA's FMI 3.0 FMU, extracted."""
    fmu = build_fmu(tmp_path_factory.mktemp("fmi3") / "Puma560Planar.fmu", PUMA560, fmi=3)
    return Path(extract(str(fmu), str(tmp_path_factory.mktemp("unzipped3"))))


def compiled(fmi: int, sources: Path, folder: Path) -> Path:
    exe = folder / f"run_fmu{fmi}"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-I", str(sources),
                    "-o", str(exe), str(HARNESS[fmi]), "-ldl", "-lm"], check=True)
    return exe


@pytest.fixture(scope="module")
def harness(unzipped: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return compiled(2, unzipped / "sources", tmp_path_factory.mktemp("harness"))


@pytest.fixture(scope="module")
def harness3(unzipped3: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return compiled(3, unzipped3 / "sources", tmp_path_factory.mktemp("harness3"))


def value_references(unzipped: Path) -> dict[str, int]:
    return {v.name: v.valueReference
            for v in read_model_description(str(unzipped)).modelVariables}


def command(unzipped: Path, harness: Path) -> list[str]:
    """run_fmu LIBRARY GUID STEPS N Q0_VR[1..N] Q_VR[1..N] TAU_VR[1..N] DER_QD1_VR, from
    the XML."""
    md = read_model_description(str(unzipped))
    vr = value_references(unzipped)
    n = sum(v.causality == "input" for v in md.modelVariables)
    identifier = md.coSimulation.modelIdentifier
    fmi = int(md.fmiVersion[0])
    library = unzipped / "binaries" / platform_folder(fmi) / f"{identifier}.so"
    vrs = [vr[f"{name}[{i + 1}]"] for name in ("q0", "q", "tau") for i in range(n)]
    return [str(harness), str(library), md.guid, str(STEPS), str(n),
            *map(str, vrs), str(vr["der(qd[1])"])]


def angles(stdout: str) -> np.ndarray:
    line = next(s for s in stdout.splitlines() if s.startswith("q = "))
    return np.array([float(v) for v in line.split()[2:]])


def test_runs_without_python_and_agrees_with_fmpy(unzipped: Path, harness: Path,
                                                  open_fmu) -> None:
    result = subprocess.run(command(unzipped, harness), capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    o = open_fmu("cs")
    expected = run_cs(o, STEPS, 1e-3)[-1, :o.n]
    np.testing.assert_array_equal(angles(result.stdout), expected)
    tau1 = value_references(unzipped)["tau[1]"]
    assert f"tau[1] (vr {tau1}) = nan is not finite" in result.stderr


def test_fmi3_runs_as_its_fmi2_twin(unzipped: Path, harness: Path, unzipped3: Path,
                                    harness3: Path) -> None:
    """The same calls through FMI 3.0: the same angles and derivatives to the bit, the
    messages in FMI 3.0's names and value references."""
    runs = [subprocess.run(command(u, h), capture_output=True, text=True)
            for u, h in ((unzipped, harness), (unzipped3, harness3))]
    assert runs[1].returncode == 0, runs[1].stderr
    assert runs[1].stdout == runs[0].stdout  # q, q̈ and the directional derivative
    tau1 = value_references(unzipped3)["tau[1]"]
    assert f"fmi3SetFloat64: tau[1] (vr {tau1}) = nan is not finite" in runs[1].stderr
    assert "fmi2" not in runs[1].stderr


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("fmi", [2, 3])
def test_clean_under_valgrind(fmi: int, request: pytest.FixtureRequest) -> None:
    unzipped = request.getfixturevalue("unzipped" if fmi == 2 else "unzipped3")
    harness = request.getfixturevalue("harness" if fmi == 2 else "harness3")
    result = subprocess.run(
        ["valgrind", "--error-exitcode=99", "--leak-check=full",
         "--errors-for-leak-kinds=definite,indirect,possible", *command(unzipped, harness)],
        capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in result.stderr
    assert "definitely lost: 0 bytes" in result.stderr or "no leaks are possible" in result.stderr
