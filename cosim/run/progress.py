"""What a command is doing, on stderr, for work that takes longer than a moment: a bar for
the loop and a study's runs (done, failed, the time left), and a stage line for the rest
(building the plant FMU, generating and compiling a law, the start and its plan, the
stability check, the figures), with its time so far. Only on a terminal, and not with
--quiet (`enabled` False); nothing for what ends within `delay_s`.
"""

from __future__ import annotations

import sys
import threading
import time
from types import TracebackType

_WRITE = threading.Lock()
"""One line at a time: a stage's ticker writes from its own thread."""


def _write(text: str) -> None:
    with _WRITE:
        sys.stderr.write(text)
        sys.stderr.flush()


def _clock(seconds: float) -> str:
    minutes, seconds = divmod(int(round(seconds)), 60)
    return f"{minutes}:{seconds:02d}"


class Progress:
    """A bar of `total` items: `update(done, failed)` (`failed` of them not completed); the
    time left from the rate so far."""

    def __init__(self, total: int, label: str, enabled: bool | None = None,
                 delay_s: float = 1.0) -> None:
        self.total = max(total, 1)
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._start = time.perf_counter()
        self._next = self._start + delay_s
        self._shown = False
        self._last = (0, 0)

    def update(self, done: int, failed: int = 0) -> None:
        self._last = (done, failed)
        if not self.enabled:
            return
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + 0.2
        self._shown = True
        frac = min(done / self.total, 1.0)
        bar = "#" * int(30 * frac)
        elapsed = now - self._start
        left = f", {_clock(elapsed * (1 - frac) / frac)} left" if 0 < frac < 1 else ""
        counts = f" {done}/{self.total}" + (f" ({failed} not completed)" if failed else "") \
            if self.total > 1 and isinstance(done, int) else ""
        _write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%{counts} "
               f"{elapsed:6.1f} s{left}   ")

    def close(self) -> None:
        if self._shown:
            self._next = 0.0
            self.update(self.total, self._last[1])
            _write("\n")


class Stage:
    """`with Stage("compiling the law", enabled):` shows "compiling the law ... 12 s" while it
    lasts (from `delay_s` on, updated twice a second) and "compiling the law: 12.3 s" when
    it ends; nothing if it ends sooner or when not `enabled` (None: on a terminal)."""

    def __init__(self, label: str, enabled: bool | None = None, delay_s: float = 1.0) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.delay_s = delay_s
        self._done = threading.Event()
        self._shown = False
        self._start = 0.0
        self._ticker: threading.Thread | None = None

    def _tick(self) -> None:
        if self._done.wait(self.delay_s):
            return
        while True:
            self._shown = True
            _write(f"\r{self.label} ... {time.perf_counter() - self._start:.0f} s   ")
            if self._done.wait(0.5):
                return

    def __enter__(self) -> Stage:
        self._start = time.perf_counter()
        if self.enabled:
            self._ticker = threading.Thread(target=self._tick, daemon=True,
                                            name="selfmotion-stage")
            self._ticker.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self._done.set()
        if self._ticker is not None:
            self._ticker.join()
        if self._shown:
            ended = "" if kind is None else " (stopped)" if issubclass(
                kind, KeyboardInterrupt) else " (failed)"
            _write(f"\r{self.label}: {time.perf_counter() - self._start:.1f} s{ended}   \n")
