"""The files of a run: the columns of results.csv, summary.json, reading results back."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def columns(obstacles: list[str], links: tuple[str, ...],
            diagnostics: tuple[str, ...] = ()) -> list[str]:
    """results.csv's columns for an arm with these links (one per joint) (docs/config.md)."""
    names = ["time"]
    joints = len(links)
    for base, n in (("q", joints), ("qd", joints), ("tau", joints), ("x", 2), ("xd", 2),
                    ("e", 2)):
        names += [f"{base}[{i + 1}]" for i in range(n)]
    names.append("error_energy")
    names += [f"clearance.{o}.{link}" for o in obstacles for link in links]
    return names + list(diagnostics)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _clean(value: Any) -> Any:
    """JSON has no NaN or Inf: they become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        return _clean(value.item())
    return value


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """Atomically (a temporary file renamed); an OSError names `path`."""
    partial = path.with_suffix(".json.partial")
    try:
        partial.write_text(json.dumps(_clean(summary), indent=2) + "\n")
        partial.replace(path)
    except OSError as e:
        partial.unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror, str(path)) from None


def read_results(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True, deletechars="", ndmin=1)
    if data.size == 0:
        return {}
    return {name: np.atleast_1d(data[name]) for name in data.dtype.names}
