"""results.csv as the run goes: blocks of rows formatted and appended by pyarrow's CSV writer,
in a thread of the run's process.

The loop hands each block of rows (float64) to a `CsvSink`, which copies it, transposed, into
the columns of an Arrow record batch and returns; the sink's thread formats the batch and
appends it to the file (`pyarrow.csv.CSVWriter`: C++, without holding the GIL) while the loop
goes on, so that the loop formats no number. Each value is written as the shortest decimal
that reads back as the same float64 (`repr`'s digits, Arrow's notation: 0.00001, 2.5e-7,
1e+20, nan, inf, -0). A block is
handed over only once the one before it is on disk: the file lags the loop by one block at
most. `close()` returns once every row is on disk, the thread ended; the sinks a process left
open are closed as it exits (`reap`), so that an error, Ctrl-C or SIGTERM keeps every block
handed over. A SIGKILL keeps the blocks written before it; the block being written at that
instant may be cut. The thread takes no signal (the loop's thread acts on them) and a
file-size limit is a write error. A failed write (a full disk, a file-size limit) is cut back
to the last whole block and reaches the run once, as a `WriteError`. pyarrow is imported when
a sink is made.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import queue
import signal
import threading
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from selfmotion.cosim.run.lifetime import uninterrupted

if TYPE_CHECKING:
    import pyarrow as pa

WRITER_BLOCKS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGXFSZ}
"""Signals the writer thread never takes: the loop's thread acts on the first three; a
file-size limit exceeded (SIGXFSZ, which would end the process) is then a write error."""
_open: set[CsvSink] = set()
"""The sinks whose writer thread runs."""


class WriteError(RuntimeError):
    """results.csv could not be written; the rows before the failed block are on disk."""


@atexit.register
def reap() -> None:
    """Closes the sinks still open (a process that ends without closing its sink): each
    writer finishes the block it has, then its thread ends. An error is not raised: it was
    the run's to report."""
    for sink in list(_open):
        with contextlib.suppress(WriteError):
            sink.close()


class CsvSink:
    """results.csv of one run: the writer thread starts now (before the loop), the file
    with its header at the first block, then blocks of rows as they come. A sink closed
    with no block writes no file."""

    def __init__(self, path: Path, header: list[str]) -> None:
        import pyarrow as pa
        import pyarrow.csv  # noqa: F401 - now, not in the loop

        self.path = path
        self.header = header
        self.rows = 0
        """Rows on disk or being written (not counting a failed block and what follows)."""
        self._schema = pa.schema([(name, pa.float64()) for name in header])
        self._columns = np.empty((len(header), 0))
        self._batch: pa.RecordBatch | None = None
        self._blocks: queue.Queue[int | None] = queue.Queue(maxsize=1)
        """For the writer: the rows of the block in `_columns`, or None: the end."""
        self._file: pa.NativeFile | None = None
        self._writer: pa.csv.CSVWriter | None = None
        self._ending = False
        self._process = os.getpid()
        """The process whose thread writes (a forked child's copy of the sink does not)."""
        self._written = 0
        """Rows on disk, by the writer."""
        self._end = 0
        """Bytes of the file up to its last whole block."""
        self._error: str | None = None
        self._reported = False
        self._thread: threading.Thread | None = threading.Thread(
            target=self._writes, name=f"writer of {path}", daemon=True)
        self._thread.start()
        _open.add(self)

    def _fail(self) -> NoReturn:
        self._reported = True
        raise WriteError(f"writing {self.path} failed: {self._error}; its {self._written} "
                         f"rows before are on disk")

    def _start(self, rows: int) -> None:
        """The file with its header, and its CSV writer: a block of up to `rows` rows (the
        first block's) is formatted in one piece and written in one call."""
        import pyarrow as pa
        import pyarrow.csv

        try:
            self._file = pa.OSFile(str(self.path), "wb")
            self._file.write((",".join(self.header) + "\n").encode())
        except OSError as e:
            if self._file is not None:
                self._file.close()
                self._file = None
            self._error = os.strerror(e.errno) if e.errno else str(e)
            self._fail()
        self._end = self._file.tell()
        self._writer = pyarrow.csv.CSVWriter(self._file, self._schema, write_options=(
            pyarrow.csv.WriteOptions(include_header=False, batch_size=rows)))

    def _columns_for(self, rows: int) -> None:
        """A column buffer of `rows` rows and the record batch over it (no copy)."""
        import pyarrow as pa

        self._columns = np.empty((len(self.header), rows))
        data, size = pa.py_buffer(self._columns), 8 * rows
        self._batch = pa.RecordBatch.from_arrays(
            [pa.Array.from_buffers(pa.float64(), rows, [None, data.slice(i * size, size)])
             for i in range(len(self.header))], schema=self._schema)

    def _writes(self) -> None:
        """The writer thread: every block handed over, until the end."""
        signal.pthread_sigmask(signal.SIG_BLOCK, WRITER_BLOCKS)
        while (rows := self._blocks.get()) is not None:
            try:
                if self._error is None:
                    self._append(rows)
            finally:
                self._blocks.task_done()
        self._blocks.task_done()

    def _append(self, rows: int) -> None:
        """Appends the block of `rows` rows, or (on an error, which is kept) none of it."""
        file, writer, batch = self._file, self._writer, self._batch
        assert file is not None and writer is not None and batch is not None  # a block came
        if rows < self._columns.shape[1]:
            batch = batch.slice(0, rows)
        try:
            writer.write_batch(batch)  # formatted and written without the GIL
        except Exception as e:  # noqa: BLE001 - raised in the loop's thread, at its next call
            self._error = (os.strerror(e.errno) if isinstance(e, OSError) and e.errno
                           else str(e))
            with contextlib.suppress(OSError):
                os.ftruncate(file.fileno(), self._end)
            return
        self._end = file.tell()
        self._written += rows

    def write(self, block: np.ndarray) -> None:
        if self._reported or not len(block):
            return
        with uninterrupted():  # a block half handed over would stop the writer
            if self._file is None:
                self._start(len(block))
            self._blocks.join()  # the block before is on disk
            if self._error is not None:
                self._fail()
            rows = len(block)
            if rows > self._columns.shape[1]:
                self._columns_for(rows)
            np.copyto(self._columns[:, :rows], block.T)
            self._blocks.put(rows)
            self.rows += rows

    def close(self) -> None:
        """Returns once every row is on disk and the writer thread has ended (raises
        WriteError if a write failed and that was not raised before)."""
        if self._thread is not None and self._process == os.getpid():
            with uninterrupted():  # the last block is on its way: Ctrl-C waits for it
                if not self._ending:
                    self._blocks.put(None)
                    self._ending = True
                self._thread.join()
            self._thread = None
            _open.discard(self)
            if self._file is not None:
                self._file.close()
        if self._error is not None and not self._reported:
            self._fail()
