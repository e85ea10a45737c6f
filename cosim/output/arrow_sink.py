"""results.arrow as the run goes: an Arrow IPC file (Feather v2), one record batch per block.

Each block of rows becomes one record batch of float64 columns named by the header, written
in the loop's own thread: the block is copied, transposed, into a column buffer that a
record batch built once already points to, and the IPC writer appends its bytes to the
file. No value is formatted or encoded. pandas (`read_feather`), polars (`read_ipc`) and
pyarrow (`ipc.open_file`, memory-mapped) read the file, with exact values. pyarrow is
imported only when a sink is made or a file is read.

The footer, the index of the batches that those readers need, is written by `close()`,
which the master reaches however the run ends while its process lives. A killed run's
results.arrow has every block written before it was killed but no footer: `read_arrow`
reads those blocks; pandas and polars refuse the file. A failed write (a full disk, a
file-size limit) is cut back to the last whole block and reaches the run once, as a
`WriteError`; the footer then goes after the whole blocks, if the disk has room for it.
results.csv stays the contract (docs/config.md).
"""

from __future__ import annotations

import contextlib
import os
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from selfmotion.cosim.output.csv_sink import WriteError

if TYPE_CHECKING:
    import pyarrow as pa

MAGIC = b"ARROW1"
"""The first bytes of an Arrow IPC file; its stream of messages starts at byte 8."""
CHECKSUM = b"selfmotion.crc32"
"""The key of a record batch's custom metadata that holds `checksum` of its columns."""


def checksum(columns: Iterable[np.ndarray]) -> int:
    """CRC-32 of the columns' float64 values, column after column."""
    crc = 0
    for column in columns:
        crc = zlib.crc32(np.ascontiguousarray(column, dtype=np.float64).data, crc)
    return crc


class ArrowSink:
    """results.arrow of one run: the file at the first block, then a record batch per
    block, the footer at `close()`. A sink closed with no block written writes no file."""

    def __init__(self, path: Path, header: list[str]) -> None:
        import pyarrow as pa

        self.path = path
        self.header = header
        self.rows = 0
        """Rows in whole blocks on disk."""
        self._schema = pa.schema([(name, pa.float64()) for name in header])
        self._columns = np.empty((len(header), 0))
        # pyarrow's objects (pa.RecordBatch, pa.NativeFile, pa.ipc.RecordBatchFileWriter),
        # made on demand; pyarrow has no type annotations.
        self._batch: Any = None
        self._file: Any = None
        self._writer: Any = None
        self._end = 0
        """Bytes of the file up to the end of its last whole block."""
        self._error: str | None = None
        self._closed = False

    def _columns_for(self, rows: int) -> None:
        """A column buffer of `rows` rows and the record batch over it (no copy)."""
        import pyarrow as pa

        self._columns = np.empty((len(self.header), rows))
        data, size = pa.py_buffer(self._columns), 8 * rows
        self._batch = pa.RecordBatch.from_arrays(
            [pa.Array.from_buffers(pa.float64(), rows, [None, data.slice(i * size, size)])
             for i in range(len(self.header))], schema=self._schema)

    def _fail(self, error: OSError, what: str) -> NoReturn:
        """Raises the error, once, naming the file and the rows on disk."""
        self._error = os.strerror(error.errno) if error.errno else str(error)
        raise WriteError(f"writing {self.path} failed: {self._error}; its {self.rows} rows "
                         f"{what}") from None

    def _cut(self) -> None:
        """Cuts off what a failed write left after the last whole block, where the footer
        goes."""
        if self._file is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._file.fileno(), self._end)
                os.lseek(self._file.fileno(), self._end, os.SEEK_SET)

    def write(self, block: np.ndarray) -> None:
        if self._error is not None or not len(block):
            return
        import pyarrow as pa

        rows = len(block)
        if rows > self._columns.shape[1]:
            self._columns_for(rows)
        np.copyto(self._columns[:, :rows], block.T)
        batch = self._batch if rows == self._columns.shape[1] else self._batch.slice(0, rows)
        try:
            if self._writer is None:
                self._file = pa.OSFile(str(self.path), "wb")
                self._writer = pa.ipc.new_file(self._file, self._schema)
            # One C call: a Ctrl-C acts after it.
            self._writer.write_batch(batch, custom_metadata={CHECKSUM: str(
                checksum(self._columns[:, :rows]))})
            self._end = self._file.tell()
        except OSError as e:
            self._cut()
            self._fail(e, "before are on disk")
        self.rows += rows

    def close(self) -> None:
        """Writes the footer (raises WriteError if it cannot be written and no write failed
        before). A file with no whole block is removed."""
        if self._closed:
            return
        self._closed = True
        if self._file is None:
            return
        # By the writer's count: a Ctrl-C may have come between a batch and `rows`.
        written = self._writer is not None and self._writer.stats.num_record_batches > 0
        try:
            if written:
                self._writer.close()  # the footer
        except OSError as e:
            self._cut()
            if self._error is None:
                self._fail(e, "are on disk, without the footer that pandas and polars need")
        finally:
            self._file.close()
            if not written:
                self.path.unlink(missing_ok=True)


def read_arrow(path: Path) -> dict[str, np.ndarray]:
    """The columns of a results.arrow, as `results.read_results` (empty if it has no rows);
    a file without its footer (a killed run) up to its last whole block."""
    import pyarrow as pa

    with pa.memory_map(str(path)) as source:
        try:
            reader = pa.ipc.open_file(source)
        except pa.ArrowInvalid:
            names, batches = _whole_blocks(source.read_buffer(), path)
        else:
            names = reader.schema.names
            try:
                batches = [reader.get_batch_with_custom_metadata(i)
                           for i in range(reader.num_record_batches)]
            except (pa.ArrowInvalid, OSError) as e:  # its footer whole, a batch not
                raise ValueError(f"{path}: damaged: {e}") from None
        columns = [[b.column(i).to_numpy(zero_copy_only=False) for i in range(len(names))]
                   for b, _ in batches]
        for k, ((_, metadata), values) in enumerate(zip(batches, columns, strict=True)):
            kept = (metadata or {}).get(CHECKSUM)
            if kept is not None and kept != str(checksum(values)).encode():
                raise ValueError(f"{path}: damaged: record batch {k} (rows from "
                                 f"{sum(len(v[0]) for v in columns[:k])}) is not what was "
                                 "written (its checksum differs)")
        if not sum(batch.num_rows for batch, _ in batches):
            return {}
        return {name: np.concatenate([values[i] for values in columns])
                for i, name in enumerate(names)}


def _whole_blocks(data: pa.Buffer, path: Path
                  ) -> tuple[list[str], list[tuple[pa.RecordBatch, Any]]]:
    """(column names, (record batch, its custom metadata) each) of an IPC file without its
    footer: its stream of messages, up to the first torn one."""
    import pyarrow as pa

    head = data.slice(0, min(len(MAGIC), data.size)).to_pybytes()
    if head != MAGIC[:len(head)]:
        raise ValueError(f"{path}: not an Arrow IPC file")
    try:
        reader = pa.ipc.open_stream(data.slice(min(8, data.size)))
    except (pa.ArrowInvalid, OSError):  # cut before the end of the schema: no whole block
        return [], []
    batches = []
    with contextlib.suppress(StopIteration, pa.ArrowInvalid, OSError):  # the end, a torn one
        while True:
            batches.append(reader.read_next_batch_with_custom_metadata())
    return reader.schema.names, batches
