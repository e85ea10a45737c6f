"""What a run derives from its loop alone, kept between runs (docs/performance.md).

The start q0 with the task's feasibility problems, and the stability check's report, depend
on nothing but the resolved config, the plant FMU and this package's sources. They are
stored as JSON under the hash of those (`master.identity` of the loop, with robot/compiled.py
`key_digest`) in the cache folder, so reruns, sweeps and suites pay them once per distinct
loop. JSON keeps floats exactly (by repr, NaN included).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any, TypeVar

from selfmotion.robot.compiled import cache_folder, cache_folders, keep, key_digest, own_bytes

T = TypeVar("T")


def _name(kind: str, key: Any) -> str:  # noqa: ANN401 - any JSON-able description
    return f"{kind}_{key_digest(key)}.json"


def load(kind: str, key: Any, read: Callable[[dict[str, Any]], T | None]  # noqa: ANN401
         ) -> T | None:
    """What `read` makes of the data `store` kept for (kind, key), from the first cache
    folder (a read-only one's first: robot/compiled.py `cache_folders`) whose file it makes
    something of; None if none (never stored, unreadable, or not what `read` takes: a
    damaged file in one folder does not hide a good one in the next)."""
    for folder in cache_folders():
        try:
            data = json.loads(own_bytes(folder / "runs" / _name(kind, key)))
        except (OSError, ValueError, RecursionError):
            continue
        found = read(data) if isinstance(data, dict) else None
        if found is not None:
            return found
    return None


def store(kind: str, key: Any, data: dict[str, Any]) -> None:  # noqa: ANN401
    """Keeps `data` for (kind, key) (robot/compiled.py `keep`: whole or not at all)."""
    keep(cache_folder() / "runs" / _name(kind, key), json.dumps(data))
