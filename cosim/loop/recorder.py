"""What the master records each step, with no Python arithmetic on the per-step path.

`Recorder` is one compiled CasADi function of (t, y, τ, diagnostics), y the plant FMU's
outputs (cosim/loop/components.py `outputs`: q, q̇, the tool point x and the joints' positions),
that returns the whole results row (x_d, e, error energy, every clearance by the exact segment
distance, …) and the watch's verdict. Rows collect in a preallocated block; a full block
updates the run's figures (vectorised) and goes to its sink (cosim/output/results.py
`results_sink`: results.csv written by a thread, results.arrow, or both) or a
`MemorySink`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from selfmotion.controllers.registry import Statistics
from selfmotion.controllers.tunable import Tunables
from selfmotion.cosim.config import WatchConfig
from selfmotion.cosim.output.results import SELF, ResultsSink, columns
from selfmotion.cosim.run.trajectory import HalfCircle
from selfmotion.fmu import contract
from selfmotion.robot import ArmModel, ArmParameters
from selfmotion.robot.compiled import Evaluator, cached
from selfmotion.robot.obstacles import (
    SELF_SAFETY,
    ProtectedCircle,
    segment_squared_distance,
    squared_distance,
)
from selfmotion.robot.planner import PlannedPath

BLOCK_ROWS = 2048
"""Rows per block: results.csv lags the run by at most this many steps."""
LEFT_PLAN = 0.3
"""rad: a run has left its planned self-motion when a joint is this far from the plan's."""
WATCH_LIMITS = {2: "max_torque_Nm", 3: "max_tracking_error_m", 4: "max_error_energy"}
"""The watch's codes (1: a non-finite state or torque) and the limit each one checks."""


class MemorySink:
    """Keeps the blocks of rows in memory (the stability check's nominal run)."""

    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []

    def write(self, block: np.ndarray) -> None:
        self.blocks.append(block.copy())

    def close(self) -> None:
        pass

    def rows(self, ncols: int) -> np.ndarray:
        return np.vstack(self.blocks) if self.blocks else np.empty((0, ncols))


def row_function(model: ArmModel, trajectory: HalfCircle, circles: list[ProtectedCircle],
                 kp: float, watch: WatchConfig, n_diagnostics: int) -> Evaluator:
    """``recorder(t, y, tau, diagnostics, p) → (row, check)``, compiled once per arm,
    number of zones and of diagnostics; p holds the trajectory, the zones, kp and the
    watch's limits (controllers/tunable.py), set here.

    row: the results.csv row; check: [the watch's code, the sum of the row (NaN if any is)].
    The clearances come from the FMU's outputs (the joints and the tool point); the task
    velocity J q̇ of the error energy from `model`, the configured arm's. Loaded from the
    cache when made for the same structure before (robot/compiled.py `cached`).
    """
    tunables = Tunables()
    path, zones = tunables.reference(trajectory), tunables.circles(circles)
    kp_p = tunables.scalar("controller.kp", kp)
    limits = [tunables.scalar(f"watch.{name}", getattr(watch, name))
              for name in ("max_tracking_error_m", "max_torque_Nm", "max_error_energy")]
    key = (model.params, n_diagnostics, tunables.names)
    evaluator = Evaluator(cached("recorder", key, lambda: _row_function(
        model, path, zones, kp_p, limits, n_diagnostics, tunables.symbol)))
    evaluator.inputs[4][:] = tunables.values
    return evaluator


