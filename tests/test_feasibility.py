"""Feasibility checks on the default task and on tasks broken on purpose (real IPOPT)."""

from __future__ import annotations

import math
import re

import casadi as ca
import numpy as np
import pytest

from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.robot import PUMA560, ArmModel
from selfmotion.robot.feasibility import (
    Problem,
    configuration_problems,
    path_problems,
    reachable_within_limits,
)
from selfmotion.robot.initial import constrained_minimum
from selfmotion.robot.obstacles import ProtectedCircle, anti_collision

MODEL = ArmModel(PUMA560)
TRAJ = HalfCircle(0.23, (0.72, 0.14), 2.0)
DURATION = 2.0
CIRCLES = [ProtectedCircle("obstacle", (0.22, 0.12), 0.08),
           ProtectedCircle("virtual", (0.72, 0.14), 0.20)]
LIMITS = MODEL.params.free_joint_limits
X0 = TRAJ(0.0)[0]
Q_LEAST_NORM = constrained_minimum(MODEL, X0)
"""½qᵀq-minimal q with x(q) = x_d(0): no zones, so it does not avoid them."""


def number_before(message: str, unit: str) -> float:
    """The number written just before `unit` in message (the first such one)."""
    match = re.search(r"(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?) ?" + re.escape(unit), message)
    assert match, f"no number in {unit} in: {message}"
    return float(match.group(1))


def only(problems: list[Problem], kind: str) -> Problem:
    assert [p.kind for p in problems] == [kind], problems
    return problems[0]


def in_box(q: np.ndarray, limits: np.ndarray) -> ca.SX:
    """g(q) ≤ 0 ⇔ q within limits, for robot.initial.constrained_minimum."""
    return ca.vertcat(ca.DM(limits[:, 0]) - q, q - ca.DM(limits[:, 1]))


def test_default_task_is_feasible() -> None:
    # A start as cosim.master makes it: on x_d(0), every link 5 mm outside every zone.
    grown = [ProtectedCircle(c.name, c.center, c.radius + 0.005) for c in CIRCLES]
    q0 = constrained_minimum(MODEL, X0, constraints=ca.vertcat(
        *[anti_collision(MODEL, c, "segment") for c in grown]))
    assert path_problems(MODEL, TRAJ, CIRCLES, DURATION) == []
    assert configuration_problems(MODEL, q0, CIRCLES, LIMITS, X0) == []
    # Without the zones in mind the least-norm start cuts through the virtual zone.
    inside = configuration_problems(MODEL, Q_LEAST_NORM, CIRCLES, LIMITS, X0)
    assert {p.kind for p in inside} == {"start-in-zone"}
    assert all("'virtual'" in p.message for p in inside)
    assert reachable_within_limits(MODEL, TRAJ, DURATION, LIMITS) == []


def test_obstacle_on_the_path() -> None:
    center = TRAJ(1.0)[0]
    rock = ProtectedCircle("rock", (float(center[0]), float(center[1])), 0.08)
    p = only(path_problems(MODEL, TRAJ, CIRCLES + [rock], DURATION), "path-in-zone")
    assert "'rock'" in p.message and "hand" in p.message
    assert number_before(p.message, "mm inside") == pytest.approx(80.0, abs=0.01)
    # The path (α = π ± 2·asin(r/2R)) enters the zone at t0 with ½·(4π/T²)·t0² = π/2 − δ.
    delta = 2 * math.asin(0.08 / (2 * 0.23))
    t_in = math.sqrt((math.pi / 2 - delta) / (0.5 * 4 * math.pi / DURATION**2))
    assert p.time_s == pytest.approx(t_in, abs=1.5e-3)
    span = re.search(r"t in \[([\d.]+), ([\d.]+)\] s", p.message)
    assert span, p.message
    assert float(span.group(1)) == pytest.approx(t_in, abs=1.5e-3)
    assert float(span.group(2)) == pytest.approx(DURATION - t_in, abs=1.5e-3)


def test_path_through_a_zone_twice() -> None:
    ends = ProtectedCircle("ends", (0.80, 0.14), 0.25)  # holds both end points, not the middle
    p = only(path_problems(MODEL, TRAJ, [ends], DURATION), "path-in-zone")
    assert "2 spans" in p.message and "'ends'" in p.message
    assert p.time_s == 0.0
    assert p.message.count("] s") == 2 and "2] s" in p.message
    depth = 0.25 - math.hypot(0.08, 0.23)
    assert number_before(p.message, "mm inside") == pytest.approx(depth * 1e3, rel=1e-3)


