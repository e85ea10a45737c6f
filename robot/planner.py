"""A planned, certified self-motion for an arm of any redundancy (docs/method.md, "Planned
self-motions").

With the tool point held on x_d(t), an n-joint arm with an m-dimensional task keeps an
r = n − m dimensional self-motion. `plan_self_motion` finds one continuous self-motion over
the whole path by trajectory optimisation (CasADi `nlpsol`, IPOPT): configurations q_k at K
uniform sample times t_k with

    x(q_k) = x_d(t_k)                                   the task, exactly
    d_ij(q_k) ≥ r_j + margin + NLP_MARGIN               every link i outside every zone j
    d_ab(q_k) ≥ r_a + r_b + SELF_SAFETY + margin + NLP_MARGIN   every self-collision pair
    q_min ≤ q_k ≤ q_max                                 when the ranges are kept
    |q_k+1 − q_k|_∞ ≤ MAX_STEP                          bounded joint steps

minimising (1/K) Σ_k h(q_k) + MOTION_WEIGHT (K − 1) Σ_k |q_k+1 − q_k|², the discretised
∫₀¹ h ds + w ∫₀¹ |dq/ds|² ds (s = t/T; h of eq. 20): a plan that follows a minimum of h
while that stays clear, and leaves it smoothly where it does not. d_ij is the exact
distance to the link's segment (C¹ in q: the minimiser on the segment is unique and moves
continuously), so the NLP's constraint at a sample is what the re-check measures.

IPOPT is local, so it starts from several initial guesses (`STARTS`): the max–min path of a
sampled roadmap (`roadmap`: the global guess), then continuations (each sample's
configuration the nearest to the previous sample's that meets the task and the zones) from
the given start and from random postures. The first answer that passes the dense re-check
wins: between samples, the interpolated configuration is projected onto x(q) = x_d(t) by
Gauss–Newton steps (`DENSE` points per interval), and every link's exact clearance (to the
zones, and of the self-collision pairs), the joint ranges, the task and continuity are
checked there. Where IPOPT converged and the re-check fails between samples, the samples
are doubled (up to `MAX_SAMPLES`) from the dense answer.

An NLP that fails from every start is "not certified", never "infeasible": a local method
cannot prove that no self-motion exists.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import casadi as ca
import numpy as np

from selfmotion.robot.feasibility import Trajectory
from selfmotion.robot.model import ArmModel
from selfmotion.robot.obstacles import (
    SELF_SAFETY,
    ProtectedCircle,
    objective,
    segment_squared_distance,
    squared_distance,
)
from selfmotion.robot.parameters import ArmParameters

SAMPLES = 41
"""K, the NLP's sample times over the path (first try)."""
MAX_SAMPLES = 161
"""K at most, after doubling where the re-check fails between samples."""
DENSE = 5
"""Re-check points per interval between samples (the plan's resolution: 201 points at K = 41)."""
MAX_STEP = 0.3
"""rad: the largest step of any joint between samples (at K = 41)."""
NLP_MARGIN = 1e-3
"""m: the NLP keeps this beyond the asked margin at its samples, for what a link sweeps
between them."""
MOTION_WEIGHT = 0.025
"""w of ∫|dq/ds|² ds, in h's units per rad² (the 3-joint grid plan's MOTION_COST at its 201
path points)."""
POSTURE_WEIGHT = 0.1
"""Weight of |q − q_posture|² beside |q − q_previous|² in a continuation's steps."""
STARTS = 4
"""Initial guesses: the roadmap's path, the continuation from the given start, and random
postures' continuations, STARTS in all."""
ROADMAP_POSTURES = 256
"""Random postures whose self-motions the roadmap traces (`roadmap`)."""
ROADMAP_STEP = 0.5
"""rad: the largest step of any joint between two of the roadmap's neighbouring samples."""
SEED = 2026
"""The random postures' seed: a plan is the same on every run of the task."""
NEWTON_STEPS = 6
"""Gauss–Newton steps of the dense re-check's projection onto x(q) = x_d(t)."""
TASK_TOLERANCE = 1e-9
"""m: a re-checked configuration meets the task when |x(q) − x_d| is at most this."""
IPOPT: dict[str, Any] = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
         "ipopt.max_iter": 200, "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-9}


