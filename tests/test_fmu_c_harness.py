"""The FMU's binary driven from C with dlopen, and under valgrind."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from selfmotion.fmu.build import platform_folder

from test_fmu_accuracy import run_cs

HARNESS = Path(__file__).parent / "c" / "run_fmu.c"
STEPS = 300


@pytest.fixture(scope="module")
def harness(unzipped: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    exe = tmp_path_factory.mktemp("harness") / "run_fmu"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-I",
                    str(unzipped / "sources"), "-o", str(exe), str(HARNESS), "-ldl", "-lm"],
                   check=True)
    return exe


def value_references(unzipped: Path) -> dict[str, int]:
    return {v.name: v.valueReference
            for v in read_model_description(str(unzipped)).modelVariables}


def command(unzipped: Path, harness: Path) -> list[str]:
    """run_fmu LIBRARY GUID STEPS N Q_VR[1..N] TAU_VR[1..N] DER_QD1_VR, from the XML."""
    md = read_model_description(str(unzipped))
    vr = value_references(unzipped)
    n = sum(v.causality == "input" for v in md.modelVariables)
    identifier = md.coSimulation.modelIdentifier
    library = unzipped / "binaries" / platform_folder() / f"{identifier}.so"
    vrs = [vr[f"q[{i + 1}]"] for i in range(n)] + [vr[f"tau[{i + 1}]"] for i in range(n)]
    return [str(harness), str(library), md.guid, str(STEPS), str(n),
            *map(str, vrs), str(vr["der(qd[1])"])]


def test_runs_without_python_and_agrees_with_fmpy(unzipped: Path, harness: Path,
                                                  open_fmu) -> None:
    result = subprocess.run(command(unzipped, harness), capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    line = next(s for s in result.stdout.splitlines() if s.startswith("q = "))
    q = np.array([float(v) for v in line.split()[2:]])
    o = open_fmu("cs")
    expected = run_cs(o, STEPS, 1e-3)[-1, :o.n]
    np.testing.assert_array_equal(q, expected)
    tau1 = value_references(unzipped)["tau[1]"]
    assert f"tau[1] (vr {tau1}) = nan is not finite" in result.stderr


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_clean_under_valgrind(unzipped: Path, harness: Path) -> None:
    result = subprocess.run(
        ["valgrind", "--error-exitcode=99", "--leak-check=full",
         "--errors-for-leak-kinds=definite,indirect,possible", *command(unzipped, harness)],
        capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in result.stderr
    assert "definitely lost: 0 bytes" in result.stderr or "no leaks are possible" in result.stderr
