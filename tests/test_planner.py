"""The planner of robot/planner.py: certified, not certified, pinned, kept, and its agreement
with the exact grid of robot/self_motion.py on the 3-joint suite's tasks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from selfmotion.cosim.config import load_config, parse_config
from selfmotion.cosim.run.task import Task as RunTask
from selfmotion.cosim.run.task import protected_circles
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.cosim.studies.suite import CERTIFIED_MARGIN, Arm, _task_config, draw_task
from selfmotion.robot.feasibility import configuration_problems, path_problems
from selfmotion.robot.obstacles import ProtectedCircle
from selfmotion.robot.planner import PlannedPath, Zones, plan_self_motion, recheck, verify
from selfmotion.robot.self_motion import certify

ROOT = Path(__file__).parent.parent
EXAMPLES = ROOT / "examples"


def example(name: str, *overrides: str) -> RunTask:
    return RunTask.of(load_config(EXAMPLES / name, list(overrides)))


def assert_collision_free(task: RunTask, path: PlannedPath, margin: float) -> None:
    """Every 4th dense point on x_d(t) and clear of every zone by `margin`, checked by the
    feasibility checks' own exact distance (robot/feasibility.py)."""
    grown = [ProtectedCircle(c.name, c.center, c.radius + margin - 1e-9) for c in task.circles]
    for t, q in zip(path.times[::4], path.q[::4], strict=True):
        x_d = task.trajectory(float(t))[0]
        assert configuration_problems(task.model, q, grown, None, x_d) == [], t
    assert np.abs(np.diff(path.q, axis=0)).max() < 0.2  # continuous at the dense points


@pytest.mark.parametrize("name", ["planar4r_extended_jacobian.toml", "planar7r_qp.toml"])
def test_a_feasible_task_is_certified_with_a_densely_rechecked_self_motion(name: str) -> None:
    task = example(name)
    path = plan_self_motion(task.model, task.trajectory, task.circles, 2.0, None, 0.005)
    assert path.certified and path.reason is None and path.time_s is None
    assert path.clearance_m >= 0.005 and len(path.times) >= 201
    assert_collision_free(task, path, 0.005)


def test_a_task_the_planner_cannot_do_is_not_certified_with_the_time() -> None:
    # A zone 2 mm beside the path at its leftmost point (t = T/2): the hand, which ends at
    # the tool point, comes within 2 mm of it, so no self-motion keeps 5 mm.
    zone = ProtectedCircle("close", (0.35 - 0.002 - 0.03, 0.1), 0.03)
    task = example("planar4r_extended_jacobian.toml")
    path = plan_self_motion(task.model, task.trajectory, [*task.circles, zone], 2.0, None,
                            0.005)
    assert not path.certified and path.clearance_m < 0.005
    assert path.reason is not None and path.reason.startswith("not certified")
    assert "may still be feasible" in path.reason and "infeasible" not in path.reason
    assert path.time_s is not None and 0.5 < path.time_s < 1.5
    assert f"t = {path.time_s:.4g} s" in path.reason and "zone 'close'" in path.reason


def test_a_pinned_plan_starts_at_the_start_and_a_kept_one_is_checked() -> None:
    task = example("planar4r_extended_jacobian.toml")
    free = plan_self_motion(task.model, task.trajectory, task.circles, 2.0, None, 0.005)
    start = free.q[0]
    other = plan_self_motion(task.model, task.trajectory, task.circles, 2.0, None, 0.005,
                             start, pinned=True)
    assert other.certified and np.allclose(other.q[0], start, rtol=0, atol=1e-12)
    kept = PlannedPath.of(other.to_dict(), 4)
    assert kept is not None and np.array_equal(kept.q, other.q)
    planted = other.to_dict()
    for bad in ({**planted, "q": planted["q"][:-1]}, {**planted, "clearance_m": -1.0},
                {**planted, "times": planted["times"][::-1]}, {"q": 1}, "garbage"):
        assert PlannedPath.of(bad, 4) is None
    assert PlannedPath.of(planted, 7) is None
    circles, path = task.circles, task.trajectory
    assert verify(task.model, circles, path, 2.0, None, kept)
    assert not verify(task.model, circles, path, 1.5, None, kept)  # another duration
    moved = dataclasses.replace(kept, q=kept.q + 1e-3)  # off the task
    assert not verify(task.model, circles, path, 2.0, None, moved)
    wall = ProtectedCircle("wall", tuple(task.model.joint_points(kept.q[100], task.model.p0)
                                         .full()[:, 2]), 0.05)  # over the elbow at t = 1 s
    assert not verify(task.model, [*circles, wall], path, 2.0, None, kept)


