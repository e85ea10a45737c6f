"""The FMU of every other preset (the PUMA's is the other test modules'), planar and spatial:
valid FMI 2.0, the variables of its n joints, its dynamics and its point outputs against the
arm model, and tools this project did not write."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from selfmotion.fmu import build_fmu, default_path
from selfmotion.robot import PRESETS, PUMA560, RUNTIME_PARAMETERS, ArmModel, ArmParameters

from test_fmu_accuracy import integrate

OTHER_PRESETS = [name for name, params in PRESETS.items() if params is not PUMA560]
CHECK_FMU_OUTSIDE = (Path(__file__).resolve().parents[2] / "shared" / "tools" / "fmi-tools" /
                     "bin" / "check-fmu-outside")
"""../shared/tools/fmi-tools: fmuCheck, fmusim and OMSimulator, one verdict line each."""
STOP = 0.5
"""s of the simulations."""


@pytest.fixture(scope="session", params=OTHER_PRESETS)
def arm_fmu(request: pytest.FixtureRequest,
            tmp_path_factory: pytest.TempPathFactory) -> tuple[ArmParameters, Path]:
    """A preset and its FMU, built once per session."""
    params = PRESETS[request.param]
    folder = tmp_path_factory.mktemp(params.name)
    return params, build_fmu(folder / default_path(params).name, params)


def expected_names(n: int, dimension: int) -> list[str]:
    """ModelVariables of an arm of n joints, points of `dimension` coordinates, in order (the
    Booleans last)."""
    joints, axes = range(1, n + 1), range(1, dimension + 1)
    return [*(f"q[{i}]" for i in joints), *(f"qd[{i}]" for i in joints),
            *(f"der(q[{i}])" for i in joints), *(f"der(qd[{i}])" for i in joints),
            *(f"x[{k}]" for k in axes), *(f"joint[{i}].x[{k}]" for i in joints for k in axes),
            *(f"R[{i},{j}]" for i in axes for j in axes if dimension == 3),
            *(f"tau[{i}]" for i in joints),
            *(p.name for p in RUNTIME_PARAMETERS if p.type == "Real"),
            *(f"q0[{i}]" for i in joints), *(f"qd0[{i}]" for i in joints), "internal_step",
            *(p.name for p in RUNTIME_PARAMETERS if p.type == "Boolean")]


def test_validates_without_problems(arm_fmu: tuple[ArmParameters, Path]) -> None:
    assert validate_fmu(str(arm_fmu[1])) == []


def test_variables_are_those_of_n_joints(arm_fmu: tuple[ArmParameters, Path]) -> None:
    params, path = arm_fmu
    n, k = params.n, params.dimension
    md = read_model_description(str(path), validate=True)
    assert [v.name for v in md.modelVariables] == expected_names(n, k)
    assert (md.modelName, md.coSimulation.modelIdentifier) == (params.model_identifier,) * 2
    assert md.description == params.description
    reals = [v for v in md.modelVariables if v.type == "Real"]
    assert [v.valueReference for v in reals] == list(range(len(reals)))
    rotation = 9 if params.spatial else 0  # R[i,j] of the last DH frame
    assert len(md.derivatives) == 2 * n and len(md.outputs) == 2 * n + k + k * n + rotation
    variables = {v.name: v for v in md.modelVariables}
    for p in RUNTIME_PARAMETERS:
        v = variables[p.name]
        assert (v.causality, v.type) == ("parameter", p.type)
        if p.type == "Real":
            assert (float(v.start), v.unit) == (getattr(params, p.field), p.unit)
            assert (float(v.min), float(v.max)) == (p.low, p.high)
    assert "theta" not in variables["q[1]"].description  # θ = q: no DH angle named
    outputs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert outputs["joint[1].x[1]"] == outputs["joint[1].x[2]"] == set()  # on the base axis
    joints = {f"q[{i}]" for i in range(1, n + 1)}
    assert outputs[f"joint[{n}].x[1]"] <= joints - {f"q[{n}]"}
    assert outputs["x[2]"] <= joints and len(outputs["x[2]"]) >= n - 2


@pytest.fixture(scope="session")
def fallen(arm_fmu: tuple[ArmParameters, Path]) -> np.ndarray:
    """fmpy's Co-Simulation result of STOP s from q = 0 (the arm straight out) at τ = 0."""
    return simulate_fmu(str(arm_fmu[1]), fmi_type="CoSimulation", stop_time=STOP,
                        output_interval=0.01)


def test_falls_under_gravity_as_the_model(arm_fmu: tuple[ArmParameters, Path],
                                          fallen: np.ndarray) -> None:
    params = arm_fmu[0]
    n = params.n
    model = ArmModel(params)
    reference = integrate(model, np.zeros(2 * n), 0.0, STOP, np.zeros(n))
    final = np.array([fallen[f"{b}[{i}]"][-1] for b in ("q", "qd") for i in range(1, n + 1)])
    assert fallen["time"][-1] == pytest.approx(STOP)
    if params.spatial:  # from q = 0 (the PUMA's forearm, the Panda, pointing up) it moves
        assert np.max(np.abs(final[:n])) > 0.05
    else:
        assert final[0] < -0.3  # the arm falls (q1 turns down)
    np.testing.assert_allclose(final[:n], reference[:n], rtol=0, atol=1e-6)
    np.testing.assert_allclose(final[n:], reference[n:], rtol=0, atol=1e-6)


def test_point_outputs_are_the_joint_points(arm_fmu: tuple[ArmParameters, Path],
                                            fallen: np.ndarray) -> None:
    params = arm_fmu[0]
    n = params.n
    model = ArmModel(params)
    q = np.array([fallen[f"q[{i}]"][-1] for i in range(1, n + 1)])
    points = model.frame_points(q, model.p0).full()
    axes = range(params.dimension)
    outputs = np.array([[fallen[f"joint[{i + 1}].x[{k + 1}]"][-1] for i in range(n)]
                        for k in axes])
    tool = np.array([fallen[f"x[{k + 1}]"][-1] for k in axes])
    if params.spatial:  # the last DH frame's orientation, R[i,j]
        R = np.array([[fallen[f"R[{i + 1},{j + 1}]"][-1] for j in axes] for i in axes])
        np.testing.assert_allclose(R, model.rotation(q, model.p0).full(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(outputs, points[:, :n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tool, points[:, n], rtol=0, atol=1e-12)


def _tools_start() -> bool:
    """The tools are there and start (fmusim needs Debian run-time libraries: their README)."""
    if not CHECK_FMU_OUTSIDE.is_file():
        return False
    fmusim = CHECK_FMU_OUTSIDE.parent / "fmusim"
    return subprocess.run([str(fmusim), "--help"], capture_output=True).returncode != 127


@pytest.mark.skipif(not _tools_start(),
                    reason="../shared/tools/fmi-tools is not on this machine or cannot start")
def test_tools_we_did_not_write_pass_it(arm_fmu: tuple[ArmParameters, Path],
                                        tmp_path: Path) -> None:
    """fmuCheck, fmusim and OMSimulator load, check and simulate it (CS and ME), their CS
    results compared with fmpy's."""
    env = {**os.environ, "WORKDIR": str(tmp_path), "PYTHON": sys.executable}
    result = subprocess.run([str(CHECK_FMU_OUTSIDE), str(arm_fmu[1])], capture_output=True,
                            text=True, env=env, timeout=300)
    verdicts = [line for line in result.stdout.splitlines() if line[:1].isalpha()]
    assert result.returncode == 0, result.stdout + result.stderr
    assert len(verdicts) == 3 and all(" PASS:" in line for line in verdicts), result.stdout
