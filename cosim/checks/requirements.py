"""Pass or fail: a run's figures against the `[requirements]` of its config (docs/config.md).

`verdict(cfg, summary)` returns ``{"pass": bool, "failed": [{"requirement", "value", "limit",
"time_s"}]}``: each failed requirement with the value the run reached, the limit it broke and
when (s). A run that did not complete fails the requirement ``completed``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from selfmotion.controllers.registry import ControllerType, controller_type
from selfmotion.cosim.config import RunConfig


def _failure(requirement: str, value: Any, limit: Any, time_s: float | None) -> dict[str, Any]:
    t = None if time_s is None or not math.isfinite(time_s) else float(time_s)
    return {"requirement": requirement, "value": value, "limit": limit, "time_s": t}


def verdict(cfg: RunConfig, summary: dict[str, Any]) -> dict[str, Any]:
    failed = []
    if summary["status"] != "completed":
        failed.append(_failure("completed", summary["status"], "completed",
                               summary.get("sim_time_s")))
    r = cfg.requirements
    times = summary.get("times_s")
    if not r.enabled or times is None:
        return {"pass": not failed, "failed": failed}
    error = summary["max_tracking_error_m"]
    if not error <= r.max_tracking_error_m:
        failed.append(_failure("max_tracking_error_m", error, r.max_tracking_error_m,
                               times["max_tracking_error"]))
    held = summary.get("max_orientation_error_rad")
    if held is not None and not held <= r.max_orientation_error_rad:
        failed.append(_failure("max_orientation_error_rad", held, r.max_orientation_error_rad,
                               None))
    limits = {z.name: z.min_clearance_m for z in r.zones}
    for zone, value in summary["min_clearance_m"].items():
        limit = limits.get(zone, r.min_clearance_m)
        if value is not None and value < limit:
            failed.append(_failure(f"min_clearance_m.{zone}", value, limit,
                                   times["min_clearance"][zone]))
    if r.torque_limits and summary["torque_limit_violations"]:
        P = cfg.plant_parameters
        failed.append(_failure("torque_limits", summary["peak_torque_Nm"],
                               P.free_torque_limits.tolist(),
                               times["first_torque_limit_violation"]))
    if r.joint_range:
        ranges = cfg.plant_parameters.free_joint_limits
        for i, ((lo, hi), (q_lo, q_hi)) in enumerate(zip(ranges, summary["q_range_rad"],
                                                         strict=True)):
            if q_lo < lo:
                failed.append(_failure(f"joint_range.q{i + 1}", q_lo, float(lo),
                                       times["q_min"][i]))
            if q_hi > hi:
                failed.append(_failure(f"joint_range.q{i + 1}", q_hi, float(hi),
                                       times["q_max"][i]))
    for f in law_type(cfg, summary).judge(r, summary):  # the law's own requirements
        failed.append(_failure(f.requirement, f.value, f.limit, f.time_s))
    return {"pass": not failed, "failed": failed}


def law_type(cfg: RunConfig, summary: dict[str, Any]) -> ControllerType:
    """The controller whose requirements judge the run: the configured one or, for a
    controller FMU that this package exported, the one it was exported from."""
    return controller_type(summary.get("controller_fmu_exported_from") or cfg.controller.type)


def describe(failure: dict[str, Any]) -> str:
    """One line for a user: what failed, by how much, when."""
    name, value, limit = failure["requirement"], failure["value"], failure["limit"]
    when = f" at t = {failure['time_s']:.4g} s" if failure["time_s"] is not None else ""
    if name == "completed":
        return f"completed: the run {value}{when}"
    below = name.startswith("min_clearance") or (name.startswith("joint_range")
                                                 and value < limit)
    text = [", ".join(f"{v:.4g}" for v in np.ravel(x)) for x in (value, limit)]
    return f"{name}: {text[0]} {'below' if below else 'above'} {text[1]}{when}"