def test_zone_over_the_shoulder() -> None:
    base = ProtectedCircle("base", (0.03, -0.02), 0.05)
    p = only(path_problems(MODEL, TRAJ, [base], DURATION), "shoulder-in-zone")
    assert "'base'" in p.message and "upper arm" in p.message
    depth = 0.05 - math.hypot(0.03, 0.02)
    assert number_before(p.message, "mm inside") == pytest.approx(depth * 1e3, rel=1e-3)


def test_start_inside_a_zone() -> None:
    elbow = MODEL.joint_points(Q_LEAST_NORM, MODEL.p0).full()[:, 1]
    zone = ProtectedCircle("elbow_zone", (float(elbow[0]), float(elbow[1])), 0.05)
    problems = configuration_problems(MODEL, Q_LEAST_NORM, [zone], LIMITS, X0)
    assert [p.kind for p in problems] == ["start-in-zone"] * 2
    assert "upper_arm" in problems[0].message and "forearm" in problems[1].message
    for p in problems:
        assert "'elbow_zone'" in p.message
        assert number_before(p.message, "mm inside") == pytest.approx(50.0, abs=1e-6)


def test_start_off_the_path() -> None:
    q = Q_LEAST_NORM + np.array([0.1, 0.0, 0.0])
    p = only(configuration_problems(MODEL, q, [], LIMITS, X0), "start-off-path")
    miss = np.linalg.norm(MODEL.fk(q, MODEL.p0).full().ravel() - X0)
    assert miss > 0.01
    assert number_before(p.message, "mm from") == pytest.approx(miss * 1e3, rel=1e-3)
    assert "x_d(0) = [0.72, 0.37] m" in p.message
    assert configuration_problems(MODEL, Q_LEAST_NORM, [], LIMITS, X0) == []


def test_joint_outside_its_range() -> None:
    q = Q_LEAST_NORM.copy()
    q[2] = 2.0  # q3's range is ±100° = ±1.745 rad
    p = only(configuration_problems(MODEL, q, [], LIMITS), "joint-range")
    assert p.message.startswith("q3 = 2 rad")
    assert number_before(p.message, "°)") == pytest.approx(math.degrees(2.0), rel=1e-3)
    assert "[-1.745, 1.745] rad" in p.message and "[-100, 100]°" in p.message
    assert configuration_problems(MODEL, q, [], None) == []


def test_path_outside_a_narrow_joint_range() -> None:
    limits = LIMITS.copy()
    limits[0] = (0.0, 0.05)
    p = only(reachable_within_limits(MODEL, TRAJ, DURATION, limits), "path-outside-joint-range")
    assert "q1 at its upper bound 0.05 rad" in p.message
    times = np.linspace(0.0, DURATION, 41)
    assert p.time_s is not None and 0.0 < p.time_s <= DURATION
    k = int(np.flatnonzero(times == p.time_s)[0])
    # Independently: within the box the sample before is reachable, this one is not.
    q_before = constrained_minimum(MODEL, TRAJ(times[k - 1])[0],
                                   constraints=in_box(MODEL.q, limits))
    assert np.all(q_before >= limits[:, 0] - 1e-6) and np.all(q_before <= limits[:, 1] + 1e-6)
    with pytest.raises(ValueError):
        constrained_minimum(MODEL, TRAJ(p.time_s)[0], constraints=in_box(MODEL.q, limits))
    # The miss it reports is the closest any q in the box gets (a grid comes close from above).
    grid = np.stack(np.meshgrid(*[np.linspace(lo, hi, n) for (lo, hi), n
                                  in zip(limits, (3, 121, 121), strict=True)]), -1)
    tool = MODEL.fk.map(grid[..., 0].size)(grid.reshape(-1, 3).T, MODEL.p0).full()
    grid_miss = np.min(np.linalg.norm(tool - TRAJ(p.time_s)[0][:, None], axis=0))
    miss = number_before(p.message, "mm with")
    assert miss > 1.0
    assert miss * 1e-3 <= grid_miss + 1e-6 and grid_miss - miss * 1e-3 < 5e-3


@pytest.mark.parametrize("example", ["paper_fig5_extended_jacobian.toml", "qp_osqp.toml"])
def test_a_run_longer_than_its_path_is_not_refused(example: str, fmu_path) -> None:  # noqa: ANN001
    """The self-motion grid samples the path (to T; x_d and a plan are held after it), not
    the run: a 190 s run of a 2 s path has the 2 s run's start, where the grid once had two
    samples on the path and refused the task as infeasible."""
    from pathlib import Path

    from selfmotion.cosim.config import load_config
    from selfmotion.cosim.run.master import prepare

    config = Path(__file__).parent.parent / "examples" / example
    starts = [prepare(load_config(config, [f"fmu.path={fmu_path}", f"cosim.duration={d}"]),
                      lambda m: None).q0 for d in (2.0, 190.0)]
    np.testing.assert_array_equal(starts[0], starts[1])
