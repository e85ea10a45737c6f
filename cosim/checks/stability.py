"""Will the loop that is about to run hold? Three tests along its nominal run (docs/stability.md).

1. **The nominal run.** The loop exactly as configured (the plant FMU, the controller with
   its own model, the coupling and h) is run once over the whole run with the watch on but
   nothing written. If it diverges or leaves the watch's limits, that is the verdict.
2. **Frozen time.** At every communication step of the nominal (at most `MAX_POINTS`, evenly
   spaced) the plant FMU is linearised (ẋ = A δx + B δτ, from fmi2GetDirectionalDerivative)
   and the controller too (δτ = K δx, central differences of its law, all points in one
   call). The plant is discretised with zero-order hold at the communication step h:

   - Gauss-Seidel (the controller sees x_k):      δx_{k+1} = (Φ + Γ K) δx_k
   - Jacobi (it sees x_{k−1}):  [δx_{k+1}; δx_k] = [[Φ, Γ K], [I, 0]] [δx_k; δx_{k−1}]

   Each mode is sorted by its eigenvector, in the coordinates (J δq, Nᵀδq, J δq̇, Nᵀδq̇) with
   N an orthonormal basis of J's null space: task-space modes are the tracking-error
   dynamics, the others self-motion. A mode is *not acted on* when the law leaves it alone:
   a self-motion mode of a law that does not control self-motion (the pseudo-inverse), or
   any mode whose
   continuous-time rate |ln λ|/h is below `SLOW_RATE` (a QP's cost-free direction): such
   modes are reported by name and time, and left out. The spectral radius ρ is the largest
   |λ| of the other modes over every point. The largest stable step h_max is resolved over
   every point: bisection at `stability.points` seed points, then at the points that the
   current h_max leaves unstable, until none is left (its uncertainty: the change of h_max
   between neighbouring points).
3. **Finite horizon.** Frozen-time eigenvalues can call a time-varying loop stable when it
   is not, and unstable when a short unstable stretch does no harm. The transition matrices
   of the sampled loop, step by step along the nominal, are multiplied: the gain is the
   largest growth ‖Φ(k, j)‖₂ of a perturbation injected at step j (at up to `INJECTIONS`
   points spread over the run) seen at any later step k, in the coordinates above with
   velocities scaled by 1/√Kp, on the modes the law acts on. Above `GAIN_BOUND` the loop is
   refused.

The verdict: stable when the nominal completes and the gain is at most `GAIN_BOUND`. A
frozen-time ρ ≥ 1 alone is reported, not refused: the finite-horizon gain says whether the
stretch where it holds does harm over the run. When the nominal diverges, h_max comes from a
nominal at a smaller step that completes (`reference`).
"""

from __future__ import annotations

import math
import types
import typing
from dataclasses import asdict, dataclass, field

import numpy as np

from selfmotion.cosim.config import COUPLINGS, MAX_STABILITY_POINTS

SLOW_RATE = 0.5
"""1/s: a mode with |ln λ|/h below this changes by less than e^(0.5·t) in t seconds whatever
h is: the law does not act on it (it is not a question of the step)."""
GAIN_BOUND = 1e5
"""The largest growth of a perturbation over the run that the check accepts: 1 µm, the
order of the loop's own tracking error at 1 ms, would grow to 0.1 m, twice the watch's
default tracking limit. On benchmarks/verdicts.py the forced runs that completed reached at
most 4.4e4, those that diverged at least 1.3e6 (docs/stability.md)."""
MAX_POINTS = MAX_STABILITY_POINTS
"""Linearisation points along the nominal at most (evenly spaced steps beyond)."""
INJECTIONS = 64
"""Times at which the finite-horizon test injects a perturbation, spread over the run."""
UPPER_STEP = 0.2
"""s: h_max is searched in (0, UPPER_STEP]."""
BISECTIONS = 24
"""h_max to UPPER_STEP/2²⁴ ≈ 0.012 µs."""
NO_STABLE_STEP = "frozen time has no stable step"
"""How the warning (or the refusal) begins when h_max is 0: a statement of the loop
linearised at one point, which the finite-horizon gain may overrule."""


