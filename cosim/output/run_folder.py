"""An output folder that one command writes at a time.

`RunFolder(path, label, kind)` checks the folder (a folder, creatable, writable), takes an
exclusive lock on ``path/.selfmotion.lock`` for as long as it is open (a second command into
the same folder is refused at once, naming the holder), and clears the files an earlier
command of the same kind left there, so that no file in it is older than the command. The
lock file keeps the folder's kind (``run``, ``sweep``, ``comparison``, and ``point`` or
``variant`` for the runs a sweep or a comparison makes): a folder that holds a sweep is
refused to a run, and so on, rather than mixed; a sweep or comparison removes only the
point or variant folders of its own earlier runs. The lock is an ``flock``: the
kernel releases it when the holder dies, however it dies.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import sys
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType

from selfmotion.cosim.config import ConfigError
from selfmotion.cosim.output.results import RESULTS_FILES

LOCK = ".selfmotion.lock"
RUN_FILES = (*RESULTS_FILES.values(), "summary.json", "stability.json", "trajectory.png",
             "torques.png", "tracking_error.png", "clearance.png", "stability.png", "report.html",
             "animation.gif", "animation.mp4", "*.partial")
"""What a run writes into its folder (its rows in every format, the plots of
cosim/figures/plots.py)."""


def kind_of(path: Path) -> str | None:
    """The kind of command that wrote the folder, if one did."""
    try:
        return (path / LOCK).read_text(errors="replace").split("\n", 1)[0] or None
    except OSError:
        return None


def remove_stale(path: Path, kind: str, keep: set[str]) -> None:
    """Removes the subfolders of `path` that a command made as `kind` and that are not in
    `keep` (the points or variants of an earlier, larger sweep or comparison)."""
    for old in path.iterdir():
        if old.name not in keep and old.is_dir() and kind_of(old) == kind:
            with RunFolder(old, f"{kind} folder", kind, clear=()):  # in use: refused
                shutil.rmtree(old)


class FolderInUse(ConfigError):
    """Another command holds the folder's lock."""


class RunFolder:
    """The lock on an output folder, held between `__enter__` and `__exit__`."""

    def __init__(self, path: Path, label: str, kind: str = "run",
                 clear: tuple[str, ...] = RUN_FILES) -> None:
        self.path = path
        self.label = label
        self.kind = kind
        self.clear = clear
        self._fd: int | None = None

    def _error(self, why: str) -> ConfigError:
        return ConfigError(f"{self.label} {self.path}: {why}")

    def __enter__(self) -> RunFolder:
        path = self.path
        absolute = Path(os.path.abspath(path))
        if absolute == Path(absolute.anchor):
            raise self._error("the root of the file system is no run folder")
        try:
            if path.exists() and not path.is_dir():
                raise self._error("not a folder")
            path.mkdir(parents=True, exist_ok=True)
        except OSError as e:  # e.g. a name too long, a parent that is a file
            raise self._error(f"cannot create the folder: {e.strerror or e}") from None
        if not os.access(path, os.W_OK | os.X_OK):
            raise self._error("not writable")
        try:
            fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise self._error(f"cannot create its lock file: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 4096).decode(errors="replace").splitlines()[1:]
            os.close(fd)
            raise FolderInUse(f"{self.label} {path}: in use by "
                              f"{holder[0] if holder else 'another process'}; wait for it to "
                              "end or choose another folder") from None
        kind = (os.read(fd, 4096).decode(errors="replace").splitlines() or [""])[0]
        if kind not in ("", self.kind):
            os.close(fd)
            raise self._error(f"holds a {kind}, which this {self.kind} would mix with; choose "
                              "another folder")
        os.ftruncate(fd, 0)
        command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
        started = datetime.now(UTC).isoformat(timespec="seconds")
        os.pwrite(fd, f"{self.kind}\npid {os.getpid()} ({command}, since {started})\n"
                  .encode(), 0)
        self._fd = fd
        try:
            self._clear()
        except OSError as e:
            self.__exit__(None, None, None)
            raise self._error(f"cannot clear the previous run's files: {e}") from None
        return self

    def _clear(self) -> None:
        for pattern in self.clear:
            for old in self.path.glob(pattern):
                if old.is_dir():
                    shutil.rmtree(old)
                else:
                    old.unlink()

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):  # the kind stays, the holder goes
                os.ftruncate(self._fd, 0)
                os.pwrite(self._fd, f"{self.kind}\n".encode(), 0)
            os.close(self._fd)
            self._fd = None