def test_the_recheck_certifies_no_jump_and_no_nan() -> None:
    task = example("planar4r_extended_jacobian.toml")
    free = plan_self_motion(task.model, task.trajectory, task.circles, 2.0, None, 0.005)
    zones = Zones.of(task.circles, task.model.params)
    Q = free.q[::5].T  # the 41 samples, re-checked again: certified
    assert recheck(task.model, zones, task.trajectory, 2.0, None, 0.005, Q).certified
    jumped = Q.copy()
    jumped[:, 20:] += 2 * np.pi * np.array([[1.0], [0.0], [-1.0], [0.0]])  # the same poses
    result = recheck(task.model, zones, task.trajectory, 2.0, None, 0.005, jumped)
    assert not result.certified and "jumps" in (result.reason or "")
    nan = recheck(task.model, zones, task.trajectory, 2.0, None, 0.005, np.full_like(Q, np.nan))
    assert not nan.certified and nan.time_s == 0.0


def test_a_run_of_a_redundant_arm_starts_on_its_plan_and_keeps_it(tmp_path: Path,
                                                                  monkeypatch) -> None:  # noqa: ANN001
    from selfmotion.cosim.run import master

    monkeypatch.setenv("SELFMOTION_CACHE", str(tmp_path))
    task = example("planar4r_extended_jacobian.toml")
    key = master.start_identity(task)
    q0, problems, _, path = master._start(task, key)
    assert problems == [] and path is not None
    assert np.allclose(q0, path.q[0], rtol=0, atol=1e-9)
    kept = master.kept_start(key, task)
    assert kept is not None and np.array_equal(kept[2].q, path.q)


def test_a_law_that_leaves_its_plan_is_told(planar4r_fmu: Path, tmp_path: Path) -> None:
    from test_cosim import run

    code, summary = run(planar4r_fmu, tmp_path / "pinv", "controller.type=pseudo-inverse",
                        "output.plots=false", config=EXAMPLES / "planar4r_extended_jacobian.toml")
    assert code == 5  # it enters the zones, which the plan it started on keeps clear
    left = [e for e in summary["events"] if e.startswith("left the planned self-motion")]
    assert len(left) == 1 and summary["max_plan_deviation_rad"] > 0.3
    t_left = float(left[0].split("t = ")[1].split(" s")[0])
    assert t_left < min(summary["times_s"]["min_clearance"].values())


def test_a_suite_of_a_redundant_arm_is_certified_by_the_planner(planar4r_fmu: Path,
                                                                tmp_path: Path) -> None:
    from test_suite import selfmotion

    out = tmp_path / "suite"
    result = selfmotion("suite", "--tasks", "1", "--seed", "5", "--robot", "planar-4r",
                        "--workers", "0", "--controllers", "extended-jacobian", "--out",
                        str(out), "--set", f"fmu.path={planar4r_fmu}", "--set",
                        "output.plots=false", "--set", "cosim.duration=0.5")
    assert result.returncode == 0, result.stderr
    header = (out / "tasks" / "t000.toml").read_text().splitlines()[0]
    assert float(header.split("certified clearance ")[1].split(" mm")[0]) >= 5.0
    assert "| extended-jacobian | 1 |" in (out / "suite.md").read_text()


SAMPLE = 16
"""Path-valid candidates of the seed-2026 suite compared (benchmarks/planner.py: all)."""


def test_on_three_joints_the_planner_agrees_with_the_exact_grid() -> None:
    arm = Arm(parse_config({}))
    agree, compared, candidate = 0, 0, 0
    while compared < SAMPLE:
        task = draw_task(2026, candidate, arm)
        candidate += 1
        if task is None:
            continue
        path = HalfCircle(task.radius, task.center, task.duration)
        circles = protected_circles(_task_config(arm.cfg, task))
        if path_problems(arm.model, path, circles, task.duration, samples=401):
            continue
        grid = certify(arm.model, path, circles, task.duration, None, CERTIFIED_MARGIN)
        planned = plan_self_motion(arm.model, path, circles, task.duration, None,
                                   CERTIFIED_MARGIN)
        compared += 1
        agree += grid.feasible == planned.certified
        if planned.certified:  # never more than the exact grid's best bottleneck
            assert planned.clearance_m <= grid.clearance_m + 1e-3
    assert agree >= SAMPLE - 1, f"{agree} of {SAMPLE}"
