"""A one-line progress bar on stderr for runs that take longer than a moment."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, label: str, enabled: bool | None = None,
                 delay_s: float = 1.0) -> None:
        self.total = max(total, 1)
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._start = time.perf_counter()
        self._next = self._start + delay_s
        self._shown = False

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + 0.2
        self._shown = True
        frac = min(done / self.total, 1.0)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}% "
                         f"{now - self._start:6.1f} s")
        sys.stderr.flush()

    def close(self) -> None:
        if self._shown:
            self.update(self.total)
            sys.stderr.write("\n")