@dataclass(frozen=True)
class PlannedPath:
    """A collision-free self-motion (or the best try at one), densely re-checked."""

    certified: bool
    """Every re-checked point meets the task, the ranges and clearance ≥ margin."""
    times: np.ndarray
    """s, the dense points: (K − 1)·DENSE + 1, uniform over the path."""
    q: np.ndarray
    """rad, len(times)×n, continuous (the task met at each point to TASK_TOLERANCE where
    certified)."""
    clearance_m: float
    """The smallest exact clearance of any link to any zone over the dense points, m."""
    margin_m: float
    reason: str | None
    """Why not certified, with the time."""
    time_s: float | None
    """Where the best try first fails (None: certified)."""
    starts: int
    """Initial guesses tried (over every margin tried)."""

    def to_dict(self) -> dict:
        """A certified path as JSON (`of` reads it back)."""
        return {"times": self.times.tolist(), "q": self.q.tolist(),
                "clearance_m": self.clearance_m, "margin_m": self.margin_m}

    @classmethod
    def of(cls, data: object, n: int) -> PlannedPath | None:
        """A certified path kept by `to_dict`, or None if `data` is not one of n joints:
        finite, uniform times from 0, a clearance of at least its margin."""
        try:
            times = np.asarray(data["times"], dtype=np.float64)  # type: ignore[index]
            q = np.asarray(data["q"], dtype=np.float64)  # type: ignore[index]
            clearance = float(data["clearance_m"])  # type: ignore[index]
            margin = float(data["margin_m"])  # type: ignore[index]
        except (KeyError, TypeError, ValueError):
            return None
        if times.ndim != 1 or len(times) < 2 or q.shape != (len(times), n) or \
                not np.all(np.isfinite(q)) or times[0] != 0.0 or \
                not np.allclose(np.diff(times), times[-1] / (len(times) - 1)) or \
                not clearance >= margin > 0:
            return None
        return cls(True, times, q, clearance, margin, None, None, 0)


def plan_self_motion(model: ArmModel, trajectory: Trajectory, circles: list[ProtectedCircle],
                     duration: float, joint_limits: np.ndarray | None,
                     margin: float | Sequence[float], start: np.ndarray | None = None,
                     distance: str = "smooth-segment", starts: int = STARTS,
                     pinned: bool = False, guess: PlannedPath | None = None,
                     max_samples: int = MAX_SAMPLES) -> PlannedPath:
    """The planned self-motion over [0, duration] s keeping every link `margin` (m) outside
    every zone (module docstring), or the first of several margins (largest first) that it
    certifies: those the roadmap's bottleneck leaves room for, or all if it leaves room for
    none; from near `start` (rad; e.g. the min-h start) if given, or from `start` itself if
    `pinned`; joint_limits n×2 [[q_min, q_max]] rad, or None; `distance` is h's (eq. 20).
    `guess`, a path planned before (e.g. from another start), is the first initial guess;
    `starts` initial guesses are tried in all, with samples doubled up to `max_samples`."""
    margins = (margin,) if isinstance(margin, float | int) else tuple(margin)
    limits = None if joint_limits is None else np.asarray(joint_limits, dtype=float)
    zones = Zones.of(circles, model.params)
    rng = np.random.default_rng(SEED)
    lo, hi = (limits[:, 0], limits[:, 1]) if limits is not None else \
        (np.full(model.n, -math.pi), np.full(model.n, math.pi))
    times = np.linspace(0.0, duration, SAMPLES)
    x_d = model.params.target(trajectory.positions(times).T)
    postures = [] if start is None else [np.asarray(start, dtype=float)]
    postures += [rng.uniform(lo, hi) for _ in range(starts - 1 - len(postures))]
    first = postures[0] if pinned and postures else None
    mapped = functools.cache(lambda: roadmap(
        model, zones, x_d, limits, rng.uniform(lo, hi, (ROADMAP_POSTURES, model.n)), first))
    best: PlannedPath | None = None
    tried = margins if len(margins) == 1 else \
        [m for m in margins if m + NLP_MARGIN <= mapped()[1]] or margins
    tries = 0
    for margin in tried:
        continuations = [functools.partial(_continuation, model, zones, x_d, limits, margin,
                                           posture) for posture in postures]
        guesses: list[Callable[[], np.ndarray]] = \
            [] if guess is None else [functools.partial(_resample, guess, SAMPLES)]
        guesses.append(lambda: mapped()[0])
        guesses = (guesses + continuations)[:starts]
        best = None
        for guessed in guesses:
            tries += 1
            path = _solve(model, zones, trajectory, duration, limits, margin, distance,
                          guessed(), SAMPLES, first, max_samples)
            if path.certified:
                return dataclasses.replace(path, starts=tries)
            if best is None or (path.time_s or 0.0) > (best.time_s or 0.0):
                best = path  # the try that gets farthest along the path
    assert best is not None, "at least one start"
    return dataclasses.replace(best, reason=_not_certified(best, tries), starts=tries)


