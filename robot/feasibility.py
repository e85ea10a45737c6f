"""Checks, before any simulation, that say why a task cannot be done.

Every check returns a list of `Problem` (empty: nothing found). Clearance is the exact
distance from a circle's centre to a link segment minus its protected radius (negative:
inside the zone), as in robot/obstacles.py (distance ``segment``) and cosim/loop/recorder.py.

- `path_problems`: the path itself, x_d(t), or the fixed shoulder inside a zone;
- `configuration_problems`: one configuration (usually q0) off the path, inside a zone or
  outside the joint ranges;
- `reachable_within_limits`: path points that no configuration within the joint ranges
  reaches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

from selfmotion.robot.model import ArmModel
from selfmotion.robot.obstacles import (
    SELF_SAFETY,
    ProtectedCircle,
    segment_squared_distance,
    squared_distance,
)


class Trajectory(Protocol):
    """x_d(t), e.g. `cosim.trajectory.HalfCircle`."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_d (m), ẋ_d (m/s), ẍ_d (m/s²) at t (s)."""
        ...

    def positions(self, times: np.ndarray) -> np.ndarray:
        """x_d at each of K times (s): K×2, m, as `__call__` gives them."""
        ...

TOLERANCE = 1e-9
"""A zone counts as entered when it is entered by more than this, m (its boundary touched
is round-off: a path on the virtual circle itself, with d_s2 = 0)."""
START_TOLERANCE = 1e-6
"""|x(q0) − x_d(0)| above this is "start-off-path", m."""
REACH_TOLERANCE = 1e-7
"""A path point is reached when |x(q) − x_d| is at most this, m."""
ACTIVE_BOUND = 1e-6
"""A joint closer than this to a bound counts as at the bound, rad."""
PROBLEM_KINDS = ("path-in-zone", "shoulder-in-zone", "start-in-zone", "start-self-collision",
                 "start-off-path", "joint-range", "path-outside-joint-range", "no-start")
"""What a `Problem` may be."""
GUESS_SPREAD = 0.5
"""Initial guesses sit at mid ± this fraction of each joint's half range."""
GUESS_SIGNS = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
"""Signs of the 4 spread guesses of a 3-joint arm: each joint both ways, each pair of
joints all 4 ways; longer arms repeat the pattern along the chain."""


@dataclass(frozen=True)
class Problem:
    """One reason the task cannot be done."""

    kind: str
    """One of PROBLEM_KINDS: "path-in-zone", "shoulder-in-zone", "start-in-zone",
    "start-self-collision", "start-off-path", "joint-range", "path-outside-joint-range" or
    "no-start" (no start configuration was found)."""
    message: str
    """One sentence for the user, with names, times (s), depths (mm) and units."""
    time_s: float | None = None
    """The first time it occurs, s (None: not tied to a time)."""


def _num(v: float) -> str:
    return f"{v + 0.0:.4g}"  # + 0.0: no "-0"


def _vec(x: np.ndarray) -> str:
    return "[" + ", ".join(_num(float(v)) for v in x) + "]"


def _zone(circle: ProtectedCircle) -> str:
    return (f"zone '{circle.name}' (centre {_vec(np.asarray(circle.center))} m, "
            f"protected radius {_num(circle.radius * 1e3)} mm)")


