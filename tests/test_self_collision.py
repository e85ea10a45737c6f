"""Self-collision (robot/obstacles.py `self_collision`): the segment–segment distance, the
Panda's pairs, the QP's rows, the start and the planner's checks, and a run judged on it."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from selfmotion.controllers.qp_constraints import SelfCollisionBarrier
from selfmotion.cosim.config import ConfigError, load_config
from selfmotion.cosim.run.master import run
from selfmotion.cosim.studies.suite import failure_class
from selfmotion.robot import PRESETS, ArmModel
from selfmotion.robot.feasibility import configuration_problems
from selfmotion.robot.obstacles import SELF_SAFETY, segment_squared_distance, self_collision
from selfmotion.robot.planner import configurations_at

RNG = np.random.default_rng(2026)
PANDA = PRESETS["panda"]
MODEL = ArmModel(PANDA)
SYMBOLS = [ca.SX.sym(name, 3) for name in ("a1", "b1", "a2", "b2")]
DISTANCE = {d: ca.Function("d", SYMBOLS, [ca.sqrt(segment_squared_distance(*SYMBOLS, d))])
            for d in ("segment", "smooth-segment")}


def brute_force(a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray,
                samples: int = 401) -> float:
    """The smallest distance between points sampled along both segments, m."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    first, second = a1 + s * (b1 - a1), a2 + s * (b2 - a2)
    return float(np.min(np.linalg.norm(first[:, None] - second[None], axis=2)))


def segments() -> list[tuple[np.ndarray, ...]]:
    """Random pairs of segments, parallel and crossing ones among them."""
    pairs = []
    for k in range(150):
        a1, b1, a2, b2 = RNG.normal(size=(4, 3))
        if k % 5 == 0:  # parallel
            b2 = a2 + (b1 - a1) * RNG.normal()
        if k % 7 == 0:  # touching at an end
            a2 = a1 + 1e-3 * RNG.normal(size=3)
        if k % 11 == 0:  # crossing inside both
            a2, b2 = 0.5 * (a1 + b1) - (b2 - a2) / 2, 0.5 * (a1 + b1) + (b2 - a2) / 2
        if k % 13 == 0:  # a segment of no length: a point
            b2 = a2.copy()
        if k % 17 == 0:
            b1 = a1.copy()
        pairs.append((a1, b1, a2, b2))
    return pairs


def test_the_segment_distance_is_the_exact_minimum() -> None:
    for a1, b1, a2, b2 in segments():
        exact = float(DISTANCE["segment"](a1, b1, a2, b2))
        sampled = brute_force(a1, b1, a2, b2)
        # No sampled pair of points is closer; the sampling's spacing bounds the gap.
        assert exact <= sampled + 1e-12
        spacing = max(np.linalg.norm(b1 - a1), np.linalg.norm(b2 - a2)) / 400
        assert sampled - exact <= spacing


def test_the_smooth_distance_is_never_below_the_exact_one() -> None:
    """Its clamped parameters stay inside both segments, so it measures two points of them:
    never closer than the exact distance (the reported clearance's), never a false alarm."""
    for a1, b1, a2, b2 in segments():
        exact = float(DISTANCE["segment"](a1, b1, a2, b2))
        assert float(DISTANCE["smooth-segment"](a1, b1, a2, b2)) >= exact - 1e-12


def panda_points(q: np.ndarray) -> np.ndarray:
    """The Panda's link points (3×6: shoulder, elbow, frame 4, wrist, flange, tool point)
    from its DH table with numbers (ArmParameters.transforms), not the CasADi model."""
    frames = PANDA.transforms(np.asarray(q, dtype=float))
    tool = frames[-1][:3, 3] + PANDA.tool_length * frames[-1][:3, PANDA.tool_axis]
    return np.column_stack([*(frames[k][:3, 3] for k in PANDA.point_frames), tool])


def gaps(points: np.ndarray, i: int, j: int, samples: int = 201) -> float:
    """The gap between link segments i and j's capsules, m (to 1 mm: the links' points are
    at most 2 mm apart)."""
    radii = PANDA.radii
    return brute_force(points[:, i], points[:, i + 1], points[:, j], points[:, j + 1],
                       samples) - radii[i] - radii[j]


def random_configurations(count: int) -> np.ndarray:
    limits = PANDA.free_joint_limits
    return limits[:, 0] + RNG.random((count, PANDA.n)) * (limits[:, 1] - limits[:, 0])


def test_the_pandas_pairs_are_the_capsules_that_can_meet() -> None:
    """Within the joint ranges each listed pair meets somewhere; every other non-adjacent
    pair meets nowhere or everywhere (the upper arm and the forearm, at the elbow)."""
    S = PANDA.segments
    met = {(i, j): [] for i in range(S) for j in range(i + 2, S)}
    for q in random_configurations(1500):
        points = panda_points(q)
        for i, j in met:
            met[i, j].append(gaps(points, i, j, 41) < 0)
    for pair, hits in met.items():
        if pair in PANDA.self_collision:
            assert any(hits) and not all(hits), pair
        else:
            assert all(hits) or not any(hits), pair


