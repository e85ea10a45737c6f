"""The loop in C (cosim/loop/compiled_loop.py) against the loop in Python: the same rows to the
bit, the same outcome, events and figures, on the examples and on random tasks; and the
caches of a run (robot/compiled.py `cached`, cosim/run/run_cache.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fmpy import read_model_description

from selfmotion.cosim.checks.stability import StabilityReport
from selfmotion.cosim.config import load_config
from selfmotion.cosim.loop.recorder import MemorySink
from selfmotion.cosim.run import master
from selfmotion.cosim.run.master import LoopOutcome, Setup, prepare, recorder_of
from selfmotion.cosim.run.task import Task
from selfmotion.cosim.studies.suite import Arm, draw_tasks
from selfmotion.robot.compiled import LIBRARY_SUFFIX

ROOT = Path(__file__).parent.parent
EXAMPLES = ROOT / "examples"


def _loop(setup: Setup, compiled: bool) -> tuple[LoopOutcome, np.ndarray, dict]:
    memory = MemorySink()
    recorder = recorder_of(setup, lambda header: memory)
    outcome = master.loop(setup, recorder, setup.cfg.cosim.coupling, False, lambda m: None,
                          compiled=compiled)
    return outcome, memory.rows(len(recorder.header)), recorder.figures()


def _same_loop(setup: Setup) -> LoopOutcome:
    """Runs both loops and asserts they agree to the bit; the C loop's outcome."""
    python, rows_py, figures_py = _loop(setup, compiled=False)
    c, rows_c, figures_c = _loop(setup, compiled=True)
    assert (c.status, c.reason, c.steps, c.events) == \
        (python.status, python.reason, python.steps, python.events)
    assert rows_c.shape == rows_py.shape
    assert np.array_equal(rows_c, rows_py, equal_nan=True)
    assert json.dumps(figures_c) == json.dumps(figures_py)
    reached = np.isfinite(python.controller_time)
    assert np.array_equal(np.isfinite(c.controller_time), reached)
    return c


def _setup(name: str, fmu_path: Path, *overrides: str) -> Setup:
    cfg = load_config(EXAMPLES / name, ["output.plots=false", f"fmu.path={fmu_path}",
                                        *overrides])
    return prepare(cfg, lambda m: None, force=True)


@pytest.mark.parametrize("example,overrides", [
    ("paper_fig5_extended_jacobian.toml", ()),
    ("paper_fig5_extended_jacobian.toml", ("cosim.coupling='jacobi'",)),
    ("paper_fig2_pinv.toml", ("cosim.duration=1.0",)),
    ("paper_gradient_projection.toml", ("cosim.duration=1.0",)),
])
def test_same_rows_as_the_python_loop(fmu_path: Path, example: str,
                                      overrides: tuple[str, ...]) -> None:
    outcome = _same_loop(_setup(example, fmu_path, *overrides))
    assert outcome.status == "completed"


def test_divergence_stops_both_loops_at_the_same_step(fmu_path: Path) -> None:
    outcome = _same_loop(_setup("paper_fig2_pinv.toml", fmu_path, "cosim.step=0.02"))
    assert outcome.status == "diverged" and 0 < outcome.steps < 100
    assert "watch" in outcome.reason or "above" in outcome.reason


def test_events_of_the_law_are_the_same(fmu_path: Path) -> None:
    """A singularity threshold the arm crosses: the extended Jacobian's fallback events."""
    outcome = _same_loop(_setup("paper_fig5_extended_jacobian.toml", fmu_path,
                                "extended_jacobian.singularity_threshold=0.9"))
    assert outcome.events


def test_random_tasks(fmu_path: Path) -> None:
    """Tasks nobody tuned for (the suite's certified draw, seeded), each compiled law."""
    base = load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml", ["output.plots=false"])
    tasks, _ = draw_tasks(2, 20261217, Arm(base), lambda m: None)
    assert tasks
    for task in tasks:
        for controller in ("pseudo-inverse", "gradient-projection", "extended-jacobian"):
            cfg = load_config(EXAMPLES / "paper_fig5_extended_jacobian.toml", [
                f"controller.type={controller}", "output.plots=false",
                f"fmu.path={fmu_path}", "cosim.duration=0.5", *task.overrides()])
            _same_loop(prepare(cfg, lambda m: None, force=True))


