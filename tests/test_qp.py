"""The QP controller: its rows, its solutions, its solvers, and runs through the real FMU."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np

from selfmotion.controllers.qp import ObstacleBarrier, QPController, QPSettings
from selfmotion.cosim.config import load_config
from selfmotion.cosim.run.task import protected_circles
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.robot import ArmModel
from selfmotion.robot.obstacles import anti_collision

from test_cosim import run

EXAMPLES = Path(__file__).parent.parent / "examples"
QP = EXAMPLES / "qp_osqp.toml"
BLOCKED = EXAMPLES / "qp_blocked.toml"
CFG = load_config(QP)
MODEL = ArmModel(CFG.plant_parameters)
CIRCLES = protected_circles(CFG)
PATH = HalfCircle(CFG.trajectory.radius, CFG.trajectory.center, CFG.trajectory.duration)
RNG = np.random.default_rng(11)
Q0 = np.array([0.15275719, 0.01875429, 1.33070927])


def states(n: int, spread: float = 0.3) -> list[tuple[float, np.ndarray, np.ndarray]]:
    return [(float(RNG.uniform(0, 2)), Q0 + RNG.normal(0, spread, 3), RNG.normal(0, 1.0, 3))
            for _ in range(n)]


def test_barrier_rows_against_finite_differences_of_D() -> None:
    k0, k1 = 400.0, 40.0
    for circle in CIRCLES:
        rows = ObstacleBarrier(circle, "segment", k0, k1).rows(MODEL)
        D = anti_collision(MODEL, circle, "segment")
        f = ca.Function("f", [MODEL.q, MODEL.qd], [rows.G, rows.upper, D])
        for _, q, qd in states(5):
            G, upper, D0 = (np.array(v) for v in f(q, qd))
            D_of = ca.Function("D", [MODEL.q], [D])
            eps = 1e-6
            grad = np.array([(np.array(D_of(q + eps * e)) - np.array(D_of(q - eps * e)))
                             .ravel() / (2 * eps) for e in np.eye(3)]).T
            # The rows are normalised: G = ∇D/‖∇D‖.
            norm = np.linalg.norm(grad, axis=1, keepdims=True)
            np.testing.assert_allclose(G, grad / norm, atol=1e-6)
            # upper·‖∇D‖ = −q̇ᵀ∇²D q̇ − k1 ∇D·q̇ − k0 D, the curvature from D along q̇.
            e2 = 1e-4
            curvature = (np.array(D_of(q + e2 * qd)) - 2 * D0
                         + np.array(D_of(q - e2 * qd))).ravel() / e2**2
            expected = -curvature - k1 * grad @ qd - k0 * D0.ravel()
            np.testing.assert_allclose(upper.ravel() * norm.ravel(), expected, rtol=1e-4,
                                       atol=1e-4)


def _violation(controller: QPController, z: np.ndarray) -> float:
    """Largest row violation, relative to 1 + |bound| (torque rows are in N·m)."""
    _, A = controller.hard.matrices()
    r = A @ z
    lower, upper = controller.hard.data.outputs[3], controller.hard.data.outputs[4]
    with np.errstate(invalid="ignore"):
        above = np.where(np.isfinite(upper), (r - upper) / (1 + np.abs(upper)), 0)
        below = np.where(np.isfinite(lower), (lower - r) / (1 + np.abs(lower)), 0)
    return float(max(np.max(above), np.max(below), 0.0))


def test_solutions_satisfy_every_row() -> None:
    ours = QPController(MODEL, PATH, 12500, 111.8, CIRCLES, dataclasses.replace(
        QPSettings(), joint_position_limits=False))
    defaults = QPController(MODEL, PATH, 12500, 111.8, CIRCLES, dataclasses.replace(
        QPSettings(), joint_position_limits=False, eps=1e-3, check_termination=25))
    worst_ours = worst_defaults = 0.0
    for t, q, qd in states(40, spread=0.5):
        for controller in (ours, defaults):
            controller.hard.evaluate(t, q, qd)
            solution = controller.hard.solve(controller.settings)
            if solution.status != "solved":  # random states: many have no hard solution
                continue
            violation = _violation(controller, solution.x)
            # The solver's own residual (OSQP: ‖Az − proj(Az)‖∞) bounds the rows' violation.
            assert violation <= solution.primal_residual + 1e-12
            if controller is ours:
                worst_ours = max(worst_ours, violation)
            else:
                worst_defaults = max(worst_defaults, violation)
    assert worst_ours < 1e-6
    assert worst_defaults > 10 * worst_ours  # OSQP's 1e-3 lets rows be violated


def test_persistent_osqp_matches_fresh_and_exact_solvers() -> None:
    sequence = [(k * 1e-3, Q0 + k * 1e-3 * np.array([0.3, -0.3, -0.9]),
                 np.array([0.3, -0.3, -0.9])) for k in range(30)]
    settings = dataclasses.replace(QPSettings(), joint_position_limits=False)
    solvers = {
        "persistent": QPController(MODEL, PATH, 12500, 111.8, CIRCLES, settings),
        "fresh osqp": QPController(MODEL, PATH, 12500, 111.8, CIRCLES,
                                   dataclasses.replace(settings, persistent=False)),
        "daqp": QPController(MODEL, PATH, 12500, 111.8, CIRCLES,
                             dataclasses.replace(settings, solver="daqp")),
        "quadprog": QPController(MODEL, PATH, 12500, 111.8, CIRCLES,
                                 dataclasses.replace(settings, solver="quadprog")),
    }
    for t, q, qd in sequence:
        taus = {name: c.torque(t, q, qd) for name, c in solvers.items()}
        for name, tau in taus.items():
            # ADMM to eps = 1e-7 against active-set and interior-point solvers: 2e-3 N·m.
            np.testing.assert_allclose(tau, taus["quadprog"], rtol=0, atol=2e-3,
                                       err_msg=name)


def test_qp_example_tracks_avoids_and_respects_torque_limits(fmu_path: Path,
                                                             tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path, config=QP)
    assert code == 0 and summary["status"] == "completed"
    assert summary["max_tracking_error_m"] <= 0.5e-3
    assert all(v >= 0 for v in summary["min_clearance_m"].values())
    assert summary["torque_limit_violations"] == 0
    qp = summary["qp"]
    assert qp["solver"] == "osqp" and qp["infeasible_steps"] == 0
    assert qp["median_solve_us"] > 0 and qp["p99_solve_us"] >= qp["median_solve_us"]
    with (tmp_path / "results.csv").open() as f:
        header = next(csv.reader(f))
    assert {"qp_solve_us", "qp_iterations", "qp_violation", "qp_soft"} <= set(header)


def test_blocked_trajectory_keeps_out_and_gives_up_tracking(fmu_path: Path,
                                                           tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path / "refused", "output.plots=false", config=BLOCKED)
    assert code == 2 and summary["status"] == "infeasible"
    assert "zone 'blocker'" in summary["reason"] and "[0.958, 1.042] s" in summary["reason"]
    assert [p["kind"] for p in summary["problems"]] == ["path-in-zone"]
    code, summary = run(fmu_path, tmp_path, "output.plots=false", config=BLOCKED, force=True)
    # Forced: it keeps out, so it cannot track; the run completes and fails its tracking.
    assert code == 5 and summary["status"] == "completed"
    assert [f["requirement"] for f in summary["verdict"]["failed"]] == ["max_tracking_error_m"]
    assert all(v >= 0 for v in summary["min_clearance_m"].values())
    assert summary["min_clearance_m"]["blocker"] < 0.01  # it did press against the blocker
    assert summary["max_tracking_error_m"] > 0.01  # and gave up tracking there
    assert summary["torque_limit_violations"] == 0


def test_start_inside_a_zone_uses_the_soft_qp(fmu_path: Path, tmp_path: Path) -> None:
    """q0 at x_d(0) with the forearm 32 mm inside the obstacle's zone: no hard solution."""
    start = ("plant.q0=[-0.30882829, 0.69351749, 2.06390178]", "cosim.duration=0.3",
             "stability.check=false", "output.plots=false")
    code, summary = run(fmu_path, tmp_path / "refused", *start, config=QP)
    assert code == 2 and summary["problems"][0]["kind"] == "start-in-zone"
    assert "the upper_arm" in summary["reason"] and "32.54 mm inside zone 'obstacle'" in \
        summary["reason"]
    code, summary = run(fmu_path, tmp_path, *start, config=QP, force=True)
    assert summary["min_clearance_m"]["obstacle"] < 0  # it did start inside
    assert summary["qp"]["infeasible_steps"] > 0
    assert summary["qp"]["max_constraint_violation"] > 0
    assert summary["status"] in ("completed", "diverged")
    with (tmp_path / "results.csv").open() as f:
        assert all(math.isfinite(float(v)) for row in csv.DictReader(f)
                   for k, v in row.items() if k != "qp_violation")


