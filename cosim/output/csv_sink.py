"""results.csv as the run goes: blocks of rows formatted and appended by a child process.

The loop hands each block of rows (float64) to a `CsvSink`; a small child process
(cosim/output/csv_writer.py, standard library only) formats and appends it, so that the loop does
not format numbers. The child is spawned, not forked: it starts in milliseconds on the other
core, holds none of the run's files or sockets, and is safe to start from a process with
threads (a Dask worker). There is one child per results file. `close()` returns once every
row is on disk; the child then exits and is reaped when the next sink starts or at exit.
The child also ends when the run's process dies, whatever kills it, after writing what it
was sent (EOF on its pipe, or its parent gone). It runs in its own process group, so Ctrl-C
at the terminal reaches only the run, which closes the sink. A failed write (a full disk, a
file-size limit) leaves the rows before it intact (the torn block is cut off) and reaches
the run once, as a `WriteError`.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import select
import subprocess
import sys
from pathlib import Path

import numpy as np

from selfmotion.cosim.output import csv_writer
from selfmotion.cosim.run.lifetime import uninterrupted

PIPE_BYTES = 1 << 20
"""The pipe to the writer holds this much (about 20 blocks) while the writer starts."""
F_SETPIPE_SZ = 1031
"""fcntl(2) command that sets a pipe's capacity (Linux)."""
_ending: list[subprocess.Popen] = []
"""Writers that acknowledged their last block and are exiting."""


class WriteError(RuntimeError):
    """results.csv could not be written; the rows before the failed block are on disk."""


@atexit.register
def reap(timeout: float = 5.0) -> None:
    """Waits for the writers that are exiting (kills one that takes longer than `timeout`)."""
    while _ending:
        process = _ending.pop()
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


class CsvSink:
    """results.csv of one run: the writer starts now (so that it is ready when the loop
    starts), the file with its header at the first block, then blocks of rows as they come.
    A sink closed with no block writes no file."""

    def __init__(self, path: Path, header: list[str]) -> None:
        self.path = path
        self.header = header
        self.rows = 0
        """Rows on disk or on their way (not counting a failed block and what follows)."""
        self._error: str | None = None
        self._closed = False
        reap()
        source, self._pipe = os.pipe()
        replies, reply = os.pipe()
        with contextlib.suppress(OSError):  # a larger pipe, where the system allows
            fcntl.fcntl(self._pipe, F_SETPIPE_SZ, PIPE_BYTES)
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-I", "-S", csv_writer.__file__, str(source), str(reply),
                 str(os.getpid()), str(len(header)), str(path)],
                pass_fds=(source, reply), stdin=subprocess.DEVNULL, process_group=0)
        finally:
            os.close(source)
            os.close(reply)
        self._replies = os.fdopen(replies, "rb")

    def _fail(self, why: str) -> None:
        """Raises the error; `why` is "ROWS<tab>ERROR" from the writer, or the error."""
        rows, _, error = why.rpartition("\t")
        self._error = error
        on_disk = f"its {rows} rows before are on disk" if rows else "the rows before are on disk"
        raise WriteError(f"writing {self.path} failed: {error}; {on_disk}")

    def write(self, block: np.ndarray) -> None:
        if self._error is not None:
            return
        if select.select([self._replies], [], [], 0)[0]:
            self._fail(self._replies.readline().decode().strip() or "the writer process ended")
        if self.rows == 0:
            try:
                self.path.write_text(",".join(self.header) + "\n")
            except OSError as e:
                self._fail(f"0\t{e.strerror or e}")
        data = np.ascontiguousarray(block, dtype=np.float64).tobytes()
        try:
            with uninterrupted():  # a message half written would garble the rest
                _write_all(self._pipe, csv_writer.LENGTH.pack(len(data)) + data)
        except OSError:
            self._fail("the writer process ended")
        self.rows += len(block)

    def close(self) -> None:
        """Returns once every row is on disk (raises WriteError if a write failed)."""
        if self._closed:
            return
        self._closed = True
        why = None
        try:
            with uninterrupted():
                _write_all(self._pipe, csv_writer.LENGTH.pack(0))
            while (line := self._replies.readline()) != b"\n":  # the rest is being written
                if not line:
                    why = why or "the writer process ended"
                    break
                why = line.decode().strip()
        except OSError:
            why = "the writer process ended"
        finally:
            os.close(self._pipe)
            self._replies.close()
            _ending.append(self._process)
        if why is not None and self._error is None:
            self._fail(why)