@dataclass(frozen=True)
class Linearisation:
    """Plant and controller linearised at points of the nominal run."""

    step: np.ndarray
    """Index k of the communication step of each point (N)."""
    t: np.ndarray
    """s (N)."""
    x: np.ndarray
    """[q, q̇] (N×2n)."""
    A: np.ndarray
    """∂ẋ/∂x (N×2n×2n)."""
    B: np.ndarray
    """∂ẋ/∂τ (N×2n×n)."""
    K: np.ndarray
    """∂τ/∂x of the controller (N×n×2n)."""
    J: np.ndarray
    """Task Jacobian at q (N×m×n)."""

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class StabilityReport:
    coupling: str
    step_s: float
    stable: bool
    refused_by: list[str]
    """The tests that refused: `nominal`, `finite-horizon` (none: stable)."""
    reason: str | None
    """Why the loop is refused, in a sentence."""
    nominal: dict
    """The nominal run: status, reason, steps, time_s (where it stopped)."""
    frozen_time_stable: bool | None
    """ρ < 1 at every point; alone it does not refuse (the finite-horizon test judges)."""
    spectral_radius: float | None
    """Largest |λ| of the modes the law acts on, over every point (frozen time)."""
    worst_time_s: float | None
    max_stable_step_s: float | None
    """Largest h with ρ < 1 at every point, s (0: no step is stable)."""
    max_stable_step_uncertainty_s: float | None
    max_stable_step_at_start_s: float | None
    """The same at the first point (the arm at rest), s."""
    finite_horizon_gain: float | None
    gain_time_s: float | None
    """Where the largest growth is reached."""
    gain_bound: float = GAIN_BOUND
    uncontrolled_modes: list[dict] = field(default_factory=list)
    """Modes the law does not act on: mode, max_abs_lambda, time_s, growth over the run."""
    points: int = 0
    """Linearisation points."""
    feedback_linearised_max_step_s: float | None = None
    """h_max of the ideal ë + Kv ė + Kp e = 0 (2/√Kp under Gauss-Seidel), s."""
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def of(cls, data: object) -> StabilityReport | None:
        """The report `to_dict` gave, if `data` is one: every field there, of its type
        (a kept report read back; None for anything else, a damaged or planted file)."""
        hints = typing.get_type_hints(cls)
        if not isinstance(data, dict) or set(data) != set(hints) or not all(
                _of_type(data[name], hint) for name, hint in hints.items()):
            return None
        return cls(**data)


def _of_type(value: object, hint: object) -> bool:
    """Whether JSON data `value` is of the annotation `hint` (bool, int, float, str, dict,
    list[…], … | None)."""
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint in (bool, str, dict):
        return isinstance(value, hint)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is list:
        return isinstance(value, list) and all(_of_type(v, args[0]) for v in value)
    if origin in (types.UnionType, typing.Union):
        return any(_of_type(value, a) for a in args)
    if hint is type(None):
        return value is None
    return False