def test_iteration_limit_is_reported_not_raised(fmu_path: Path, tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path, "qp.max_iter=1", "cosim.duration=0.05",
                        "stability.check=false", "output.plots=false", force=True, config=QP)
    assert summary["status"] in ("completed", "diverged")
    assert summary["qp"]["infeasible_steps"] + summary["qp"]["fallback_steps"] > 0


def test_a_qpsolvers_solver_by_name(fmu_path: Path, tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path, "qp.solver=daqp", "cosim.duration=0.3",
                        "stability.check=false", "output.plots=false", config=QP)
    assert code == 0 and summary["qp"]["solver"] == "daqp"
    assert summary["max_tracking_error_m"] < 1e-4


def test_an_enormous_input_does_not_break_the_next_steps(fmu_path: Path) -> None:
    """q[1] = 1e308 poisons OSQP's iterate: that step falls back, the next solves afresh
    (it stuck in the fallback before)."""
    from selfmotion.cosim.run.master import prepare

    setup = prepare(load_config(Path(__file__).parent.parent / "examples" / "qp_osqp.toml",
                                [f"fmu.path={fmu_path}"]), lambda m: None)
    qp, q0, rest = setup.controller, setup.q0, np.zeros(3)
    qp.reset()
    fallback = []
    for q in (q0, q0 + [1e308, 0.0, 0.0], q0, q0):
        tau = qp.torque(0.1, q, rest)
        fallback.append(qp.diagnostics()[4])
    assert fallback == [0.0, 1.0, 0.0, 0.0] and np.all(np.isfinite(tau))