def _not_certified(path: PlannedPath, tries: int) -> str:
    where = f"at t = {path.time_s:.4g} s" if path.time_s is not None else "along the path"
    return (f"not certified: the planner found no self-motion keeping every link "
            f"{path.margin_m * 1e3:.3g} mm outside every zone in {tries} tries from its "
            f"initial guesses; the one that gets farthest fails first {where} "
            f"({path.reason}). The planner is local: the task may still be feasible")


@dataclass(frozen=True)
class Zones:
    """The protected circles as arrays: centres C (k×Z, m), radii r (Z, m), weights ρ
    (s×Z, one row per link segment)."""

    C: np.ndarray
    r: np.ndarray
    rho: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def of(cls, circles: list[ProtectedCircle], params: ArmParameters) -> Zones:
        links = params.segments
        C = np.array([c.center for c in circles], dtype=float).reshape(-1, params.dimension).T
        r = np.array([c.radius for c in circles], dtype=float)
        rho = np.array([c.rho if c.rho else (0.0,) * links for c in circles],
                       dtype=float).reshape(-1, links).T
        return cls(C, r, rho, tuple(c.name for c in circles))

    @property
    def count(self) -> int:
        return len(self.r)


class _Functions:
    """One arm's per-sample functions for a number of zones, built once
    (`_functions`): the task residual, the squared clearances, h and the projection."""

    def __init__(self, model: ArmModel, zones: int, distance: str) -> None:
        n, q = model.n, model.q
        links, k, radii = model.params.segments, model.params.dimension, model.params.radii
        m = model.fk(q, model.p0).numel()
        x = ca.SX.sym("x_d", m)
        C, R = ca.SX.sym("C", k, zones), ca.SX.sym("R", zones)
        r, rho = ca.SX.sym("r", zones), ca.SX.sym("rho", links, zones)
        points = model.joint_points(q, model.p0)
        # A capsule's radius adds to the zone's (none: the planar arms' lines, as they were).
        grown = [[R[j] + radii[i] if radii[i] else R[j] for i in range(links)]
                 for j in range(zones)]
        gaps = [squared_distance(C[:, j], points[:, i], points[:, i + 1], "segment")
                - grown[j][i]**2 for j in range(zones) for i in range(links)]
        # The self-collision pairs' gaps (robot/obstacles.py), grown like the zones' radii.
        grow = ca.SX.sym("grow")
        pairs = [(segment_squared_distance(points[:, i], points[:, i + 1], points[:, j],
                                           points[:, j + 1], "segment"),
                  radii[i] + radii[j] + SELF_SAFETY) for i, j in model.params.self_collision]
        gaps += [d2 - (gap + grow)**2 for d2, gap in pairs]
        circles = [ProtectedCircle(str(j), cast(Any, tuple(C[c, j] for c in range(k))),
                                   cast(Any, r[j]),
                                   cast(Any, tuple(rho[i, j] for i in range(links))))
                   for j in range(zones)]  # symbols where the numbers go (h in them)
        h = objective(model, circles, distance)
        task = model.fk(q, model.p0) - x
        self.m, self.n, self.zones, self.links = m, n, zones, links
        self.pairs = len(pairs)
        self.gaps = zones * links + self.pairs
        """Gap constraints of one sample: each zone's links, then the self-collision pairs."""
        self.sample = ca.Function("sample", [q, x, C, R, r, rho, grow],
                                  [task, ca.vertcat(*gaps), h])
        clear = [ca.sqrt(squared_distance(C[:, j], points[:, i], points[:, i + 1], "segment"))
                 - (r[j] + radii[i] if radii[i] else r[j])
                 for j in range(zones) for i in range(links)]
        clear += [ca.sqrt(d2) - gap for d2, gap in pairs]
        self.clearance = ca.Function("clearance", [q, C, r], [ca.vertcat(*clear)])
        self.residual = ca.Function("residual", [q, x], [task])
        J = ca.jacobian(model.fk(q, model.p0), q)
        z = q
        for _ in range(NEWTON_STEPS):
            Jz = ca.substitute(J, q, z)
            residual = ca.substitute(task, q, z)
            z = z - Jz.T @ ca.solve(Jz @ Jz.T, residual)
        self.project = ca.Function("project", [q, x], [z, ca.substitute(task, q, z)])


