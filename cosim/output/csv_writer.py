"""The child process of `cosim.csv_sink`: formats blocks of rows and appends them to a CSV.

Standalone (standard library only) so that it starts in milliseconds, as
``python -I -S csv_writer.py IN_FD OUT_FD PARENT_PID NCOLS PATH``. It reads messages from
IN_FD: an 8-byte little-endian length, then that many bytes of float64 rows; length 0 asks
it to finish, which it acknowledges with an empty line on OUT_FD. PATH is opened (to
append) at the first block, after the parent wrote the header. A write error is sent once,
as a line "ROWS<tab>ERROR" (the rows on disk before it); the blocks after it are dropped.
It ends, after writing what it was sent, at EOF on IN_FD or when PARENT_PID is no longer its
parent.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import struct
import sys

LENGTH = struct.Struct("<Q")
PARENT_POLL_S = 1.0
"""s: how often an idle writer checks that the run's process is still its parent."""


def read_exactly(fd: int, n: int, parent: int) -> bytes | None:
    """n bytes from fd, or None at EOF or when the parent has gone."""
    chunks = []
    while n:
        if not select.select([fd], [], [], PARENT_POLL_S)[0]:
            if os.getppid() != parent:
                return None
            continue
        chunk = os.read(fd, min(n, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def format_rows(data: bytes, ncols: int) -> bytes:
    """float64 rows as CSV lines, each value as %.12g."""
    values = memoryview(data).cast("d")
    line = ",".join(["%.12g"] * ncols) + "\n"
    return "".join(line % tuple(values[i:i + ncols])
                   for i in range(0, len(values), ncols)).encode()


def append(fd: int, data: bytes) -> None:
    """Appends all of `data`, or (on an error, which is raised) none of it."""
    end = os.lseek(fd, 0, os.SEEK_END)
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(fd, view):]
    except OSError:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, end)
        raise


def main(argv: list[str]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file-size limit: EFBIG, reported
    source, reply, parent, ncols = (int(a) for a in argv[1:5])
    fd = None
    failed = False
    rows = 0
    while True:
        head = read_exactly(source, LENGTH.size, parent)
        if head is None:
            break
        (length,) = LENGTH.unpack(head)
        if length == 0:
            os.write(reply, b"\n")
            break
        data = read_exactly(source, length, parent)
        if data is None:
            break
        if failed:
            continue
        try:
            if fd is None:
                fd = os.open(argv[5], os.O_WRONLY | os.O_APPEND)
            append(fd, format_rows(data, ncols))
            rows += len(data) // (8 * ncols)
        except OSError as e:
            failed = True
            why = (e.strerror or str(e)).replace("\n", " ")
            os.write(reply, f"{rows}\t{why}\n".encode())
    if fd is not None:
        os.close(fd)


if __name__ == "__main__":
    main(sys.argv)