def test_the_barrier_rows_against_finite_differences() -> None:
    k0, k1 = 1600.0, 80.0
    rows = SelfCollisionBarrier("segment", k0, k1).rows(MODEL)
    D = self_collision(MODEL, "segment")
    f = ca.Function("f", [MODEL.q, MODEL.qd], [rows.G, rows.upper, D, ca.jacobian(D, MODEL.q)])
    D_of = ca.Function("D", [MODEL.q], [D])
    for q in random_configurations(5):
        qd = RNG.normal(size=PANDA.n)
        G, upper, D0, exact = (np.array(v) for v in f(q, qd))
        eps = 1e-6
        grad = np.array([(np.array(D_of(q + eps * e)) - np.array(D_of(q - eps * e))).ravel()
                         / (2 * eps) for e in np.eye(PANDA.n)]).T
        # The rows are normalised, G = ∇D/(‖∇D‖ + 1e-9) (a pair whose closest points are
        # the ends of the segment between them has ∇D = 0: its gap cannot change).
        np.testing.assert_allclose(exact, grad, atol=1e-7)
        norm = np.linalg.norm(exact, axis=1, keepdims=True) + 1e-9
        np.testing.assert_allclose(G * norm, exact, atol=1e-12)
        e2 = 1e-4
        curvature = (np.array(D_of(q + e2 * qd)) - 2 * D0 + np.array(D_of(q - e2 * qd))
                     ).ravel() / e2**2
        expected = -curvature - k1 * grad @ qd - k0 * D0.ravel()
        np.testing.assert_allclose(upper.ravel() * norm.ravel(), expected, rtol=1e-4,
                                   atol=1e-3)


def colliding() -> np.ndarray:
    """A configuration within the ranges whose forearm and hand are 2 cm closer than the
    gap."""
    for q in random_configurations(2000):
        if gaps(panda_points(q), 2, 4) < SELF_SAFETY - 0.02:
            return q
    raise AssertionError("no configuration folds the hand onto the forearm")


def test_a_start_inside_a_pair_is_named() -> None:
    q = colliding()
    problems = configuration_problems(MODEL, q, [], None)
    assert [p.kind for p in problems] == ["start-self-collision"], problems
    assert "forearm and the hand" in problems[0].message


def test_the_planners_clearance_is_the_pairs_gap() -> None:
    """With no zones, a configuration's clearance is its smallest pair's gap beyond
    SELF_SAFETY, as measured here by sampling."""
    postures = np.vstack([colliding(), random_configurations(3)])
    x = MODEL.fk(postures[0], MODEL.p0).full().ravel()
    z, clearance = configurations_at(MODEL, [], x, None, postures)
    for q, measured in zip(z, clearance, strict=True):
        if np.isfinite(measured):
            points = panda_points(q)
            expected = min(gaps(points, i, j) for i, j in PANDA.self_collision) - SELF_SAFETY
            assert measured == pytest.approx(expected, abs=2e-4)
    assert clearance[0] < 0


FOLDING = Path(__file__).parent / "data" / "panda_folds_its_wrist.toml"


def test_a_run_that_folds_the_wrist_fails_on_self_collision(tmp_path: Path,
                                                            panda_fmu: Path) -> None:
    """The pseudo-inverse (h does not reach it) folds the Panda's hand onto its forearm on
    this task: the results' self-collision clearances are the capsules' gaps of its q (as
    measured here), the verdict fails on them and the suite classes it self-collision."""
    cfg = load_config(FOLDING, [f"fmu.path={json.dumps(str(panda_fmu))}",
                                "stability.check=false"])
    summary = run(cfg, tmp_path / "run", log=lambda _: None)
    data = np.genfromtxt(tmp_path / "run" / "results.csv", delimiter=",", names=True,
                         deletechars="")
    columns = [f"clearance.self.{name}" for name in PANDA.pair_names]
    assert set(columns) <= set(data.dtype.names)
    q = np.column_stack([data[f"q[{i}]"] for i in range(1, PANDA.n + 1)])
    for k in np.linspace(0, len(q) - 1, 12).astype(int):
        points = panda_points(q[k])
        for column, (i, j) in zip(columns, PANDA.self_collision, strict=True):
            assert data[column][k] == pytest.approx(gaps(points, i, j) - SELF_SAFETY,
                                                    abs=2e-4)
    lowest = min(float(data[c].min()) for c in columns)
    assert summary["min_clearance_m"]["self"] == pytest.approx(lowest, abs=1e-12)
    assert lowest < 0
    failed = [f["requirement"] for f in summary["verdict"]["failed"]]
    assert "min_clearance_m.self" in failed
    row = {"status": summary["status"], "pass": summary["verdict"]["pass"],
           "failed": " ".join(failed)}
    assert failure_class(row) == "self-collision"


def test_self_collision_is_a_setting_and_self_no_zone_name() -> None:
    on, off = (load_config(FOLDING, [f"robot.self_collision={v}"]) for v in ("true", "false"))
    assert on.plant_parameters.self_collision == PANDA.self_collision
    assert off.plant_parameters.self_collision == ()
    with pytest.raises(ConfigError, match="'self' the arm's own links'"):
        load_config(FOLDING, ['obstacles=[{name = "self", center = [0.3, 0.3, 0.3]}]'])
