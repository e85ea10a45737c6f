"""Process lifetime: how a run learns it must stop, and how its children end with it.

Ctrl-C (SIGINT), SIGTERM and SIGHUP (the terminal closed) all end a run as `aborted` with its
summary written: SIGTERM and SIGHUP are turned into `Interrupted`, a KeyboardInterrupt that
says which signal it was. Nothing outlives a run, even one killed with SIGKILL: a sweep's
Dask workers ask the kernel to kill them when their parent dies (`die_with_parent`), and
results.csv is written by a thread of the run's process (cosim/output/csv_sink.py).
`signals_blocked` starts children that never see the terminal's Ctrl-C, and
`uninterrupted` holds signals back while a block is handed to that thread.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import threading
from collections.abc import Iterator
from types import FrameType

PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal a process receives when its parent exits (Linux)."""


class Interrupted(KeyboardInterrupt):
    """The run was asked to stop; str() is why ('terminated (SIGTERM)')."""


def reason_of(interrupt: KeyboardInterrupt) -> str:
    return str(interrupt) or "interrupted (Ctrl-C)"


STOPPING = {signal.SIGTERM: "terminated (SIGTERM)", signal.SIGHUP: "hung up (SIGHUP)"}


def _stop(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(STOPPING[signal.Signals(signum)])


def stop_on_signals() -> None:
    """SIGTERM and SIGHUP raise `Interrupted` in the main thread, as Ctrl-C raises
    KeyboardInterrupt."""
    if threading.current_thread() is threading.main_thread():
        for sig in STOPPING:
            signal.signal(sig, _stop)


def die_with_parent() -> None:
    """In a child: the kernel sends SIGKILL when the parent exits, however it exits (Linux;
    elsewhere nothing). Exits now if the parent went before the request took effect."""
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os._exit(1)


@contextlib.contextmanager
def signals_blocked(*signals: int) -> Iterator[None]:
    """`signals` held back in this thread, and in every thread and process started in the
    block (a blocked mask is inherited across fork and exec): children started so never see
    a Ctrl-C or a hang-up meant for us. Ours are delivered when the block ends."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextlib.contextmanager
def uninterrupted() -> Iterator[None]:
    """Ctrl-C, SIGTERM and SIGHUP wait until the block ends (a block of rows half handed to the
    CSV writer's thread would leave its queue's count wrong), then act as they would have.
    Signals reach Python only in the main thread: elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[signal.Signals] = []
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, *STOPPING)}
    for sig in handlers:
        signal.signal(sig, lambda signum, frame: pending.append(signal.Signals(signum)))
    try:
        yield
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        for sig in pending:
            handler = handlers[sig]
            if callable(handler):
                handler(sig, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), sig)
