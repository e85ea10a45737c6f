"""The self-motion manifold of a planar 3R arm, and a certificate that a task can be done.

With the tool point held at x_d, the arm keeps one degree of freedom: its self-motion. For
a planar chain shoulder → elbow → wrist → tool point with link lengths l1, l2, l3, every
configuration on it is fixed by the hand's direction φ and the elbow's side b = ±1: the
wrist is at W = x_d − l3·(cos φ, sin φ) and the elbow follows from the two-link inverse
kinematics of the shoulder to W. So the manifold is sampled exactly on a grid of φ, both
sides, at every sampled path point (`SelfMotionGrid`).

`certify` answers whether one continuous self-motion keeps every link outside every
protected zone along the whole path (docs/method.md, "Certified tasks"): a cell (t_k, b,
φ_j) is *free* when its configuration is within the joint ranges and every link's exact
clearance (segment distance minus protected radius) is at least the margin; free cells of
consecutive path points join when their hand directions differ by at most `max_turn`
cells, and the two sides join where they meet, at the ends of the reachable φ interval
(elbow straight or folded). A max-min dynamic programme over the path points gives the
best bottleneck of a continuous self-motion: the task's certified clearance. `plan` finds
such a self-motion itself, the least-cost one (the QP follows it); `completable`, the cells
of the first path point from which one reaches the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfmotion.robot.feasibility import Trajectory
from selfmotion.robot.model import ArmModel
from selfmotion.robot.obstacles import ProtectedCircle

PATH_SAMPLES = 401
"""Path points sampled, uniformly in time."""
HAND_ANGLES = 720
"""Hand directions φ sampled per elbow side (0.5°)."""
MAX_TURN = 4
"""Cells of φ the hand may turn between consecutive path points (2° at 720 angles)."""


@dataclass(frozen=True)
class Chain:
    """The arm as a planar chain: θ = offset + M q gives the links' directions (rad)."""

    shoulder: np.ndarray
    """m, plane coordinates."""
    lengths: np.ndarray
    """l1, l2, l3 (shoulder→elbow, elbow→wrist, wrist→tool point), m."""
    offset: np.ndarray
    M: np.ndarray
    """3×3, invertible (each joint turns the links after it)."""

    @classmethod
    def of(cls, model: ArmModel) -> Chain:
        """The chain of a 3-joint arm; ValueError for others (their self-motion is not a
        curve: the grid, the certificate and the plan are for 3 joints)."""
        if not model.params.gridded:
            raise ValueError(f"the self-motion grid is for planar 3-joint arms; "
                             f"{model.params.name} has {model.n} joints"
                             f"{' in 3-D' if model.params.spatial else ''}")

        def directions(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            P = model.joint_points(q, model.p0).full()
            d = np.diff(P, axis=1)
            return P[:, 0], np.hypot(d[0], d[1]), np.arctan2(d[1], d[0])

        shoulder, lengths, offset = directions(np.zeros(3))
        turn = [np.angle(np.exp(1j * (directions(e)[2] - offset))) for e in 0.5 * np.eye(3)]
        M = np.column_stack([np.round(t / 0.5) for t in turn])
        return cls(shoulder, lengths, offset, M)

    def joints(self, theta: np.ndarray) -> np.ndarray:
        """q (…×3, rad) of link directions θ (…×3)."""
        return (theta - self.offset) @ np.linalg.inv(self.M).T


@dataclass(frozen=True)
class SelfMotionGrid:
    """Configurations and clearances on the self-motion manifold at sampled path points.

    Arrays are indexed [k, side, j]: path point k at `times[k]`, elbow side 0 (+) or 1 (−),
    hand direction φ_j = 2π j / HAND_ANGLES.
    """

    times: np.ndarray
    """s."""
    q: np.ndarray
    """rad, [k, side, j, 3]; NaN where the wrist is out of reach."""
    clearance: np.ndarray
    """Smallest clearance of any link to any zone, m; −inf out of reach or of the joint
    ranges."""
    boundary: np.ndarray
    """[k, j]: φ_j reachable and a neighbour not: where the two sides meet."""

    @classmethod
    def sample(cls, model: ArmModel, trajectory: Trajectory, circles: list[ProtectedCircle],
               duration: float, joint_limits: np.ndarray | None,
               samples: int = PATH_SAMPLES, angles: int = HAND_ANGLES) -> SelfMotionGrid:
        chain = Chain.of(model)
        l1, l2, l3 = chain.lengths
        times = np.linspace(0.0, duration, samples)
        x_d = trajectory.positions(times)  # K×2
        phi = 2 * np.pi * np.arange(angles) / angles
        hand = np.stack([np.cos(phi), np.sin(phi)], axis=-1)  # J×2
        wrist = x_d[:, None, :] - l3 * hand[None]  # K×J×2
        to_wrist = wrist - chain.shoulder
        d = np.linalg.norm(to_wrist, axis=-1)
        cos_elbow = (d**2 - l1**2 - l2**2) / (2 * l1 * l2)
        reachable = np.abs(cos_elbow) <= 1.0
        elbow = np.arccos(np.clip(cos_elbow, -1.0, 1.0))  # K×J, ≥ 0
        base = np.arctan2(to_wrist[..., 1], to_wrist[..., 0])
        sides = np.stack([elbow, -elbow], axis=1)  # K×2×J
        theta1 = base[:, None] - np.arctan2(l2 * np.sin(sides), l1 + l2 * np.cos(sides))
        theta = np.stack([theta1, theta1 + sides,
                          np.broadcast_to(phi, theta1.shape)], axis=-1)
        q = chain.joints(theta)
        ok = np.broadcast_to(reachable[:, None], theta1.shape).copy()
        if joint_limits is not None:
            lo, hi = np.asarray(joint_limits, dtype=float).T
            # The turn of each joint within its range, if one is (ranges are < 2π here).
            q = lo + np.mod(q - lo, 2 * np.pi)
            ok &= np.all(q <= hi, axis=-1)
        else:
            q = np.mod(q + np.pi, 2 * np.pi) - np.pi
        q[~reachable[:, None].repeat(2, axis=1)] = np.nan
        # The chain's points (shoulder, elbow, wrist, tool point) by coordinate, K×2×J each.
        shape = theta1.shape
        points = [tuple(np.broadcast_to(chain.shoulder[i], shape) for i in (0, 1)),
                  (chain.shoulder[0] + l1 * np.cos(theta[..., 0]),
                   chain.shoulder[1] + l1 * np.sin(theta[..., 0])),
                  tuple(np.broadcast_to(wrist[:, None, :, i], shape) for i in (0, 1)),
                  tuple(np.broadcast_to(x_d[:, None, None, i], shape) for i in (0, 1))]
        links = [Segments(a, b) for a, b in zip(points[:-1], points[1:], strict=True)]
        clearance = np.full(shape, np.inf)
        for circle in circles:
            for link in links:
                clearance = np.minimum(clearance, link.distance(circle.center) - circle.radius)
        clearance[~ok] = -np.inf
        boundary = reachable & ~(np.roll(reachable, 1, axis=1) & np.roll(reachable, -1, axis=1))
        return cls(times, q, clearance, boundary)


    def cell(self, q: np.ndarray, chain: Chain) -> tuple[int, int]:
        """(side, j) of the cell nearest to configuration q (rad)."""
        theta = chain.offset + chain.M @ np.asarray(q, dtype=float)
        angles = self.q.shape[2]
        j = int(np.round(np.mod(theta[2], 2 * np.pi) / (2 * np.pi) * angles)) % angles
        bend = np.mod(theta[1] - theta[0] + np.pi, 2 * np.pi) - np.pi
        return (0 if bend >= 0 else 1), j


MOTION_COST = 1000.0
"""What a planned self-motion pays per rad² of joint motion (squared 2-norm) between path
points, in the units of its cost (h: ½qᵀq plus the penalties): squared, so that a swing is
spread over time (a swing of 1 rad over n path points costs MOTION_COST/n)."""


def plan(grid: SelfMotionGrid, cost: np.ndarray, margin: float,
         start: tuple[int, int] | None = None, motion_cost: float = MOTION_COST,
         max_turn: int = MAX_TURN) -> np.ndarray | None:
    """q (K×3, rad) at grid.times along the continuous self-motion that keeps every
    clearance ≥ margin (m) and minimises Σ_k cost_k + motion_cost·|Δq|² (a Viterbi programme
    over the grid; `cost` [k, side, j], e.g. h(q) of eq. (20), so that the plan follows a
    minimum of h as long as that stays clear and joins up, and leaves it early, and
    smoothly, where it does not); from the cell `start` (side, j) (or its neighbours)
    if given. None when no such self-motion reaches the end."""
    C = grid.clearance
    score = np.where((C >= margin) & np.isfinite(cost), -cost, -np.inf)
    if start is not None:
        side, j = start
        first = np.full_like(score[0], -np.inf)
        near = [(j + d) % C.shape[2] for d in (-1, 0, 1)]
        first[side, near] = score[0, side, near]
        score[0] = first
    K, _, J = C.shape
    offsets = np.arange(-max_turn, max_turn + 1)
    came = np.zeros(C.shape, dtype=np.int8)
    switched = np.zeros(C.shape, dtype=bool)
    q = np.nan_to_num(grid.q, nan=1e6)  # out of reach: far from everything

    def motion(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        step = np.mod(a - b + np.pi, 2 * np.pi) - np.pi
        return motion_cost * np.sum(step * step, axis=-1)

    side_change = motion(q[:, 0], q[:, 1])  # [k, j]
    value, switched[0] = _join_values(score[0].copy(), grid.boundary[0], side_change[0])
    for k in range(1, K):
        candidates = np.stack([
            np.roll(value, -o, axis=-1) - motion(q[k], np.roll(q[k - 1], -o, axis=1))
            for o in offsets])
        pick = np.argmax(candidates, axis=0)
        came[k] = offsets[pick]
        value = score[k] + np.take_along_axis(candidates, pick[None], axis=0)[0]
        value, switched[k] = _join_values(value, grid.boundary[k], side_change[k])
    if not np.isfinite(value.max()):
        return None
    side, j = (int(i) for i in np.unravel_index(int(np.argmax(value)), value.shape))
    path = np.empty((K, 3))
    for k in range(K - 1, -1, -1):
        if switched[k, side, j]:
            side = 1 - side
        path[k] = grid.q[k, side, j]
        j = (j + int(came[k, side, j])) % J
    return np.unwrap(path, axis=0)


def _join_values(value: np.ndarray, boundary: np.ndarray, change: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Where the sides meet, a cell takes the other side's value less the cost of the
    change if that is better; and where it does."""
    other = value[::-1] - change
    switched = boundary & (other > value)
    return np.where(switched, other, value), switched


def completable(grid: SelfMotionGrid, margin: float, max_turn: int = MAX_TURN) -> np.ndarray:
    """[side, j] at the first path point: the cells from which a continuous self-motion
    keeps every clearance ≥ margin (m) to the last path point (the certificate's joins,
    run backwards)."""
    from scipy.ndimage import maximum_filter1d  # 0.2 s to import: where it is used

    free = grid.clearance >= margin
    good = free[-1] & _sides_joined(free[-1], grid.boundary[-1])
    for k in range(len(grid.times) - 2, -1, -1):
        ahead = maximum_filter1d(good.astype(np.uint8), 2 * max_turn + 1, axis=-1,
                                 mode="wrap").astype(bool)
        good = free[k] & ahead
        good |= _sides_joined(good, grid.boundary[k]) & free[k]
    return good


def _sides_joined(good: np.ndarray, boundary: np.ndarray) -> np.ndarray:
    """A cell where the sides meet is good when either side's is."""
    out = good.copy()
    out[:, boundary] |= good[::-1, boundary]
    return out


class Segments:
    """Segments [a, b] given by coordinate arrays (x, y) of any one shape, m: a grid's
    links, their directions and squared lengths computed once for every zone."""

    def __init__(self, a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]
                 ) -> None:
        self.a = a
        self.ab = (b[0] - a[0], b[1] - a[1])
        self.length2 = np.maximum(self.ab[0] * self.ab[0] + self.ab[1] * self.ab[1], 1e-300)

    def distance(self, c: tuple[float, ...]) -> np.ndarray:
        """Distance from point c to each segment, m (the exact distance ``segment`` of
        robot/obstacles.py), by coordinate: no reduction over an axis of two."""
        (ax, ay), (dx, dy) = self.a, self.ab
        t = np.clip(((c[0] - ax) * dx + (c[1] - ay) * dy) / self.length2, 0.0, 1.0)
        ex, ey = c[0] - (ax + t * dx), c[1] - (ay + t * dy)
        return np.sqrt(ex * ex + ey * ey)


@dataclass(frozen=True)
class Certificate:
    """Whether a collision-free self-motion joins up along the whole path."""

    feasible: bool
    clearance_m: float
    """The certified clearance: the largest c such that one continuous self-motion keeps
    every link at least c outside every zone at every sampled path point, m (−inf: none
    within the joint ranges reaches the end)."""
    margin_m: float
    """The clearance `feasible` asks for, m."""
    reason: str | None
    """Why not, with the time, for a task that is not feasible."""
    time_s: float | None
    """Where the best continuous self-motion is cut off (None: it reaches the end)."""


def certify(model: ArmModel, trajectory: Trajectory, circles: list[ProtectedCircle],
            duration: float, joint_limits: np.ndarray | None, margin: float = 0.0,
            samples: int = PATH_SAMPLES, angles: int = HAND_ANGLES,
            max_turn: int = MAX_TURN) -> Certificate:
    """The certificate of docs/method.md, "Certified tasks", with every clearance ≥ margin
    (m) asked for; joint_limits (3×2 [[q_min, q_max]], rad) or None for none."""
    from scipy.ndimage import maximum_filter1d  # 0.2 s to import: where it is used

    grid = SelfMotionGrid.sample(model, trajectory, circles, duration, joint_limits, samples,
                                 angles)
    C = grid.clearance
    K = len(grid.times)
    # best[k]: the best bottleneck of a continuous self-motion from t = 0 to that cell.
    best = np.empty_like(C)
    best[0] = _join_sides(C[0], C[0], grid.boundary[0])
    for k in range(1, K):
        reach = maximum_filter1d(best[k - 1], 2 * max_turn + 1, axis=-1, mode="wrap")
        best[k] = _join_sides(np.minimum(C[k], reach), C[k], grid.boundary[k])
    clearance = float(best[-1].max())
    if clearance >= margin:
        return Certificate(True, clearance, margin, None, None)
    free_anywhere = C.max(axis=(1, 2))
    first_blocked = int(np.argmax(free_anywhere < margin)) if (free_anywhere < margin).any() \
        else None
    reached = best.max(axis=(1, 2))
    first_cut = int(np.argmax(reached < margin))
    t_cut = float(grid.times[first_cut])
    if first_blocked is not None and first_blocked <= first_cut:
        t = float(grid.times[first_blocked])
        within = " within the joint ranges" if joint_limits is not None else ""
        reason = (f"at t = {t:.4g} s no configuration{within} with the tool point on x_d(t) "
                  f"keeps every link {margin * 1e3:.3g} mm outside every zone (the best keeps "
                  f"{free_anywhere[first_blocked] * 1e3:.3g} mm)")
    else:
        reason = (f"collision-free self-motions exist at every path point, but none that "
                  f"starts at t = 0 joins up past t = {t_cut:.4g} s: the free self-motions "
                  f"there are cut off from the earlier ones (the best continuous one keeps "
                  f"{clearance * 1e3:.3g} mm)")
    return Certificate(False, clearance, margin, reason, t_cut)


def _join_sides(values: np.ndarray, clearance: np.ndarray, boundary: np.ndarray
                ) -> np.ndarray:
    """Where the sides meet (`boundary`), a side's cell may also be reached through the
    other side's: its value is then the other's, bounded by its own clearance."""
    out = values.copy()
    other = values[::-1, boundary]
    out[:, boundary] = np.maximum(values[:, boundary],
                                  np.minimum(other, clearance[:, boundary]))
    return out
