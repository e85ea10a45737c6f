"""The certifier of robot/self_motion.py and `selfmotion suite` (cosim/studies/suite.py)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from selfmotion.cosim.config import load_config, parse_config
from selfmotion.cosim.run.task import protected_circles
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.cosim.studies.suite import (
    Arm,
    Obstacle,
    Task,
    certified,
    draw_tasks,
    failure_class,
    parse_controllers,
)
from selfmotion.robot import PUMA560, ArmModel
from selfmotion.robot.obstacles import ProtectedCircle
from selfmotion.robot.self_motion import SelfMotionGrid, certify, plan

ROOT = Path(__file__).parent.parent
ARM = Arm(parse_config({}))
MODEL = ArmModel(PUMA560)


def paper_task() -> tuple[HalfCircle, list[ProtectedCircle], float]:
    cfg = load_config(ROOT / "examples" / "paper_fig5_extended_jacobian.toml")
    t = cfg.trajectory
    return HalfCircle(t.radius, t.center, t.duration), protected_circles(cfg), t.duration


def test_the_papers_task_is_certified_and_a_collision_free_path_planned() -> None:
    path, circles, duration = paper_task()
    cert = certify(MODEL, path, circles, duration, None, margin=0.005)
    assert cert.feasible and cert.reason is None
    # The hand ends on the half-circle, d_s2 = 30 mm outside the virtual zone: no
    # self-motion keeps more, and one keeps that much.
    assert cert.clearance_m == pytest.approx(0.03, abs=1e-3)
    grid = SelfMotionGrid.sample(MODEL, path, circles, duration, None)
    planned = plan(grid, np.zeros(grid.clearance.shape), 0.005)
    x = np.array([MODEL.fk(q, MODEL.p0).full().ravel() for q in planned])
    assert np.abs(x - np.array([path(t)[0] for t in grid.times])).max() < 1e-12
    assert np.abs(np.diff(planned, axis=0)).max() < 0.05  # continuous
    points = [MODEL.joint_points(q, MODEL.p0).full() for q in planned]
    for circle in circles:
        c = np.asarray(circle.center)
        for P in points:
            for a, b in zip(P.T[:-1], P.T[1:], strict=True):
                s = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0, 1)
                assert np.linalg.norm(c - a - s * (b - a)) - circle.radius > 0.005 - 1e-3


def test_a_path_through_a_zone_is_rejected() -> None:
    # The obstacle sits on the half-circle's leftmost point.
    task = Task(0, 0.23, (0.72, 0.14), 2.0, (Obstacle((0.49, 0.14), 0.02, 0.01),), 0.03)
    kept, why = certified(task, ARM)
    assert kept is None and why == "path-in-zone"


def test_a_self_motion_with_no_collision_free_branch_is_rejected() -> None:
    # At the top of this half-circle the arm is nearly stretched: every self-motion sweeps
    # its upper arm through the zone beside the shoulder, which the path stays far from.
    path = HalfCircle(0.2, (1.0, 0.0), 2.0)
    zone = ProtectedCircle("beside", (0.25, 0.05), 0.12)
    cert = certify(MODEL, path, [zone], 2.0, None, margin=0.0)
    assert not cert.feasible and cert.time_s == 0
    assert "at t = 0 s no configuration" in cert.reason
    kept, why = certified(Task(0, 0.2, (1.0, 0.0), 2.0, (Obstacle((0.25, 0.05), 0.09, 0.03),),
                               0.03), ARM)
    assert kept is None and why == "no collision-free self-motion"


def test_free_self_motions_that_do_not_join_up_are_rejected() -> None:
    # Seed 1's candidate 0: at every path point some configuration is free, but the free
    # ones of the end are cut off from those of the start.
    task = Task(0, 0.167, (0.0709, 0.3722), 2.926, (
        Obstacle((-0.3276, 0.2072), 0.0211, 0.0251), Obstacle((0.1731, -0.1093), 0.0381, 0.0127),
        Obstacle((0.0984, 0.4103), 0.0394, 0.0296)), 0.0259)
    kept, why = certified(task, ARM)
    assert kept is None and why == "self-motions do not join up"
    cfg = parse_config({"trajectory": {"radius": 0.167, "center": [0.0709, 0.3722],
                                       "duration": 2.926},
                        "obstacles": [{"name": f"o{i}", "center": list(o.center),
                                       "radius": o.radius, "safety_distance": o.safety_distance}
                                      for i, o in enumerate(task.obstacles)],
                        "virtual_obstacle": {"safety_distance": 0.0259}})
    cert = certify(MODEL, HalfCircle(0.167, (0.0709, 0.3722), 2.926), protected_circles(cfg),
                   2.926, None, margin=0.005)
    assert "joins up past t =" in cert.reason and cert.time_s is not None


def test_the_same_seed_draws_the_same_tasks() -> None:
    first, outcomes = draw_tasks(3, 11, ARM, lambda m: None)
    again, _ = draw_tasks(3, 11, ARM, lambda m: None)
    other, _ = draw_tasks(3, 12, ARM, lambda m: None)
    assert first == again and first != other
    assert outcomes["kept"] == 3 and all(t.certified_clearance_m >= 0.005 for t in first)


def test_a_task_file_is_the_task(tmp_path: Path) -> None:
    (task,), _ = draw_tasks(1, 11, ARM, lambda m: None)
    path = tmp_path / "t000.toml"
    path.write_text(task.toml("t000", 11, "build/x.fmu"))
    cfg = load_config(path)
    assert (cfg.trajectory.radius, cfg.trajectory.center, cfg.trajectory.duration) == \
        (task.radius, task.center, task.duration)
    assert [(o.center, o.radius, o.safety_distance) for o in cfg.obstacles] == \
        [(o.center, o.radius, o.safety_distance) for o in task.obstacles]
    assert cfg.virtual_obstacle.safety_distance == task.virtual_safety_distance


def test_controllers_are_parsed_and_checked() -> None:
    variants = parse_controllers("qp,barrier:qp+qp.null_space_objective=false")
    assert [(v.label, v.type, v.settings) for v in variants] == [
        ("qp", "qp", ()), ("barrier", "qp", ("qp.null_space_objective=false",))]
    for bad in ("lqr", "qp+qp.k0=1", "qp,qp", "a/b:qp", "x:qp+k0"):
        with pytest.raises(ValueError):
            parse_controllers(bad)


def selfmotion(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "selfmotion", *args], capture_output=True,
                          text=True, timeout=600, cwd=ROOT)


def test_a_suite_records_failures_and_resumes(tmp_path: Path, fmu_path: Path) -> None:
    out = tmp_path / "suite"
    args = ["suite", "--tasks", "1", "--seed", "3", "--workers", "0", "--out", str(out),
            "--controllers", "extended-jacobian,stiff:pseudo-inverse+controller.kp=1e9",
            "--set", f"fmu.path={fmu_path}", "--set", "output.plots=false"]
    first = selfmotion(*args)
    assert first.returncode == 0, first.stderr
    rows = {r["controller"]: r for r in csv.DictReader((out / "suite.csv").open())}
    assert rows["stiff"]["status"] == "refused" and rows["stiff"]["failure_class"] == "refused"
    assert rows["extended-jacobian"]["status"] == "completed"
    assert rows["extended-jacobian"]["min_clearance_self_m"] == ""  # the PUMA has no pairs
    assert (out / "tasks" / "t000.toml").is_file()
    assert "| stiff | 1 | 0/1 (0 %) |" in (out / "suite.md").read_text()
    again = selfmotion(*args)
    assert again.returncode == 0 and "resuming: 2 of 2 points already done" in again.stderr
    for bad in (["--set", "trajectory.radius=0.1"], ["--controllers", "lqr"], ["--tasks", "0"],
                ["--controllers", "x:qp+trajectory.radius=0.1"],
                ["--controllers", "x:qp+controller.type=pseudo-inverse"]):
        result = selfmotion(*args, *bad)
        assert result.returncode == 2 and "selfmotion:" in result.stderr


def test_a_failure_is_classed_by_the_first_class_that_applies() -> None:
    def row(failed: str) -> dict:
        return {"status": "completed", "pass": False, "failed": failed}

    assert failure_class(row("joint_range.q4")) == "joint range"
    assert failure_class(row("torque_limits joint_range.q1")) == "torque"
    assert failure_class(row("min_clearance_m.virtual joint_range.q1")) == "intrusion"
    assert failure_class(row("min_clearance_m.virtual min_clearance_m.self")) == "self-collision"
    assert failure_class(row("max_orientation_error_rad")) == "other"
    assert failure_class({"status": "completed", "pass": True, "failed": ""}) is None


def test_a_bad_argument_is_answered_with_its_commands_usage() -> None:
    for args, usage in ((["suite", "--robott", "planar-4r"], "usage: selfmotion suite"),
                        (["fmu", "build", "--bogus"], "usage: selfmotion fmu build"),
                        (["suite", "--robot", "planar-9r"], "usage: selfmotion suite")):
        result = selfmotion(*args)
        assert result.returncode == 2 and usage in result.stderr, result.stderr


SUITE_TASK = (  # seed 2026's t010: certified with 5.9 mm; below the shoulder, by the base
    "trajectory.radius=0.1381", "trajectory.center=[0.2952, -0.2314]",
    "trajectory.duration=2.436",
    'obstacles=[{name = "o1", center = [-0.031, -0.234], radius = 0.0522, '
    "safety_distance = 0.0214}]", "virtual_obstacle.safety_distance=0.0359",
    "controller.type=qp", "output.plots=false")


def test_the_qp_follows_its_plan_where_descending_h_runs_into_a_barrier(
        fmu_path: Path, tmp_path: Path) -> None:
    from test_cosim import run

    code, planned = run(fmu_path, tmp_path / "plan", *SUITE_TASK,
                        config=ROOT / "examples" / "qp_osqp.toml")
    assert code == 0 and planned["max_tracking_error_m"] <= 1e-5
    assert min(planned["min_clearance_m"].values()) > 1e-3
    code, descent = run(fmu_path, tmp_path / "h", *SUITE_TASK, "qp.plan=false",
                        config=ROOT / "examples" / "qp_osqp.toml")
    assert min(descent["min_clearance_m"].values()) < 1e-3  # held by the barrier
    assert descent["max_tracking_error_m"] > 1e-5