def _functions(model: ArmModel, zones: int, distance: str) -> _Functions:
    return _functions_of(model.params, zones, distance)


@functools.lru_cache(maxsize=16)
def _functions_of(params: ArmParameters, zones: int, distance: str) -> _Functions:
    """Built once per arm (its parameters: each run makes its own ArmModel)."""
    return _Functions(ArmModel(params), zones, distance)


def _nlp(model: ArmModel, zones: int, distance: str, samples: int) -> ca.Function:
    return _nlp_of(model.params, zones, distance, samples)


@functools.lru_cache(maxsize=16)
def _nlp_of(params: ArmParameters, zones: int, distance: str, samples: int) -> ca.Function:
    """The whole-path NLP of an arm for a number of zones and samples; p = [x_d (m×K),
    C, R (zones' radii + margin), r, ρ, the self-collision pairs' margin], x = q_0…q_K−1
    stacked."""
    f = _functions_of(params, zones, distance)
    n, m, K = f.n, f.m, samples
    Q, X = ca.MX.sym("Q", n, K), ca.MX.sym("X", m, K)
    C, R = ca.MX.sym("C", params.dimension, zones), ca.MX.sym("R", zones)
    r, rho = ca.MX.sym("r", zones), ca.MX.sym("rho", f.links, zones)
    grow = ca.MX.sym("grow")
    task, gaps, h = f.sample.map(K)(Q, X, ca.repmat(C, 1, K), ca.repmat(R, 1, K),
                                    ca.repmat(r, 1, K), ca.repmat(rho, 1, K),
                                    ca.repmat(grow, 1, K))
    steps = Q[:, 1:] - Q[:, :-1]
    cost = ca.sum2(h) / K + MOTION_WEIGHT * (K - 1) * ca.sumsqr(steps)
    g = ca.vertcat(ca.vec(task), ca.vec(gaps), ca.vec(steps))
    p = ca.vertcat(ca.vec(X), ca.vec(C), R, r, ca.vec(rho), grow)
    problem: dict[str, Any] = {"x": ca.vec(Q), "p": p, "f": cost, "g": g}
    return ca.nlpsol("plan", "ipopt", problem, {**IPOPT, "expand": True})


def _step_nlp(model: ArmModel, zones: int) -> ca.Function:
    return _step_nlp_of(model.params, zones)


@functools.lru_cache(maxsize=16)
def _step_nlp_of(params: ArmParameters, zones: int) -> ca.Function:
    """One continuation step: the q nearest to q_prev (and, by POSTURE_WEIGHT, to a
    posture) that meets the task and the zones; p = [x_d, q_prev, posture, C, R, the
    self-collision pairs' margin]."""
    f = _functions_of(params, zones, "segment")
    n, m = f.n, f.m
    q = ca.SX.sym("q", n)
    x, previous, posture = ca.SX.sym("x", m), ca.SX.sym("prev", n), ca.SX.sym("post", n)
    C, R = ca.SX.sym("C", params.dimension, zones), ca.SX.sym("R", zones)
    grow = ca.SX.sym("grow")
    task, gaps, _ = f.sample(q, x, C, R, ca.DM.zeros(zones), ca.DM.zeros(f.links, zones), grow)
    cost = ca.sumsqr(q - previous) + POSTURE_WEIGHT * ca.sumsqr(q - posture)
    return ca.nlpsol("step", "ipopt", {"x": q, "p": ca.vertcat(x, previous, posture,
                                                               ca.vec(C), R, grow), "f": cost,
                                       "g": ca.vertcat(task, gaps, q - previous)}, IPOPT)


def step_bound(samples: int) -> float:
    """rad: the largest step of a joint between two of `samples` samples (MAX_STEP at
    SAMPLES: the same joint speed however fine)."""
    return MAX_STEP * (SAMPLES - 1) / (samples - 1)