def discretise(A: np.ndarray, B: np.ndarray, h: float | np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold at h (per point): Φ = e^{Ah}, Γ = ∫₀ʰ e^{As} ds B, batched."""
    import scipy.linalg  # 0.3 s to import: when a check runs

    N, n, m = B.shape
    aug = np.zeros((N, n + m, n + m))
    aug[:, :n, :n], aug[:, :n, n:] = A, B
    E = scipy.linalg.expm(aug * np.reshape(np.broadcast_to(h, (N,)), (N, 1, 1)))
    return E[:, :n, :n], E[:, :n, n:]


def loop_matrices(Phi: np.ndarray, Gamma: np.ndarray, K: np.ndarray, coupling: str
                  ) -> np.ndarray:
    """The sampled closed loop's transition matrices (N×2n×2n, or N×4n×4n under Jacobi)."""
    closed = Gamma @ K
    if coupling == "gauss-seidel":
        return Phi + closed
    N, n = Phi.shape[:2]
    M = np.zeros((N, 2 * n, 2 * n))
    M[:, :n, :n], M[:, :n, n:], M[:, n:, :n] = Phi, closed, np.eye(n)
    return M


def task_coordinates(J: np.ndarray, copies: int, omega: float = 1.0) -> np.ndarray:
    """T with T·δx = (J δq, Nᵀδq, J δq̇/ω, Nᵀδq̇/ω) for each copy of the state, N an
    orthonormal basis of J's null space (N×2nc×2nc for n joints, J m×n)."""
    m, n = J.shape[1:]
    null = np.linalg.svd(J)[2][:, m:, :]  # N×(n−m)×n, orthonormal rows spanning null(J)
    Tq = np.concatenate([J, null], axis=1)  # N×n×n
    T = np.zeros((len(J), 2 * n * copies, 2 * n * copies))
    for c in range(2 * copies):
        scale = 1.0 if c % 2 == 0 else 1.0 / omega
        T[:, n * c:n * c + n, n * c:n * c + n] = scale * Tq
    return T


def task_rows(size: int, n: int, m: int) -> np.ndarray:
    """Which rows of `task_coordinates` (of this size, n joints, m task coordinates) are
    task-space ones."""
    return np.arange(size) % n < m


def _controlled_rows(size: int, n: int, m: int, controls_self_motion: bool) -> np.ndarray:
    rows = np.arange(size)
    return rows if controls_self_motion else rows[task_rows(size, n, m)]


@dataclass(frozen=True)
class _Modes:
    radius: np.ndarray
    """Largest |λ| of the modes the law acts on, per point (N)."""
    tracking: np.ndarray
    """Whether that mode is a task-space one (N)."""
    uncontrolled: np.ndarray
    """Largest |λ| of the modes left out, per point (N; 0 if none)."""
    uncontrolled_self_motion: np.ndarray
    """Whether that one is a self-motion mode (N)."""


class FrozenLoop:
    """The sampled loop at the points of a linearisation, frozen in time, for one coupling:
    the task coordinates of every point computed once, the points' h_max kept once found."""

    def __init__(self, lin: Linearisation, coupling: str, controls_self_motion: bool) -> None:
        self.lin, self.coupling = lin, coupling
        self.controls_self_motion = controls_self_motion
        self.T = task_coordinates(lin.J, 1 if coupling == "gauss-seidel" else 2)
        self.limits: dict[int, float] = {}  # largest stable h of each point bisected so far

    def modes(self, index: np.ndarray, h: float | np.ndarray,
              discretised: tuple[np.ndarray, np.ndarray] | None = None) -> _Modes:
        """The frozen-time modes at the points `index` for the step(s) h, all in one batch;
        `discretised`: (Φ, Γ) at those points and steps when already at hand."""
        lin = self.lin
        h = np.broadcast_to(np.asarray(h, dtype=float), index.shape)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is a verdict (below)
            Phi, Gamma = discretise(lin.A[index], lin.B[index], h) if discretised is None \
                else discretised
            M = loop_matrices(Phi, Gamma, lin.K[index], self.coupling)
        # e^{Ah} overflows for a fast enough mode at a long enough h: that loop is unstable.
        overflow = ~np.all(np.isfinite(M), axis=(1, 2))
        lam, V = np.linalg.eig(np.where(overflow[:, None, None], 0.0, M))
        W = np.abs(self.T[index] @ V)
        task = task_rows(M.shape[1], lin.J.shape[2], lin.J.shape[1])
        weight = np.linalg.norm(W[:, task, :], axis=1) / np.linalg.norm(W, axis=1)
        tracking = weight >= 0.5
        with np.errstate(divide="ignore"):
            rate = np.abs(np.log(lam.astype(complex))) / h[:, None]
        slow = rate < SLOW_RATE
        counted = ~slow & (tracking | self.controls_self_motion)
        size = np.abs(lam)
        radius = np.where(counted, size, 0.0)
        left = np.where(counted, 0.0, size)
        worst, worst_left = np.argmax(radius, axis=1), np.argmax(left, axis=1)
        rows = np.arange(len(index))
        return _Modes(np.where(overflow, np.inf, radius[rows, worst]), tracking[rows, worst],
                      left[rows, worst_left], ~tracking[rows, worst_left])

    def max_steps(self, index: np.ndarray) -> np.ndarray:
        """Largest stable h at each of the points `index` (0: none in (0, UPPER_STEP]).

        Bisection of (0, UPPER_STEP] at every point not bisected yet, all of them in one
        batch per level; a point's result is its own whatever the batch."""
        new = np.array([k for k in dict.fromkeys(index.tolist()) if k not in self.limits],
                       dtype=int)
        if len(new):
            lo, hi = np.zeros(len(new)), np.full(len(new), UPPER_STEP)
            top = self.modes(new, hi).radius < 1
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                ok = self.modes(new, mid).radius < 1
                lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
            found = np.where(top, UPPER_STEP, lo)
            self.limits.update(zip(new.tolist(), found.tolist(), strict=True))
        return np.array([self.limits[k] for k in index.tolist()])


def resolve_max_step(loop: FrozenLoop, seeds: int) -> tuple[float, float, int]:
    """(h_max over every point of the frozen loop, its uncertainty, the point that sets
    it), bisected from `seeds` evenly spread points."""
    N = len(loop.lin)
    index = np.unique(np.round(np.linspace(0, N - 1, max(1, min(seeds, N)))).astype(int))
    limits = loop.max_steps(index)
    h_max, worst = float(limits.min()), int(index[np.argmin(limits)])
    everywhere = np.arange(N)
    for _ in range(50):
        if h_max == 0.0:
            break
        radius = loop.modes(everywhere, h_max).radius
        unstable = np.flatnonzero(radius >= 1)
        if not len(unstable):
            break
        candidates = unstable[np.argsort(-radius[unstable])[:4]]
        limits = loop.max_steps(candidates)
        if limits.min() < h_max:
            h_max, worst = float(limits.min()), int(candidates[np.argmin(limits)])
        else:  # bisection resolution: shave off its last interval
            h_max -= UPPER_STEP / 2**BISECTIONS
    neighbours = np.array([k for k in (worst - 1, worst + 1) if 0 <= k < N], dtype=int)
    uncertainty = UPPER_STEP / 2**BISECTIONS
    if len(neighbours) and h_max > 0:
        near = loop.max_steps(neighbours)
        uncertainty = max(uncertainty, float(np.max(np.abs(near - h_max))))
    return h_max, uncertainty, worst


def radius_curve(lin: Linearisation, steps: np.ndarray, coupling: str,
                 controls_self_motion: bool, points: int = 200) -> np.ndarray:
    """ρ(h) for each h of `steps`, over `points` evenly spaced points (for a plot): every
    (h, point) pair in one batch."""
    index = np.unique(np.linspace(0, len(lin) - 1, min(points, len(lin))).astype(int))
    steps = np.asarray(steps, dtype=float)
    radius = FrozenLoop(lin, coupling, controls_self_motion).modes(
        np.tile(index, len(steps)), np.repeat(steps, len(index))).radius
    return radius.reshape(len(steps), len(index)).max(axis=1)


PLOT_STEPS = np.geomspace(2e-4, 5e-2, 60)
"""s: the steps of the ρ(h) plot of `selfmotion stability`."""


def radius_curves(linearisations: dict[str, Linearisation], controls_self_motion: bool
                  ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(PLOT_STEPS, ρ(h) over them for each coupling's linearisation): the ρ(h) sweep."""
    return PLOT_STEPS, {c: radius_curve(lin, PLOT_STEPS, c, controls_self_motion)
                        for c, lin in linearisations.items()}


RESCALE = 1e6
"""A product of transition matrices whose Frobenius norm exceeds this is divided by it (the
logarithm of the factor kept), so that any growth is represented."""


def _rescaled(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(each matrix of P over its Frobenius norm where that exceeds RESCALE, ln of the
    factor taken out: 0 elsewhere)."""
    norm = np.sqrt(np.sum(P**2, axis=(-2, -1)))
    factor = np.where(norm > RESCALE, norm, 1.0)
    return P / factor[..., None, None], np.log(factor)


def _may_be_largest(Q: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Which of the matrices s_k Q_k may have the largest 2-norm: ‖Q‖₂ lies between Q's
    largest row or column norm and its Frobenius norm (a margin for rounding); a matrix
    with a non-finite entry is kept (its norm is the SVD's to judge)."""
    squares = Q**2
    rows, columns = np.sum(squares, axis=2), np.sum(squares, axis=1)
    lower = np.sqrt(np.maximum(np.max(rows, axis=1), np.max(columns, axis=1))) * scale
    return ~(np.sqrt(np.sum(rows, axis=1)) * scale < (1 - 1e-9) * np.max(lower))


def finite_horizon_gain(lin: Linearisation, steps: int, h: float, coupling: str,
                        controls_self_motion: bool, omega: float,
                        discretised: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> tuple[float, int]:
    """(largest growth ‖Φ(k, j)‖₂ over the run, the step k where it is reached).

    The steps from one linearisation point to the next use that point's matrices (a power
    of them when points are more than a step apart). The transition matrices are taken to
    the coordinates of `task_coordinates` (velocities over ω): G_i = T_{i+1} M_i^{e_i} T_i⁻¹
    over point i's e_i steps, Φ(k, j) = G_i ⋯ G_j. The gain is measured on the rows the law
    acts on, for perturbations injected at points j_0 = 0 < j_1 < ⋯ and seen at every
    `count // 256`-th point i. With b the last injection at or before i,
    Φ(i, j_a) = W_i C_{a,b}: W_i = G_i ⋯ G_{j_b} (within b's stretch, every stretch at once),
    C_{a,b} = S_{b−1} ⋯ S_a with S_c = W_{j_{c+1}−1} (all a at once); then every (i, a)
    pair in one batch. Products are rescaled as they grow (`RESCALE`).
    `discretised`: (Φ, Γ) of every point at h when already at hand.
    """
    Phi, Gamma = discretise(lin.A, lin.B, h) if discretised is None else discretised
    K = lin.K
    if coupling == "jacobi":  # the torque of step k comes from the sample of step k − 1
        K = np.concatenate([K[:1], K[:-1]])
    M = loop_matrices(Phi, Gamma, K, coupling)
    count, size, n = len(lin), M.shape[1], lin.J.shape[2]
    T = task_coordinates(lin.J, size // (2 * n), omega)
    ends = np.append(lin.step[1:], steps)  # step reached after point i's stretch
    powers = ends - lin.step  # e_i
    G = np.empty_like(M)
    for e in np.unique(powers):
        G[powers == e] = np.linalg.matrix_power(M[powers == e], int(e))
    G = T[np.minimum(np.arange(1, count + 1), count - 1)] @ G @ np.linalg.inv(T)
    inject = np.unique(np.linspace(0, count - 1, min(INJECTIONS, count)).astype(int))
    points = np.arange(count)
    stretch = np.searchsorted(inject, points, side="right") - 1  # b of each point
    offset = points - inject[stretch]
    W, log_W = _rescaled(G)
    for o in range(1, int(offset.max()) + 1):  # W_i = G_i W_{i−1} within each stretch
        at = np.flatnonzero(offset == o)
        W[at], grown = _rescaled(G[at] @ W[at - 1])
        log_W[at] = log_W[at - 1] + grown
    last = np.append(inject[1:], count) - 1
    S, log_S = W[last], log_W[last]
    m = len(inject)
    C = np.zeros((m, m, size, size))
    C[np.arange(m), np.arange(m)] = np.eye(size)
    log_C = np.zeros((m, m))
    for b in range(1, m):  # C_{a,b} = S_{b−1} C_{a,b−1}, a < b
        C[:b, b], grown = _rescaled(S[b - 1] @ C[:b, b - 1])
        log_C[:b, b] = log_C[:b, b - 1] + log_S[b - 1] + grown
    checked = points[(points % max(1, count // 256) == 0) | (points == count - 1)]
    pairs = stretch[checked] + 1  # injections a ≤ b seen at each checked point
    i = np.repeat(checked, pairs)
    first = np.cumsum(pairs) - pairs
    a, b = np.arange(len(i)) - np.repeat(first, pairs), stretch[i]
    Q = (W[i] @ C[a, b])[:, _controlled_rows(size, n, lin.J.shape[1], controls_self_motion), :]
    with np.errstate(over="ignore", invalid="ignore"):
        scale = np.exp(log_W[i] + log_C[a, b])
        growth = np.full(len(i), -np.inf)
        near = _may_be_largest(Q, scale)
        growth[near] = np.linalg.norm(Q[near], ord=2, axis=(1, 2)) * scale[near]
    value = np.maximum.reduceat(growth, first)
    best = int(np.argmax(np.where(np.isnan(value), -np.inf, value)))  # the first largest
    if value[best] > 1.0:
        return float(value[best]), int(ends[checked[best]])
    return 1.0, 0


def feedback_linearised_max_step(kp: float, kv: float, coupling: str) -> float:
    """h_max of ë + Kv ė + Kp e = 0 sampled with zero-order hold (one axis): 60 bisections
    of (0, 1] s. The double integrator's ZOH in closed form (A² = 0: Φ = I + A h,
    Γ = (I h + A h²/2) B = [h²/2, h]ᵀ), as python-control's `c2d` gives it (a test): a few
    milliseconds, no import."""
    K = np.array([[-kp, -kv]])
    lo, hi = 0.0, 1.0
    for _ in range(60):
        h = 0.5 * (lo + hi)
        Phi = np.array([[[1.0, h], [0.0, 1.0]]])
        Gamma = np.array([[[0.5 * h * h], [h]]])
        stable = np.max(np.abs(np.linalg.eigvals(loop_matrices(Phi, Gamma, K, coupling)))) < 1
        lo, hi = (h, hi) if stable else (lo, h)
    return lo


def _uncontrolled(lin: Linearisation, modes: _Modes, h: float, duration: float) -> list[dict]:
    found = []
    for self_motion in (True, False):
        mask = (modes.uncontrolled > 0) & (modes.uncontrolled_self_motion == self_motion)
        if not np.any(mask):
            continue
        k = int(np.argmax(np.where(mask, modes.uncontrolled, 0.0)))
        lam = float(modes.uncontrolled[k])
        found.append({"mode": "self-motion" if self_motion else "tracking",
                      "max_abs_lambda": lam, "time_s": float(lin.t[k]),
                      "growth_over_run": float(math.exp(min(700.0, math.log(lam) * duration
                                                            / h)))})
    return found


def analyse(lin: Linearisation, nominal: dict, steps: int, h: float, coupling: str,
            controls_self_motion: bool, kp: float, kv: float, seeds: int,
            reference: Linearisation | None = None) -> StabilityReport:
    """The three tests at step h; `nominal` is the nominal run's outcome (module docstring).

    When the nominal diverges, its linearisation says little about h_max: `reference`, the
    linearisation of a nominal at a smaller step that completed, gives it instead."""
    if coupling not in COUPLINGS:
        raise ValueError(f"unknown coupling {coupling!r}")
    ideal = feedback_linearised_max_step(kp, kv, coupling)
    report = StabilityReport(
        coupling=coupling, step_s=h, stable=False, refused_by=[], reason=None, nominal=nominal,
        frozen_time_stable=None, spectral_radius=None, worst_time_s=None,
        max_stable_step_s=None, max_stable_step_uncertainty_s=None,
        max_stable_step_at_start_s=None, finite_horizon_gain=None, gain_time_s=None,
        points=len(lin), feedback_linearised_max_step_s=ideal)
    reasons = []
    if nominal["status"] != "completed":
        report.refused_by.append("nominal")
        reasons.append(f"the nominal loop diverges: {nominal['reason']}")
    frozen = FrozenLoop(lin, coupling, controls_self_motion)
    if len(lin):
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow: ρ = ∞ (`modes`)
            discretised = discretise(lin.A, lin.B, h)  # shared by tests 2 and 3
        modes = frozen.modes(np.arange(len(lin)), h, discretised)
        worst = int(np.argmax(modes.radius))
        report.spectral_radius = float(modes.radius[worst])
        report.worst_time_s = float(lin.t[worst])
        report.frozen_time_stable = report.spectral_radius < 1
        report.uncontrolled_modes = _uncontrolled(lin, modes, h, steps * h)
        gain, k = finite_horizon_gain(lin, int(lin.step[-1]) + 1, h, coupling,
                                      controls_self_motion, math.sqrt(kp), discretised)
        report.finite_horizon_gain, report.gain_time_s = gain, k * h
        if gain > GAIN_BOUND:
            report.refused_by.append("finite-horizon")
            reasons.append(f"a perturbation grows {gain:.3g}x by t = {k * h:.4g} s through "
                           f"the linearised loop (bound {GAIN_BOUND:g})")
    basis = frozen if reference is None else FrozenLoop(reference, coupling,
                                                          controls_self_motion)
    if len(basis.lin):
        _max_step(report, basis, seeds)
    slow = f"slow (|ln lambda|/h below {SLOW_RATE:g} 1/s)"
    why = slow if controls_self_motion else f"{slow}, or not acted on by the controller"
    for m in report.uncontrolled_modes:
        report.warnings.append(
            f"{m['mode']} modes with |lambda| up to {m['max_abs_lambda']:.6f} (t = "
            f"{m['time_s']:.3g} s; x{m['growth_over_run']:.3g} over the run): {why}; they "
            "are left out of the spectral radius")
    if report.frozen_time_stable is False:
        if report.refused_by:
            reasons.append(_frozen_reason(report))
        else:
            bounded = (f"not refused: the finite-horizon gain "
                       f"{report.finite_horizon_gain:.3g} (bound {GAIN_BOUND:g}) shows that a "
                       "perturbation stays bounded over this run")
            none = [k for k, w in enumerate(report.warnings) if w.startswith(NO_STABLE_STEP)]
            if none:  # one message: no frozen-time step there, yet the run holds
                report.warnings[none[0]] += f"; {bounded} (the stretch is too short to harm)"
            else:
                report.warnings.append(
                    f"frozen-time spectral radius {report.spectral_radius:.4f} >= 1 at t = "
                    f"{report.worst_time_s:.4g} s; {bounded}")
    report.stable = not report.refused_by
    report.reason = "; ".join(reasons) or None
    return report


def _max_step(report: StabilityReport, loop: FrozenLoop, seeds: int) -> None:
    h_max, uncertainty, at = resolve_max_step(loop, seeds)
    report.max_stable_step_s, report.max_stable_step_uncertainty_s = h_max, uncertainty
    report.max_stable_step_at_start_s = float(loop.max_steps(np.array([0]))[0])  # a seed
    lin = loop.lin
    if h_max == 0.0:
        fault = loop.modes(np.array([at]), 1e-7)
        kind = "tracking" if fault.tracking[0] else "self-motion"
        rate = math.log(max(fault.radius[0], 1e-300)) / 1e-7
        report.warnings.append(
            f"{NO_STABLE_STEP}: at t = {lin.t[at]:.4g} s the {kind} mode has |lambda| >= 1 "
            f"for every h down to 0.1 us (growth rate {rate:.4g} 1/s as h -> 0: "
            + ("unstable in continuous time there)" if rate > SLOW_RATE
               else "the law leaves it at best neutral there)"))


def _frozen_reason(report: StabilityReport) -> str:
    h_max, uncertainty = report.max_stable_step_s, report.max_stable_step_uncertainty_s
    assert h_max is not None and uncertainty is not None, "a searched largest stable step"
    if h_max == 0.0:
        return next(w for w in report.warnings if w.startswith(NO_STABLE_STEP)) + \
            " (frozen time alone: the finite-horizon gain judges each step)"
    return (f"frozen-time spectral radius {report.spectral_radius:.4f} >= 1 at t = "
            f"{report.worst_time_s:.4g} s, h = {report.step_s * 1e3:.4g} ms "
            f"({report.coupling}); largest stable step {h_max * 1e3:.4g} ± "
            f"{uncertainty * 1e3:.2g} ms")