PROBE = ("import sys, casadi, selfmotion.controllers.law as law\n"
         "built = []\n"
         "original = law.TaskSpace.__init__\n"
         "def spy(self, model): built.append(1); original(self, model)\n"
         "law.TaskSpace.__init__ = spy\n"
         "from selfmotion.cosim.cli import main\n"
         "status = main(sys.argv[1:])\n"
         "print('BUILT', len(built)); sys.exit(status)\n")
"""`selfmotion ARGS` that prints how many laws' expressions it built (BUILT n)."""


def test_a_second_run_builds_no_expressions(fmu_path: Path, tmp_path: Path) -> None:
    """The run's law and recorder row come from the cache by what they are made from, its
    start and stability report by the loop's identity: no CasADi expression is built."""
    args = ["run", str(EXAMPLES / "paper_gradient_projection.toml"), "--quiet", "--set",
            f"fmu.path={fmu_path}", "--set", "output.plots=false", "--set",
            "cosim.duration=0.5"]
    env = {**os.environ, "SELFMOTION_CACHE": str(tmp_path / "cache")}  # empty at first
    first, second = (subprocess.run([sys.executable, "-c", PROBE, *args, "--out",
                                     str(tmp_path / out)], cwd=ROOT, capture_output=True,
                                    text=True, env=env) for out in "ab")
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    assert "BUILT 0" not in first.stdout and "BUILT 0" in second.stdout
    a, b = (json.loads((tmp_path / f / "summary.json").read_text()) for f in "ab")
    assert b["stability"]["kept"] and a["stability"]["max_stable_step_s"] == \
        b["stability"]["max_stable_step_s"]
    assert (tmp_path / "a" / "results.csv").read_bytes() == \
        (tmp_path / "b" / "results.csv").read_bytes()


@pytest.mark.parametrize("example", ["paper_gradient_projection.toml",
                                     "paper_fig5_extended_jacobian.toml", "qp_osqp.toml"])
def test_a_new_task_on_a_warm_arm_compiles_nothing(fmu_path: Path, tmp_path: Path,
                                                   example: str) -> None:
    """The task's numbers are the compiled functions' parameters (controllers/tunable.py):
    after one run, a run with the obstacle moved and another kp builds no CasADi expression
    and adds no library to the cache, and its rows are those of the same run made with an
    empty cache."""
    base = ["run", str(EXAMPLES / example), "--quiet", "--set", f"fmu.path={fmu_path}",
            "--set", "output.plots=false", "--set", "cosim.duration=0.4"]
    moved = ["--set", "obstacles.0.center=[0.2274,0.1163]", "--set", "controller.kp=9000"]

    def run(cache: str, out: str, *overrides: str) -> tuple[str, set[str]]:
        env = {**os.environ, "SELFMOTION_CACHE": str(tmp_path / cache)}
        done = subprocess.run([sys.executable, "-c", PROBE, *base, *overrides, "--out",
                               str(tmp_path / out)], cwd=ROOT, capture_output=True, text=True,
                              env=env)
        assert done.returncode == 0, done.stderr
        return done.stdout, {p.name for p in (tmp_path / cache).glob(f"*{LIBRARY_SUFFIX}")}

    _, warm = run("warm", "first")
    built, after = run("warm", "moved", *moved)
    assert "BUILT 0" in built and after == warm, (built, after - warm)
    _, cold = run("cold", "cold", *moved)
    assert cold == warm  # the same C: one library per arm and shape of task
    first, moved_rows, cold_rows = (
        pd.read_csv(tmp_path / f / "results.csv").drop(columns="qp_solve_us", errors="ignore")
        for f in ("first", "moved", "cold"))  # the QP's solve time is a measurement
    assert moved_rows.equals(cold_rows) and not first.equals(moved_rows)