def _row_function(model: ArmModel, trajectory: HalfCircle, circles: list[ProtectedCircle],
                  kp: ca.SX, limits: list[ca.SX], n_diagnostics: int, p: ca.SX
                  ) -> ca.Function:
    """The row and the check of `row_function`, the watch's `limits` (the tracking error,
    the torque, the error energy) and the other numbers elements of p."""
    max_tracking_error, max_torque, max_error_energy = limits
    n = model.n
    t = ca.SX.sym("t")
    k = model.params.dimension
    layout = contract.PlantOutputs(n, k)
    y = ca.SX.sym("y", layout.size)
    tau = ca.SX.sym("tau", n)
    diag = ca.SX.sym("diagnostics", n_diagnostics)
    q, qd, x = y[layout.q], y[layout.qd], y[layout.tool]
    # The link segments' end points (k×(s+1)): their joints' outputs, then the tool point.
    joints = ca.reshape(y[layout.joints], k, n)
    points = ca.horzcat(*(joints[:, c] for c in model.params.segment_columns), x)
    radii = model.params.radii
    xd, xd_dot, _ = trajectory.symbolic(t)
    e = xd - x
    ed = xd_dot - model.jacobian(q, ca.DM(model.p0))[:k, :] @ qd
    energy = 0.5 * ca.dot(ed, ed) + 0.5 * kp * ca.dot(e, e)
    def clearance_of(c: ProtectedCircle, i: int) -> ca.SX:
        """The exact clearance of link segment i's capsule (radius 0: the segment's)."""
        d = ca.sqrt(squared_distance(ca.vertcat(*c.center), points[:, i], points[:, i + 1],
                                     "segment"))
        return d - c.radius - radii[i] if radii[i] else d - c.radius

    clearance = [clearance_of(c, i) for c in circles for i in range(model.params.segments)]
    clearance += [ca.sqrt(segment_squared_distance(points[:, i], points[:, i + 1], points[:, j],
                                                   points[:, j + 1], "segment"))
                  - radii[i] - radii[j] - SELF_SAFETY for i, j in model.params.self_collision]
    held = []
    if model.params.orientation:  # the angle of the rotation from R_d to R, rad
        R = ca.reshape(y[layout.rotation], 3, 3).T  # R[i,j] row by row
        E = ca.DM(np.array(model.params.orientation).reshape(3, 3)).T @ R
        sine = 0.5 * ca.norm_2(ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0],
                                          E[1, 0] - E[0, 1]))
        held = [ca.atan2(sine, 0.5 * (ca.trace(E) - 1))]
    row = ca.vertcat(t, q, qd, tau, x, xd, e, energy, *held, *clearance, diag)
    verdict = ca.if_else(ca.mmax(ca.fabs(tau)) > max_torque, 2, ca.if_else(
        ca.norm_2(e) > max_tracking_error, 3, ca.if_else(energy > max_error_energy, 4, 0)))
    return ca.Function("recorder", [t, y, tau, diag, p],
                       [ca.densify(row), ca.vertcat(verdict, ca.sum1(row))],
                       ["t", "y", "tau", "diagnostics", "p"], ["row", "check"])


