"""What a run derives from its loop alone, kept between runs (docs/performance.md).

The start q0 with the task's feasibility problems, and the stability check's report, depend
on nothing but the resolved config, the plant FMU and this package's sources. They are
stored as JSON under the hash of those (`master.identity` of the loop, with robot/compiled.py
`key_digest`) in the cache folder, so reruns, sweeps and suites pay them once per distinct
loop. JSON keeps floats exactly (by repr, NaN included).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from selfmotion.robot.compiled import cache_folder, keep, key_digest


def _path(kind: str, key: Any) -> Path:  # noqa: ANN401 - any JSON-able description
    return cache_folder() / "runs" / f"{kind}_{key_digest(key)}.json"


def load(kind: str, key: Any) -> dict[str, Any] | None:  # noqa: ANN401
    """What `store` kept for (kind, key), or None (never stored, or unreadable)."""
    try:
        data = json.loads(_path(kind, key).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def store(kind: str, key: Any, data: dict[str, Any]) -> None:  # noqa: ANN401
    """Keeps `data` for (kind, key) (robot/compiled.py `keep`: whole or not at all)."""
    keep(_path(kind, key), json.dumps(data))
