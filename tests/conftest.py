"""Shared fixtures: the FMU is built once per test session from the sources."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave

from selfmotion.cosim.config import load_config
from selfmotion.cosim.exchange.export import export
from selfmotion.fmu import build_fmu, default_path
from selfmotion.fmu.fmi import FMILog
from selfmotion.robot import PUMA560

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

HELD_RUN = ["--set", "cosim.duration=600", "--set", "trajectory.duration=600",
            "--set", "plant.internal_step=1e-5", "--set", "stability.check=false",
            "--set", "output.plots=false"]
"""Overrides that hold a run until a test has interrupted it: 600 s of the loop with 100
RK4 sub-steps per communication step in the plant FMU, about 100 s of computing on a quiet
machine, where the tests that signal it wait for its first block of rows (2048 steps,
under a second). Without the sub-steps the compiled loop ends a 600 s run in seconds and a
signal can come after it (the race that failed CI at random)."""


def errors(log: FMILog) -> list[str]:
    """The messages an FMU logged with status error or fatal."""
    return [m for status, _, m in log.messages if status >= 3]


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The PUMA's FMU."""
    return build_fmu(tmp_path_factory.mktemp("fmu") / default_path(PUMA560).name, PUMA560)


@pytest.fixture(scope="session")
def plant3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The PUMA's FMU, FMI 3.0."""
    return build_fmu(tmp_path_factory.mktemp("fmi3") / "Puma560Planar.fmu", PUMA560, fmi=3)


@pytest.fixture(scope="session")
def loop3(tmp_path_factory: pytest.TempPathFactory, fmu_path: Path) -> dict[str, Path]:
    """The Fig. 5 loop (the extended Jacobian) exported as FMI 3.0 FMUs and its SSP."""
    cfg = load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml", [f"fmu.path={fmu_path}"])
    return export(cfg, tmp_path_factory.mktemp("loop3"), fmi=3, log=lambda m: None)


@pytest.fixture(scope="session")
def qp_loop(tmp_path_factory: pytest.TempPathFactory, fmu_path: Path) -> dict[str, Path]:
    """The QP example's loop exported (FMI 2.0): its controller FMU has qp_model.c."""
    cfg = load_config(EXAMPLES / "qp_osqp.toml", [f"fmu.path={fmu_path}"])
    return export(cfg, tmp_path_factory.mktemp("qp"), log=lambda m: None)


@pytest.fixture(scope="session")
def panda_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The Panda's FMU (the spatial example's and the self-collision run's)."""
    from selfmotion.robot import PRESETS

    arm = PRESETS["panda"]
    return build_fmu(tmp_path_factory.mktemp("panda") / default_path(arm).name, arm)


@pytest.fixture(scope="session")
def planar4r_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The planar 4R arm's FMU (two redundant degrees of freedom)."""
    from selfmotion.robot import PRESETS

    arm = PRESETS["planar-4r"]
    return build_fmu(tmp_path_factory.mktemp("fmu4r") / default_path(arm).name, arm)


@pytest.fixture(scope="session")
def unzipped(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("unzipped")
    extract(str(fmu_path), str(folder))
    return folder


class Opened:
    """An instantiated FMU (fmpy's low-level class) with its log, value references and
    number of joints `n`."""

    def __init__(self, unzipped: Path, kind: str, name: str = "instance",
                 log: FMILog | None = None):
        md = read_model_description(str(unzipped))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.n = sum(v.causality == "input" for v in md.modelVariables)
        self.log = log or FMILog()
        self.callbacks = self.log.callbacks
        cls = FMU2Slave if kind == "cs" else FMU2Model
        self.fmu = cls(guid=md.guid, unzipDirectory=str(unzipped),
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self.callbacks)

    def start(self, start_values: dict[str, float] | None = None) -> Opened:
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in (start_values or {}).items():
            self.fmu.setReal([self.vr[name]], [value])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def close(self) -> None:
        self.fmu.freeInstance()


@pytest.fixture
def open_fmu(unzipped: Path):
    opened: list[Opened] = []

    def factory(kind: str = "cs", name: str = "instance") -> Opened:
        o = Opened(unzipped, kind, name)
        opened.append(o)
        return o

    yield factory
    for o in opened:
        o.close()


def have(program: str) -> bool:
    return shutil.which(program) is not None