class Recorder:
    """The results row and the watch of one run, and the run's running figures."""

    def __init__(self, evaluate: Evaluator, obstacles: list[str], params: ArmParameters,
                 diagnostics: tuple[str, ...], watch: WatchConfig,
                 sink: Callable[[list[str]], ResultsSink]) -> None:
        self.evaluate = evaluate
        self.row, self.check = evaluate.outputs
        n = self.n = params.n
        self.segments = params.segments
        self.header = columns(params, obstacles, diagnostics)
        self.block = np.empty((BLOCK_ROWS, len(self.header)))
        self.filled = 0
        self.sink = sink(self.header)
        self.watch = watch
        self.diagnostics = diagnostics
        self.torque_limits = params.free_torque_limits
        self._tau = slice(self.header.index("tau[1]"), self.header.index(f"tau[{n}]") + 1)
        self._e = [self.header.index(f"e[{k + 1}]") for k in range(params.dimension)]
        self._energy = self.header.index("error_energy")
        self._orientation = self._energy + 1 if params.orientation else None
        self._clear0 = self._energy + 1 + bool(params.orientation)
        self._pairs0 = self._clear0 + self.segments * len(obstacles)
        self._diag0 = self._pairs0 + len(params.self_collision)
        self.groups = [*obstacles, *([SELF] if params.self_collision else [])]
        """The zones' names, then `SELF` for the self-collision pairs: min_clearance_m's."""
        self.rows = 0
        self._q = slice(self.header.index("q[1]"), self.header.index(f"q[{n}]") + 1)
        self.max_error_time = math.nan
        self.min_clearance_time = np.full(len(self.groups), math.nan)
        self.peak_torque_time = np.full(n, math.nan)
        self.first_torque_violation_time = math.nan
        self.q_min, self.q_max = np.full(n, np.inf), np.full(n, -np.inf)
        self.q_min_time, self.q_max_time = np.full(n, math.nan), np.full(n, math.nan)
        self.max_error = 0.0
        self.max_orientation_error = 0.0
        self._sum_sq_error = 0.0
        self.min_clearance = np.full(len(self.groups), np.inf)
        self.intrusion_steps = 0
        self.peak_torque = np.zeros(n)
        self.torque_limit_violations = 0
        self.diagnostic_min = np.full(len(diagnostics), np.inf)
        self.diagnostic_max_abs = np.zeros(len(diagnostics))
        self.diagnostic_positive_steps = np.zeros(len(diagnostics), dtype=int)
        self.plan: PlannedPath | None = None
        """The planned self-motion the run started on, if any (`follow`)."""
        self.max_plan_deviation = 0.0
        self.left_plan: tuple[float, int, float] | None = None
        """(t, joint, |q − q_plan|) where the run first left its plan by LEFT_PLAN."""

    def follow(self, plan: PlannedPath) -> None:
        """Measure how far q strays from `plan` (rad), from now on."""
        self.plan = plan

    def bind(self, t: np.ndarray, y: np.ndarray, tau: np.ndarray, diag: np.ndarray) -> None:
        """Read the inputs from these arrays from now on (no copies per step)."""
        for i, array in enumerate((t, y, tau, diag)):
            self.evaluate.bind_input(i, array)

    def record(self) -> int:
        """Evaluates and stores the row; returns the watch's code (0: fine)."""
        self.evaluate()
        self.block[self.filled] = self.row
        self.filled += 1
        if self.filled == BLOCK_ROWS:
            self.flush()
        code = int(self.check[0])
        return 1 if code == 0 and math.isnan(self.check[1]) else code

    def reason(self, code: int) -> str:
        """What the watch saw in the last row, with the value and the limit."""
        t = self.row[0]
        if code == 1:
            return f"non-finite state or torque at t = {t:.4g} s"
        value, unit, what = {
            2: (np.max(np.abs(self.row[self._tau])), "N.m", "|tau|"),
            3: (np.hypot.reduce(self.row[self._e]), "m", "tracking error"),
            4: (self.row[self._energy], "m2/s2", "error energy"),
        }[code]
        key = WATCH_LIMITS[code]
        return (f"{what} {value:.4g} {unit} above watch.{key} = "
                f"{getattr(self.watch, key):.4g} {unit} at t = {t:.4g} s")

    def flush(self) -> None:
        block = self.block[:self.filled]
        if not len(block):
            return
        self.rows += len(block)
        t = block[:, 0]
        err = np.hypot.reduce(block[:, self._e], axis=1)
        if np.nanmax(err, initial=0.0) > self.max_error:
            k = int(np.nanargmax(err))
            self.max_error, self.max_error_time = float(err[k]), float(t[k])
        self._sum_sq_error += float(np.nansum(err * err))
        if self._orientation is not None:
            self.max_orientation_error = max(self.max_orientation_error, float(np.nanmax(
                block[:, self._orientation], initial=0.0)))
        zones = block[:, self._clear0:self._pairs0].reshape(len(block), -1, self.segments)
        per_zone = np.fmin.reduce(zones, axis=2)  # rows × zones (and the pairs')
        if self._diag0 > self._pairs0:
            per_zone = np.column_stack([per_zone, np.fmin.reduce(
                block[:, self._pairs0:self._diag0], axis=1)])
        if per_zone.shape[1]:
            k = np.argmin(np.where(np.isnan(per_zone), np.inf, per_zone), axis=0)
            lowest = per_zone[k, np.arange(per_zone.shape[1])]
            lower = lowest < self.min_clearance
            self.min_clearance = np.where(lower, lowest, self.min_clearance)
            self.min_clearance_time = np.where(lower, t[k], self.min_clearance_time)
        self.intrusion_steps += int(np.sum(np.any(block[:, self._clear0:self._diag0] < 0,
                                                  axis=1)))
        tau = np.abs(block[:, self._tau])
        k = np.argmax(np.where(np.isnan(tau), -np.inf, tau), axis=0)
        highest = tau[k, np.arange(self.n)]
        higher = highest > self.peak_torque
        self.peak_torque = np.where(higher, highest, self.peak_torque)
        self.peak_torque_time = np.where(higher, t[k], self.peak_torque_time)
        over = np.any(tau > self.torque_limits * (1 + 1e-9), axis=1)
        if over.any() and math.isnan(self.first_torque_violation_time):
            self.first_torque_violation_time = float(t[np.argmax(over)])
        self.torque_limit_violations += int(np.sum(over))
        q = block[:, self._q]
        k_lo = np.argmin(np.where(np.isnan(q), np.inf, q), axis=0)
        k_hi = np.argmax(np.where(np.isnan(q), -np.inf, q), axis=0)
        lo, hi = q[k_lo, np.arange(self.n)], q[k_hi, np.arange(self.n)]
        self.q_min_time = np.where(lo < self.q_min, t[k_lo], self.q_min_time)
        self.q_max_time = np.where(hi > self.q_max, t[k_hi], self.q_max_time)
        self.q_min, self.q_max = np.fmin(self.q_min, lo), np.fmax(self.q_max, hi)
        if self.plan is not None:
            self._watch_plan(t, q)
        diag = block[:, self._diag0:]
        if diag.shape[1]:
            self.diagnostic_min = np.fmin(self.diagnostic_min, np.fmin.reduce(diag, axis=0))
            self.diagnostic_max_abs = np.fmax(self.diagnostic_max_abs,
                                              np.fmax.reduce(np.abs(diag), axis=0))
            self.diagnostic_positive_steps += np.sum(diag > 0, axis=0)
        self.filled = 0
        self.sink.write(block)  # after the figures: a write error leaves them whole

    def _watch_plan(self, t: np.ndarray, q: np.ndarray) -> None:
        plan = self.plan
        assert plan is not None, "called with a plan"
        ref = np.column_stack([np.interp(t, plan.times, plan.q[:, i]) for i in range(self.n)])
        deviation = np.abs(q - ref)
        worst = np.fmax.reduce(deviation, axis=1)
        self.max_plan_deviation = max(self.max_plan_deviation, float(np.nanmax(worst,
                                                                              initial=0.0)))
        over = worst > LEFT_PLAN
        if over.any() and self.left_plan is None:
            k = int(np.argmax(over))
            j = int(np.nanargmax(deviation[k]))
            self.left_plan = (float(t[k]), j, float(deviation[k, j]))

    def plan_events(self) -> list[str]:
        """The run leaving its plan, if it did: one sentence for the summary's events."""
        if self.left_plan is None:
            return []
        t, j, deviation = self.left_plan
        return [f"left the planned self-motion at t = {t:.4g} s: q{j + 1} {deviation:.3g} rad "
                f"from the plan's (more than {LEFT_PLAN:g} rad; the plan is collision-free "
                "to the end, a law that leaves it may not be)"]

    def close(self) -> None:
        try:
            self.flush()
        finally:
            self.sink.close()

    def figures(self) -> dict[str, Any]:
        figures: dict[str, Any] = {
            "max_tracking_error_m": self.max_error,
            "rms_tracking_error_m": math.sqrt(self._sum_sq_error / self.rows)
            if self.rows else math.nan,
            "min_clearance_m": {name: (float(v) if math.isfinite(v) else None)
                                for name, v in zip(self.groups, self.min_clearance,
                                                   strict=True)},
            "intrusion_steps": self.intrusion_steps,
            "peak_torque_Nm": [float(v) for v in self.peak_torque],
            "torque_limit_violations": self.torque_limit_violations,
            "q_range_rad": [[float(a), float(b)] for a, b in zip(self.q_min, self.q_max,
                                                                  strict=True)],
            "times_s": {
                "max_tracking_error": self.max_error_time,
                "min_clearance": {name: float(v) for name, v in zip(
                    self.groups, self.min_clearance_time, strict=True)},
                "peak_torque": [float(v) for v in self.peak_torque_time],
                "first_torque_limit_violation": self.first_torque_violation_time,
                "q_min": [float(v) for v in self.q_min_time],
                "q_max": [float(v) for v in self.q_max_time],
            },
        }
        if self.plan is not None:
            figures["max_plan_deviation_rad"] = self.max_plan_deviation
        if self._orientation is not None:
            figures["max_orientation_error_rad"] = self.max_orientation_error
        return figures

    def statistics(self, median_us: float | None, p99_us: float | None) -> Statistics:
        """The diagnostics' figures so far, for the controller's own summary figures
        (controllers/registry.py), with its median and 99th-percentile time per step."""
        names = self.diagnostics
        return Statistics(
            dict(zip(names, self.diagnostic_min.tolist(), strict=True)),
            dict(zip(names, self.diagnostic_max_abs.tolist(), strict=True)),
            dict(zip(names, self.diagnostic_positive_steps.tolist(), strict=True)),
            median_us, p99_us)
