"""The spatial examples (docs/robots.md): each passes its requirements natively (tracking
within 10 µm, every clearance ≥ 0), and its exported loop runs in the FMI masters we did
not write as the native run, to 1e-9 rad: OMSimulator (Gauss–Seidel, as the native run) and
libcosim (Jacobi). FMPy's `simulate_ssp`, whose connectors start at 0, runs the PUMA's
loop from the SSP's start and stops the Panda's with the controller's named error."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser import needs_chromium, not_blank, render
from fmpy.fmi1 import FMICallException
from fmpy.ssp.simulation import simulate_ssp
from test_controller_fmu import (
    LIBCOSIM_LOOP,
    TOLERANCE,
    _libcosim,
    _mat,
    _tool,
    fmpy_parameters,
)

from selfmotion.cosim.config import load_config
from selfmotion.cosim.exchange.export import export
from selfmotion.cosim.run.master import run

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SPATIAL = ("puma560_6_qp.toml", "panda_extended_jacobian.toml")
MAX_TRACKING_ERROR = 10e-6
"""m: the issue's bound on the examples' tracking error."""


def _quiet(message: str) -> None:
    """No log."""


@pytest.fixture(scope="module", params=SPATIAL)
def example(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
            panda_fmu: Path) -> tuple[Path, dict, np.ndarray, dict[str, Path]]:
    """(config file, native summary, native results, the exported loop)."""
    config = EXAMPLES / request.param
    root = tmp_path_factory.mktemp(config.stem)
    plant = panda_fmu if "panda" in config.stem else root / "plant.fmu"
    fmu = f"fmu.path={json.dumps(str(plant))}"
    cfg = load_config(config, [fmu, "output.plots=false"])
    summary = run(cfg, root / "native", log=_quiet)
    rows = np.genfromtxt(root / "native" / "results.csv", delimiter=",", names=True)
    return config, summary, rows, export(cfg, root / "export", log=_quiet)


def _q(rows: np.ndarray, n: int) -> np.ndarray:
    return np.column_stack([rows[f"q{i}"] for i in range(1, n + 1)])


def test_the_example_passes_its_requirements(example) -> None:  # noqa: ANN001
    _, summary, rows, _ = example
    assert summary["status"] == "completed" and summary["verdict"]["pass"], summary["verdict"]
    assert summary["max_tracking_error_m"] <= MAX_TRACKING_ERROR
    assert all(v >= 0 for v in summary["min_clearance_m"].values()), summary["min_clearance_m"]
    assert "x3" in rows.dtype.names  # the task is in 3-D


@pytest.mark.skipif(_tool("OMSimulator") is None, reason="OMSimulator is not on this machine")
def test_omsimulator_runs_the_exported_loop_as_the_native_run(example, tmp_path: Path
                                                              ) -> None:  # noqa: ANN001
    config, summary, rows, files = example
    cfg = load_config(config)
    n = len(summary["q0"])
    result = subprocess.run([str(_tool("OMSimulator")), str(files["ssp"]), "--mode=cs",
                             f"--stopTime={cfg.duration}", f"--tempDir={tmp_path}",
                             f"--resultFile={tmp_path / 'r.mat'}"],
                            capture_output=True, text=True, cwd=tmp_path, timeout=600)
    problems = [line for line in result.stdout.splitlines()
                if line.startswith(("error", "warning")) and "schema" not in line]
    assert result.returncode == 0 and not problems, result.stdout + result.stderr
    signals = _mat(tmp_path / "r.mat")
    t = signals["time"]
    q = np.column_stack([next(v for k, v in signals.items() if k.endswith(f"plant.q[{i}]"))
                         for i in range(1, n + 1)])
    assert t[-1] == pytest.approx(rows["time"][-1])
    along = np.column_stack([np.interp(rows["time"], t, q[:, i]) for i in range(n)])
    assert float(np.max(np.abs(along - _q(rows, n)))) <= TOLERANCE


@pytest.mark.skipif(not _libcosim(), reason="libcosim (libcosimpy) is not installed")
def test_libcosim_runs_the_exported_loop_as_the_native_jacobi_run(example, tmp_path: Path
                                                                  ) -> None:  # noqa: ANN001
    config, summary, _, files = example
    cfg = load_config(config)
    n = len(summary["q0"])
    done = subprocess.run([sys.executable, "-c", LIBCOSIM_LOOP, str(files["ssp"]),
                           str(cfg.cosim.step), str(cfg.duration), str(tmp_path / "q.csv")],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    q = np.loadtxt(tmp_path / "q.csv", delimiter=",")
    fmu = f"fmu.path={json.dumps(str(files['plant']))}"
    run(load_config(config, [fmu, "output.plots=false", "cosim.coupling='jacobi'"]),
        tmp_path / "native", log=_quiet)
    native = np.genfromtxt(tmp_path / "native" / "results.csv", delimiter=",", names=True)
    assert len(q) == len(native) - 1
    assert np.max(np.abs(q[:, 1:] - _q(native, n)[1:])) <= TOLERANCE


def test_fmpy_runs_the_loop_from_connectors_at_zero(example, capfd: pytest.CaptureFixture[str]
                                                    ) -> None:  # noqa: ANN001
    """FMPy's master steps every component before it passes a value, so the controller's
    first sample is q = 0 (docs/fmu.md). For the PUMA that is a pose like any other and the
    loop runs from the SSP's start q0; the Panda's q = 0 (stretched upright, q4 outside its
    range) is a singularity of the extended Jacobian with the orientation held: the
    controller FMU answers fmi2Error, and FMPy stops with it, rather than run on NaN."""
    config, summary, _, files = example
    cfg = load_config(config)
    parameters = fmpy_parameters(files["ssp"])
    if "panda" in config.stem:
        with pytest.raises(FMICallException, match="fmi2GetReal failed"):
            simulate_ssp(str(files["ssp"]), stop_time=0.01, step_size=cfg.cosim.step,
                         parameter_set=parameters)
        assert "non-finite values" in capfd.readouterr().out
        return
    rows = simulate_ssp(str(files["ssp"]), stop_time=0.01, step_size=cfg.cosim.step,
                        parameter_set=parameters)
    n = len(summary["q0"])
    first = np.array([rows[f"plant.q[{i}]"][0] for i in range(1, n + 1)])
    assert np.max(np.abs(first - np.array(summary["q0"]))) < 1e-4
    assert np.all(np.isfinite([rows[f"plant.q[{i}]"][-1] for i in range(1, n + 1)]))


@needs_chromium
def test_the_report_draws_the_spatial_run_in_3d(example) -> None:  # noqa: ANN001
    """The native run's report.html in headless Chromium: the arm in a 3-D scene (WebGL),
    its frames, the spheres, every plot; no script error."""
    config, _, _, files = example
    page = files["ssp"].parents[1] / "native" / "report.html"  # the fixture's root
    rendered = render(page, f"run-{config.stem}")
    assert rendered.errors() == "" and rendered.attribute("body", "drawn") == "2"
    assert rendered.count('class="gl-container"') >= 1  # the 3-D scene, drawn by WebGL
    assert int(rendered.attribute("arm", "frames") or 0) >= 100
    ink, colour = not_blank(rendered.screenshot)
    assert ink > 0.01 and colour > 0.002, (ink, colour)