def _spans(times: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """[first, last] sample time of each run of True in mask, s."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(times[a]), float(times[b])) for a, b in zip(starts, stops, strict=True)]


def _spans_text(spans: list[tuple[float, float]]) -> str:
    text = " and ".join(f"[{_num(a)}, {_num(b)}] s" for a, b in spans)
    return f"t in {text}" if len(spans) == 1 else f"{len(spans)} spans, t in {text}"


def _limits(joint_limits: np.ndarray, n: int) -> np.ndarray:
    limits = np.asarray(joint_limits, dtype=float)
    if limits.shape != (n, 2) or np.any(limits[:, 0] > limits[:, 1]):
        raise ValueError(f"joint_limits must be {n}×2 [[q_min, q_max]] with q_min <= q_max, "
                         "rad")
    return limits


def _clearance(circle: ProtectedCircle, a: np.ndarray, b: np.ndarray, radius: float) -> float:
    """Exact distance from the circle's centre to the segment [a, b] minus its radius and the
    link's capsule `radius`, m."""
    d2 = squared_distance(ca.DM(circle.center), ca.DM(a), ca.DM(b), "segment")
    return math.sqrt(float(d2)) - circle.radius - radius


def path_problems(model: ArmModel, trajectory: Trajectory, circles: list[ProtectedCircle],
                  duration: float, samples: int = 2001) -> list[Problem]:
    """"shoulder-in-zone" and "path-in-zone" for x_d(t) sampled on [0, duration] s.

    The shoulder does not move, so a zone around it holds the upper arm in every
    configuration; the tool point is on x_d(t), so a zone around x_d(t) holds the hand (a
    zone's radius grows by those links' capsule radii).
    """
    radii = model.params.radii
    times = np.linspace(0.0, duration, samples)
    path = trajectory.positions(times)
    shoulder = model.joint_points(np.zeros(model.n), model.p0).full()[:, 0]
    problems = []
    for circle in circles:
        center = np.asarray(circle.center, dtype=float)
        depth = circle.radius + radii[0] - float(np.linalg.norm(shoulder - center))
        if depth > TOLERANCE:
            problems.append(Problem(
                "shoulder-in-zone",
                f"the shoulder at {_vec(shoulder)} m is {_num(depth * 1e3)} mm inside "
                f"{_zone(circle)}, so the upper arm is in it in every configuration"))
    for circle in circles:
        depths = circle.radius + radii[-1] - np.linalg.norm(path - np.asarray(circle.center),
                                                             axis=1)
        inside = depths > TOLERANCE
        if inside.any():
            spans = _spans(times, inside)
            problems.append(Problem(
                "path-in-zone",
                f"the path x_d(t) is up to {_num(float(depths.max()) * 1e3)} mm inside "
                f"{_zone(circle)} for {_spans_text(spans)}, so the hand, which ends at the "
                f"tool point, must enter it", spans[0][0]))
    return problems


def configuration_problems(model: ArmModel, q: np.ndarray, circles: list[ProtectedCircle],
                           joint_limits: np.ndarray | None, x_target: np.ndarray | None = None,
                           what: str = "q0") -> list[Problem]:
    """"start-off-path", "start-in-zone", "start-self-collision" and "joint-range" for one
    configuration q (rad).

    x_target (m) is where the tool point must be (x_d(0)); joint_limits is n×2 [[q_min,
    q_max]] in rad; `what` names q in the messages.
    """
    q = np.asarray(q, dtype=float).ravel()
    if q.shape != (model.n,):
        raise ValueError(f"{what} must have {model.n} entries (one per joint), rad")
    problems = []
    if x_target is not None:
        x = model.fk(q, model.p0).full().ravel()
        target = model.params.target(np.asarray(x_target, dtype=float).ravel())
        distance = float(np.linalg.norm(x - target))
        if distance > START_TOLERANCE:
            problems.append(Problem(
                "start-off-path",
                f"x({what}) = {_vec(x)} m is {_num(distance * 1e3)} mm from "
                f"x_d(0) = {_vec(target)} m, so the tool point does not start on the path",
                0.0))
    points = model.joint_points(q, model.p0).full()
    radii = model.params.radii
    for circle in circles:
        for i, link in enumerate(model.link_names):
            clearance = _clearance(circle, points[:, i], points[:, i + 1], radii[i])
            if clearance < -TOLERANCE:
                problems.append(Problem(
                    "start-in-zone",
                    f"at {what} = {_vec(q)} rad the {link} (from {_vec(points[:, i])} m to "
                    f"{_vec(points[:, i + 1])} m) is {_num(-clearance * 1e3)} mm inside "
                    f"{_zone(circle)}"))
    for i, j in model.params.self_collision:
        a1, b1, a2, b2 = (ca.DM(points[:, k]) for k in (i, i + 1, j, j + 1))
        gap = math.sqrt(float(segment_squared_distance(a1, b1, a2, b2, "segment"))) \
            - radii[i] - radii[j] - SELF_SAFETY
        if gap < -TOLERANCE:
            problems.append(Problem(
                "start-self-collision",
                f"at {what} = {_vec(q)} rad the {model.link_names[i]} and the "
                f"{model.link_names[j]} are {_num(-gap * 1e3)} mm closer than the "
                f"{_num(SELF_SAFETY * 1e3)} mm kept between the arm's own links"))
    if joint_limits is not None:
        for i, (lo, hi) in enumerate(_limits(joint_limits, model.n)):
            if not lo <= q[i] <= hi:
                problems.append(Problem(
                    "joint-range",
                    f"q{i + 1} = {_num(q[i])} rad ({_num(math.degrees(q[i]))}°) of {what} is "
                    f"outside its range [{_num(lo)}, {_num(hi)}] rad "
                    f"([{_num(math.degrees(lo))}, {_num(math.degrees(hi))}]°)"))
    return problems


def spread_guesses(limits: np.ndarray) -> list[np.ndarray]:
    """The middle of the joint ranges (n×2, rad) and 4 points spread inside them
    (GUESS_SPREAD, GUESS_SIGNS)."""
    mid, half = limits.mean(axis=1), (limits[:, 1] - limits[:, 0]) / 2
    n = len(limits)
    signs = np.tile(GUESS_SIGNS, (1, -(-n // 3)))[:, :n]
    return [mid, *(mid + GUESS_SPREAD * half * s for s in signs)]


def _active_bounds(q: np.ndarray, limits: np.ndarray) -> str:
    active = []
    for i, (lo, hi) in enumerate(limits):
        for side, bound in (("lower", lo), ("upper", hi)):
            if abs(q[i] - bound) < ACTIVE_BOUND:
                active.append(f"q{i + 1} at its {side} bound {_num(bound)} rad "
                              f"({_num(math.degrees(bound))}°)")
    if not active:
        return "no joint at a bound, so the point is beyond the arm's reach"
    return ", ".join(active)


def _closest(model: ArmModel, target: np.ndarray, limits: np.ndarray,
             guesses: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """q within limits (rad) that brings the tool point closest to target, and that miss, m.

    IPOPT's answer to an infeasible x(q) = x_d minimises another measure of the violation,
    so the closest point is found again with min ½|x(q) − x_d|² (in mm²) from each guess.
    """
    q, x_d = model.q, ca.SX.sym("x_d", model.params.dimension)
    miss_mm = 1e3 * (model.fk(q, model.p0) - model.params.target(x_d))
    solver = ca.nlpsol("closest", "ipopt", {"x": q, "p": x_d, "f": 0.5 * ca.sumsqr(miss_mm)},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})
    best_q, best_miss = guesses[0], math.inf
    for guess in guesses:
        sol = solver(x0=guess, p=target, lbx=limits[:, 0], ubx=limits[:, 1])
        q_sol = np.clip(sol["x"].full().ravel(), limits[:, 0], limits[:, 1])
        miss = float(np.linalg.norm(model.fk(q_sol, model.p0).full().ravel()
                                    - model.params.target(target)))
        if miss < best_miss:
            best_q, best_miss = q_sol, miss
    return best_q, best_miss


def reachable_within_limits(model: ArmModel, trajectory: Trajectory, duration: float,
                            joint_limits: np.ndarray, samples: int = 41) -> list[Problem]:
    """"path-outside-joint-range": sampled times in [0, duration] s where no q within
    joint_limits (n×2, rad) puts the tool point on x_d(t) to REACH_TOLERANCE.

    One IPOPT solver, min ½|q − mid|² s.t. x(q) = x_d with box bounds, is solved at each t
    from the previous solution, then the range's centre and 4 points spread inside the box,
    until one reaches x_d. For the first unreachable t the message gives the closest
    configuration within the limits, its miss (mm) and the joint bounds it sits on.
    """
    limits = _limits(joint_limits, model.n)
    lo, hi = limits[:, 0], limits[:, 1]
    mid = limits.mean(axis=1)
    q, x_d = model.q, ca.SX.sym("x_d", model.params.dimension)
    solver = ca.nlpsol("reach", "ipopt",
                       {"x": q, "p": x_d, "f": 0.5 * ca.sumsqr(q - mid),
                        "g": model.fk(q, model.p0) - model.params.target(x_d)},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})
    guesses = spread_guesses(limits)
    times = np.linspace(0.0, duration, samples)
    unreachable = np.zeros(samples, dtype=bool)
    first: tuple[float, np.ndarray, np.ndarray] | None = None
    previous: np.ndarray | None = None
    for k, t in enumerate(times):
        target = np.asarray(trajectory(float(t))[0], dtype=float)
        residual, q_best = math.inf, mid
        for guess in ([previous] if previous is not None else []) + guesses:
            sol = solver(x0=guess, p=target, lbx=lo, ubx=hi, lbg=0, ubg=0)
            q_sol = np.clip(sol["x"].full().ravel(), lo, hi)
            miss = float(np.linalg.norm(model.fk(q_sol, model.p0).full().ravel()
                                        - model.params.target(target)))
            if miss < residual:
                residual, q_best = miss, q_sol
            if residual <= REACH_TOLERANCE:
                break
        reached = residual <= REACH_TOLERANCE
        previous = q_best if reached else None
        unreachable[k] = not reached
        if not reached and first is None:
            first = (float(t), target, q_best)
    if first is None:
        return []
    t0, target, q_best = first
    q_best, residual = _closest(model, target, limits, [q_best, *guesses])
    return [Problem(
        "path-outside-joint-range",
        f"with the joints within their limits the tool point cannot reach x_d(t) for "
        f"{_spans_text(_spans(times, unreachable))} ({int(unreachable.sum())} of {samples} "
        f"samples); at t = {_num(t0)} s the closest configuration q = {_vec(q_best)} rad misses "
        f"x_d = {_vec(target)} m by {_num(residual * 1e3)} mm with "
        f"{_active_bounds(q_best, limits)}", t0)]