def test_a_second_export_copies_the_controller_fmu(fmu_path: Path, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The controller FMU of a compiled law is built once per law, spec and FMI version;
    a changed gain (other start values of its parameters) is built anew around the same
    compiled equations (their object kept in the cache: robot/compiled.py `kept_object`),
    so without compiling the law again."""
    from selfmotion.controllers import law_fmu
    from selfmotion.cosim.exchange import export as export_module

    monkeypatch.setenv("SELFMOTION_CACHE", str(tmp_path / "cache"))
    built: list[Path] = []
    real = law_fmu.build_controller_fmu

    def counted(spec, out, **kwargs):  # noqa: ANN001, ANN202 - the real build, counted
        built.append(Path(out))
        return real(spec, out, **kwargs)

    monkeypatch.setattr(law_fmu, "build_controller_fmu", counted)
    overrides = ["output.plots=false", f"fmu.path={fmu_path}", "cosim.duration=0.2"]
    cfg = load_config(EXAMPLES / "paper_fig2_pinv.toml", overrides)
    first = export_module.export(cfg, tmp_path / "a", log=lambda m: None)
    second = export_module.export(cfg, tmp_path / "b", log=lambda m: None)
    assert len(built) == 1
    assert first["controller"].read_bytes() == second["controller"].read_bytes()
    other = load_config(EXAMPLES / "paper_fig2_pinv.toml", [*overrides, "controller.kp=9000"])
    objects = sorted((tmp_path / "cache" / "objects").glob("*.o"))
    third = export_module.export(other, tmp_path / "c", log=lambda m: None)
    assert len(built) == 2
    assert third["controller"].read_bytes() != first["controller"].read_bytes()
    assert len(objects) == 1 and sorted((tmp_path / "cache" / "objects").glob("*.o")) == objects
    starts = [{v.name: v.start for v in read_model_description(str(e["controller"])).modelVariables}
              for e in (first, third)]
    assert (float(starts[0]["controller.kp"]), float(starts[1]["controller.kp"])) == \
        (cfg.controller.kp, 9000.0)
    for kept in (tmp_path / "cache" / "fmus").glob("*.fmu"):  # damaged: built again
        os.truncate(kept, 100)
    fourth = export_module.export(cfg, tmp_path / "d", log=lambda m: None)
    assert len(built) == 3 and zipfile.is_zipfile(fourth["controller"])
    with zipfile.ZipFile(fourth["controller"]) as z, zipfile.ZipFile(first["controller"]) as f:
        assert z.testzip() is None and z.namelist() == f.namelist()  # a whole FMU again


def test_a_new_tasks_qp_export_compiles_no_program(fmu_path: Path, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The QP's FMU of a moved obstacle: its programs' C is the first export's (the plan is
    fixed parameters, planned anew: other start values), so their object is kept and no
    new one is compiled."""
    from selfmotion.cosim.exchange import export as export_module

    monkeypatch.setenv("SELFMOTION_CACHE", str(tmp_path / "cache"))
    overrides = ["output.plots=false", f"fmu.path={fmu_path}", "cosim.duration=0.2"]
    cfg = load_config(EXAMPLES / "qp_osqp.toml", overrides)
    first = export_module.export(cfg, tmp_path / "a", log=lambda m: None)
    objects = sorted((tmp_path / "cache" / "objects").glob("*.o"))
    moved = load_config(EXAMPLES / "qp_osqp.toml", [*overrides,
                                                     "obstacles.0.center=[0.23, 0.11]"])
    second = export_module.export(moved, tmp_path / "b", log=lambda m: None)
    assert objects and sorted((tmp_path / "cache" / "objects").glob("*.o")) == objects
    starts = [{v.name: float(v.start) for v in read_model_description(
        str(e["controller"])).modelVariables if v.causality == "parameter"} for e in
        (first, second)]
    assert starts[0].keys() == starts[1].keys()
    assert (starts[0]["obstacles[1].center[1]"], starts[1]["obstacles[1].center[1]"]) == \
        (0.22, 0.23)
    assert any(starts[0][k] != starts[1][k] for k in starts[0] if k.startswith("plan.q"))


def test_what_the_kept_start_and_report_depend_on(tmp_path: Path) -> None:
    """The loop's identity covers requirements.joint_range (the start keeps to the ranges)
    and a controller FMU's contents, not only its path; output and name are left out."""
    cfg = load_config(EXAMPLES / "paper_fig2_pinv.toml", [])
    ranged = load_config(EXAMPLES / "paper_fig2_pinv.toml", ["requirements.joint_range=true"])
    renamed = load_config(EXAMPLES / "paper_fig2_pinv.toml", ["name=other",
                                                              "output.plots=false"])
    assert master.identity(cfg, "x", loop=True) != master.identity(ranged, "x", loop=True)
    assert master.identity(cfg, "x", loop=True) == master.identity(renamed, "x", loop=True)
    assert master.identity(cfg, "x", loop=True) != master.identity(cfg, "y", loop=True)
    fmu = tmp_path / "controller.fmu"
    fmu.write_bytes(b"one")
    external = load_config(EXAMPLES / "paper_fig2_pinv.toml", [
        "controller.type='fmu'", f"controller_fmu.path={json.dumps(str(fmu))}"])
    before = master.identity(external, "x", loop=True), master.identity(external, "x")
    fmu.write_bytes(b"two")
    after = master.identity(external, "x", loop=True), master.identity(external, "x")
    assert before[0] != after[0] and before[1] != after[1]


def test_a_key_must_say_what_it_is(fmu_path: Path, tmp_path: Path,
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Keys say all an artefact is made from; kept starts and reports are used only when
    they are what they should be (a planted start, a wrong type: found again)."""
    from selfmotion.cosim.run import run_cache
    from selfmotion.robot.compiled import key_digest, plain

    with pytest.raises(TypeError, match="cannot key"):
        plain({"law": lambda q: q})
    with pytest.raises(TypeError, match="cannot key"):
        plain({1: 2.0})
    assert key_digest([0.0]) != key_digest([-0.0]) and key_digest((1,)) == key_digest([1])
    monkeypatch.setenv("SELFMOTION_CACHE", str(tmp_path))
    given = Task.of(load_config(EXAMPLES / "paper_fig2_pinv.toml", ["plant.q0=[1.0, 2.0, 3.0]"]))
    run_cache.store("start", "loop", {"q0": [1.0, 2.0, 3.0], "problems": []})
    q0, problems, plan = master.kept_start("loop", given)
    assert q0.tolist() == [1.0, 2.0, 3.0] and problems == [] and plan is None
    free = Task.of(load_config(EXAMPLES / "paper_fig2_pinv.toml"))  # q0 = argmin h on the path
    assert master.kept_start("loop", free) is None  # a planted start: not on x_d(0)
    for planted in ([1.0, 2.0, 3.0, 4.0], [float("nan"), 2.0, 3.0], "garbage"):
        run_cache.store("start", "loop", {"q0": planted, "problems": []})
        assert master.kept_start("loop", given) is None, planted
    run_cache.store("start", "loop", {"q0": [1.0, 2.0, 3.0],
                                      "problems": [{"kind": "fine", "message": "planted"}]})
    assert master.kept_start("loop", given) is None
    run_cache.store("stability", "x", {"stable": "yes"})
    assert run_cache.load("stability", "x", StabilityReport.of) is None
    report = master.stability_check(master.prepare(load_config(
        EXAMPLES / "paper_fig2_pinv.toml", ["cosim.duration=0.1", "output.plots=false",
                                             f"fmu.path={fmu_path}"]),
        log=lambda m: None))
    assert StabilityReport.of(json.loads(json.dumps(report.to_dict()))) == report
    assert StabilityReport.of({**report.to_dict(), "points": "2000"}) is None
    assert StabilityReport.of({**report.to_dict(), "refused_by": [1]}) is None


def test_a_damaged_cache_is_made_again(fmu_path: Path, tmp_path: Path) -> None:
    """Truncated libraries (which would crash the process loading them) and garbled or
    empty index files are misses: the run is the same as with a fresh cache."""
    env = {**os.environ, "SELFMOTION_CACHE": str(tmp_path / "cache")}
    args = [sys.executable, "-m", "selfmotion", "run", str(EXAMPLES / "paper_fig2_pinv.toml"),
            "--quiet", "--set", f"fmu.path={fmu_path}", "--set", "output.plots=false",
            "--set", "cosim.duration=0.3", "--out"]

    def results(out: str) -> str:
        done = subprocess.run([*args, str(tmp_path / out)], cwd=ROOT, env=env,
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return (tmp_path / out / "results.csv").read_text()

    fresh = results("a")
    libraries = list((tmp_path / "cache").glob("*.so"))
    assert {p.name.split("_")[0] for p in libraries} >= {"pinv", "recorder", "loop"}
    for library in libraries:
        os.truncate(library, 4096)
    keys = sorted((tmp_path / "cache" / "keys").iterdir())
    keys[0].write_bytes(b"\xff\xfe garbage")
    keys[-1].write_text("")
    assert results("b") == fresh
