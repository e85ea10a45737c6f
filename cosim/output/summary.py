"""A run's summary.json as the tables read it: `RunSummary`, one row of compare, sweep and
suite tables."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

LENGTH_SCALE = {"m": 1.0, "mm": 1e3}
"""Length units a row can be written in, and their factor from m."""


@dataclass(frozen=True)
class RunSummary:
    """The figures of one run that tables show (summary.json has them all; docs/config.md)."""

    controller: str | None = None
    status: str | None = None
    reason: str | None = None
    passed: bool | None = None
    """The verdict (None: not judged)."""
    failed: list[str] = field(default_factory=list)
    """The failed requirements' names."""
    max_tracking_error_m: float | None = None
    rms_tracking_error_m: float | None = None
    min_clearance_m: dict[str, float | None] = field(default_factory=dict)
    """Per protected zone."""
    intrusion_steps: int | None = None
    peak_torque_Nm: list[float] = field(default_factory=list)
    torque_limit_violations: int | None = None
    spectral_radius: float | None = None
    max_stable_step_s: float | None = None
    wall_time_s: float | None = None
    controller_median_us: float | None = None

    @classmethod
    def of(cls, summary: dict[str, Any]) -> RunSummary:
        """From the dict of a summary.json (any key may be missing: a run that ended early)."""
        verdict = summary.get("verdict") or {"pass": None, "failed": []}
        stability = summary.get("stability") or {}
        return cls(
            summary.get("controller"), summary.get("status"), summary.get("reason"),
            verdict["pass"], [f["requirement"] for f in verdict["failed"]],
            summary.get("max_tracking_error_m"), summary.get("rms_tracking_error_m"),
            dict(summary.get("min_clearance_m") or {}), summary.get("intrusion_steps"),
            list(summary.get("peak_torque_Nm") or []), summary.get("torque_limit_violations"),
            stability.get("spectral_radius"), stability.get("max_stable_step_s"),
            summary.get("wall_time_s"), summary.get("controller_median_us"))

    def row(self, length: str = "m") -> dict[str, Any]:
        """The figures as one table row, lengths in `length` (m or mm: the column names
        end in the unit)."""
        scale = LENGTH_SCALE[length]

        def scaled(value: float | None) -> float | None:
            return None if value is None else value * scale

        row: dict[str, Any] = {
            "status": self.status, "pass": self.passed,
            "failed": " ".join(self.failed) or None, "reason": self.reason,
            f"max_tracking_error_{length}": scaled(self.max_tracking_error_m),
            f"rms_tracking_error_{length}": scaled(self.rms_tracking_error_m),
        }
        for zone, value in self.min_clearance_m.items():
            row[f"min_clearance_{zone}_{length}"] = scaled(value)
        row["intrusion_steps"] = self.intrusion_steps
        for i, value in enumerate(self.peak_torque_Nm):
            row[f"peak_torque_{i + 1}_Nm"] = value
        row.update(torque_limit_violations=self.torque_limit_violations,
                   spectral_radius=self.spectral_radius,
                   max_stable_step_s=self.max_stable_step_s, wall_time_s=self.wall_time_s,
                   controller_median_us=self.controller_median_us)
        return row