def _bounds(limits: np.ndarray | None, n: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    if limits is None:
        return np.full(n * count, -np.inf), np.full(n * count, np.inf)
    return np.tile(limits[:, 0], count), np.tile(limits[:, 1], count)


def _continuation(model: ArmModel, zones: Zones, x_d: np.ndarray,
                  limits: np.ndarray | None, margin: float, posture: np.ndarray
                  ) -> np.ndarray:
    """An initial guess (n×K at the K columns of x_d): each sample's configuration the
    nearest to the previous one's (the first's to the posture) that meets the task and the
    zones; where a step cannot, it is taken without the zones."""
    n, (m, K), Z = model.n, x_d.shape, zones.count
    gaps = _functions(model, Z, "segment").gaps
    solver = _step_nlp(model, Z)
    lbx, ubx = _bounds(limits, n, 1)
    R = zones.r + margin + NLP_MARGIN
    guess = np.empty((n, K))
    previous = posture
    for k in range(K):
        step = math.inf if k == 0 else step_bound(K)
        lbg = np.concatenate([np.zeros(m), np.zeros(gaps), np.full(n, -step)])
        ubg = np.concatenate([np.zeros(m), np.full(gaps, np.inf), np.full(n, step)])
        p = np.concatenate([x_d[:, k], previous, posture, zones.C.T.ravel(), R,
                            [margin + NLP_MARGIN]])
        sol = solver(x0=previous, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if not solver.stats()["success"]:
            lbg[m:m + gaps] = -np.inf
            sol = solver(x0=previous, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        guess[:, k] = previous = np.clip(sol["x"].full().ravel(), lbx, ubx)
    return guess


def roadmap(model: ArmModel, zones: Zones, x_d: np.ndarray, limits: np.ndarray | None,
            postures: np.ndarray, first: np.ndarray | None = None
            ) -> tuple[np.ndarray, float]:
    """A global initial guess (n×K at the K columns of x_d) and its bottleneck clearance
    (m; a lower bound of the best at the samples): each posture (M×n, rad)
    projected onto x(q) = x_d at the first sample and traced from sample to sample by the
    same projection; two configurations of consecutive samples join when no joint differs
    by more than ROADMAP_STEP, and a max–min programme over the samples picks the joined
    path of the largest bottleneck clearance (every configuration off the task or the
    ranges counts as −inf); the grid's certificate (robot/self_motion.py) with sampled
    configurations in place of the exact self-motion. With `first` (rad), the path starts
    there."""
    f = _functions(model, zones.count, "segment")
    M, K = len(postures), x_d.shape[1]
    z = postures.T
    nodes, values, came = [], [], []
    value = None
    for k in range(K):
        z, clear = _configurations(f, zones, z, x_d[:, k], limits, 3 if k == 0 else 1,
                                   first if k == 0 else None)
        if value is None:
            value, back = clear, np.zeros(M, dtype=int)
        else:
            joined = np.max(np.abs(z[:, :, None] - nodes[-1][:, None, :]), axis=0) \
                <= ROADMAP_STEP
            reach = np.where(joined, value[None, :], -np.inf)
            back = np.argmax(reach, axis=1)
            value = np.minimum(clear, reach[np.arange(M), back])
        nodes.append(z.copy())
        values.append(value)
        came.append(back)
    i = int(np.argmax(values[-1]))
    path = np.empty((model.n, K))
    for k in range(K - 1, -1, -1):
        path[:, k] = nodes[k][:, i]
        i = came[k][i]
    return path, float(values[-1].max())


def _configurations(f: _Functions, zones: Zones, z: np.ndarray, x: np.ndarray,
                    limits: np.ndarray | None, rounds: int, first: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Configurations z (n×M, rad) projected onto x(q) = x (`rounds` × NEWTON_STEPS
    Gauss–Newton steps), and each one's smallest clearance (m; −inf off the task or the
    ranges). With `first`, the first is that configuration (on the task) and the others
    count as −inf."""
    M = z.shape[1]
    target = np.repeat(x[:, None], M, axis=1)
    for _ in range(rounds):
        z, residual = (v.full() for v in f.project.map(M)(z, target))
    if first is not None:
        z[:, 0] = first
        residual[:, 0], residual[:, 1:] = 0.0, np.inf
    clear = f.clearance.map(M)(z, ca.repmat(zones.C, 1, M), ca.repmat(zones.r, 1, M)).full() \
        .min(axis=0) if f.gaps else np.full(M, np.inf)
    bad = np.linalg.norm(residual, axis=0) > TASK_TOLERANCE
    if limits is not None:
        bad |= np.any((z < limits[:, :1]) | (z > limits[:, 1:]), axis=0)
    return z, np.where(bad | ~np.isfinite(clear), -np.inf, clear)


def configurations_at(model: ArmModel, circles: list[ProtectedCircle], x: np.ndarray,
                      limits: np.ndarray | None, postures: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Configurations of the self-motion at tool point x (m): each posture (M×n, rad)
    projected onto x(q) = x, M×n, and each one's smallest clearance to the zones (M, m;
    −inf where the projection failed or leaves the ranges)."""
    zones = Zones.of(circles, model.params)
    z, clear = _configurations(_functions(model, zones.count, "segment"), zones,
                               np.asarray(postures, dtype=float).T,
                               model.params.target(np.asarray(x, dtype=float)),
                               limits, 3)
    return z.T, clear


def _solve(model: ArmModel, zones: Zones, trajectory: Trajectory, duration: float,
           limits: np.ndarray | None, margin: float, distance: str, guess: np.ndarray,
           samples: int, first: np.ndarray | None, max_samples: int = MAX_SAMPLES
           ) -> PlannedPath:
    """The whole-path NLP from `guess` (n×samples), from `first` (rad) if given, re-checked
    densely; doubled samples from the dense answer where IPOPT converged and the re-check
    fails between samples."""
    n, Z = model.n, zones.count
    while True:
        times = np.linspace(0.0, duration, samples)
        x_d = model.params.target(trajectory.positions(times).T)
        solver = _nlp(model, Z, distance, samples)
        m = x_d.shape[0]
        step = step_bound(samples)
        gaps = _functions(model, Z, distance).gaps * samples
        lbg = np.concatenate([np.zeros(m * samples), np.zeros(gaps),
                              np.full(n * (samples - 1), -step)])
        ubg = np.concatenate([np.zeros(m * samples), np.full(gaps, np.inf),
                              np.full(n * (samples - 1), step)])
        lbx, ubx = _bounds(limits, n, samples)
        if first is not None:
            lbx[:n] = ubx[:n] = first
        p = np.concatenate([x_d.T.ravel(), zones.C.T.ravel(), zones.r + margin + NLP_MARGIN,
                            zones.r, zones.rho.T.ravel(), [margin + NLP_MARGIN]])
        sol = solver(x0=guess.T.ravel(), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        Q = np.clip(sol["x"].full().ravel(), lbx, ubx).reshape(samples, n).T
        path = recheck(model, zones, trajectory, duration, limits, margin, Q)
        between = path.time_s is not None and not _at_sample(path.time_s, times)
        converged = solver.stats()["success"]  # else no resolution would help
        if not (converged or path.certified):
            path = dataclasses.replace(path, reason=f"{path.reason}; IPOPT: "
                                                    f"{solver.stats()['return_status']}")
        if path.certified or not (between and converged) or samples >= max_samples:
            return path
        samples = 2 * samples - 1
        guess = _resample(path, samples)


def _at_sample(t: float, times: np.ndarray) -> bool:
    return bool(np.min(np.abs(times - t)) <= 1e-12 * max(1.0, times[-1]))


def _resample(path: PlannedPath, samples: int) -> np.ndarray:
    """The dense answer at `samples` uniform times, n×samples (linear between points)."""
    times = np.linspace(path.times[0], path.times[-1], samples)
    return np.array([np.interp(times, path.times, path.q[:, i]) for i in range(path.q.shape[1])])


def recheck(model: ArmModel, zones: Zones, trajectory: Trajectory, duration: float,
            limits: np.ndarray | None, margin: float, Q: np.ndarray) -> PlannedPath:
    """Q (n×K, at K uniform times over [0, duration] s) re-checked at DENSE points per
    interval: each interpolated configuration projected onto x(q) = x_d(t), then checked
    there (`checked`)."""
    f = _functions(model, zones.count, "segment")
    n, K = Q.shape
    s = np.linspace(0.0, 1.0, DENSE + 1)[:-1]
    between = (Q[:, :-1, None] * (1 - s) + Q[:, 1:, None] * s).reshape(n, -1)
    interpolated = np.column_stack([between, Q[:, -1]])
    times = np.linspace(0.0, duration, interpolated.shape[1])
    z, _ = (v.full() for v in f.project.map(len(times))(
        interpolated, model.params.target(trajectory.positions(times).T)))
    return checked(model, zones, trajectory, limits, margin, times, z.T, interpolated.T)


def checked(model: ArmModel, zones: Zones, trajectory: Trajectory, limits: np.ndarray | None,
            margin: float, times: np.ndarray, q: np.ndarray,
            interpolated: np.ndarray | None = None) -> PlannedPath:
    """Configurations q (N×n, rad) at the dense times (s) of K = (N − 1)/DENSE + 1 samples
    checked as a continuous self-motion: each finite, on x_d(t) to TASK_TOLERANCE, within
    the ranges, every link's exact clearance ≥ margin (m), and no jump: no joint moving
    more than 2·MAX_STEP/DENSE (scaled to K) between neighbours, nor, where the
    configurations are projected ones, further than a sample's step from `interpolated`.
    The first failure, and its kind, is the reason."""
    f = _functions(model, zones.count, "segment")
    N, n = q.shape
    step = step_bound((N - 1) // DENSE + 1)
    z = q.T
    miss = np.linalg.norm(f.residual.map(N)(
        z, model.params.target(trajectory.positions(times).T)).full(), axis=0)
    clearance = f.clearance.map(N)(z, ca.repmat(zones.C, 1, N), ca.repmat(zones.r, 1, N)
                                   ).full() if f.gaps else np.full((1, N), np.inf)
    worst = clearance.min(axis=0)
    moved = np.concatenate([[0.0], np.max(np.abs(np.diff(q, axis=0)), axis=1)])
    off = np.zeros(N) if interpolated is None else np.max(np.abs(q - interpolated), axis=1)
    problems = [("jump", ~((moved <= 2 * step / DENSE) & (off <= step))),
                ("task", ~(miss <= TASK_TOLERANCE)),
                ("ranges", np.zeros(N, dtype=bool) if limits is None else
                 ~np.all((z >= limits[:, :1] - 1e-9) & (z <= limits[:, 1:] + 1e-9), axis=0)),
                ("clearance", ~(worst >= margin))]
    lowest = -math.inf if np.isnan(worst).any() else float(worst.min())
    failures = [(int(np.argmax(bad)), order, kind)
                for order, (kind, bad) in enumerate(problems) if bad.any()]
    if not failures:
        return PlannedPath(True, times, q, lowest, margin, None, None, 0)
    k, _, kind = min(failures)
    if kind == "task":
        reason = (f"the configuration cannot be brought onto x_d there: Gauss-Newton misses "
                  f"it by {miss[k] * 1e3:.3g} mm")
    elif kind == "jump":
        reason = (f"the self-motion jumps there (a joint moves {max(moved[k], off[k]):.3g} rad "
                  f"between re-checked points)")
    elif kind == "ranges":
        reason = "a joint leaves its range"
    else:
        pair = int(np.argmin(clearance[:, k]))
        zone, link = divmod(pair, model.params.segments)
        reason = (f"the {model.link_names[link]} is {clearance[pair, k] * 1e3:.3g} mm from "
                  f"zone '{zones.names[zone]}'" if zone < zones.count else
                  f"the {model.params.pair_names[pair - zones.count * model.params.segments]}"
                  f" pair of links is {clearance[pair, k] * 1e3:.3g} mm from its "
                  f"{SELF_SAFETY * 1e3:g} mm gap (self-collision)")
    return PlannedPath(False, times, q, lowest, margin, reason, float(times[k]), 0)


def verify(model: ArmModel, circles: list[ProtectedCircle], trajectory: Trajectory,
           duration: float, limits: np.ndarray | None, path: PlannedPath) -> bool:
    """Whether a kept path is a certified self-motion of this task: its times the dense
    times over [0, duration] s, and `checked` at its own margin."""
    N = len(path.times)
    if (N - 1) % DENSE or not np.array_equal(path.times, np.linspace(0.0, duration, N)):
        return False
    return checked(model, Zones.of(circles, model.params), trajectory, limits, path.margin_m,
                   path.times, path.q).certified
