"""results.csv through the writer thread: every row on disk with its exact value, the file
one block behind at most, nothing torn by a failed write, a real Ctrl-C (and SIGTERM)
keeping every row handed over, a killed run keeping what was written, nothing left after."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from selfmotion.cosim.output.csv_sink import CsvSink, WriteError, reap
from selfmotion.cosim.output.results import read_results

HEADER = ["time", "a", "b"]


def blocks() -> list[np.ndarray]:
    """As the recorder hands them (the last one shorter), with the values that text would
    change: NaN, ±inf, -0.0, subnormals, the largest float."""
    rng = np.random.default_rng(3)
    out = [rng.normal(scale=10.0, size=(n, 3)) for n in (256, 256, 17)]
    out[1][:3] = [[np.nan, np.inf, -np.inf], [-0.0, 5e-324, 2.2250738585072014e-308],
                  [np.finfo(float).max, 0.1 + 0.2, -1e-7]]
    return out


def bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def writer_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("writer of ")]


def test_every_row_on_disk_with_its_exact_value(tmp_path: Path) -> None:
    """Through one reused block array, as the recorder does; the values read back bit for
    bit (the shortest decimal of each); once closed, no thread."""
    path = tmp_path / "results.csv"
    sink = CsvSink(path, HEADER)
    block = np.empty((256, 3))
    for b in blocks():
        block[:len(b)] = b
        sink.write(block[:len(b)])
    assert writer_threads()
    sink.close()
    sink.close()  # again: nothing
    assert not writer_threads()
    expected = np.vstack(blocks())
    assert sink.rows == len(expected)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(HEADER) and len(lines) == 1 + len(expected)
    assert lines[257] == "nan,inf,-inf" and lines[258] == "-0,5e-324,2.2250738585072014e-308"
    data = read_results(path)
    for i, name in enumerate(HEADER):
        assert np.array_equal(bits(data[name]), bits(expected[:, i]))


def test_the_file_is_one_block_behind_at_most(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    sink = CsvSink(path, HEADER)
    handed = 0
    for b in blocks():
        sink.write(b)
        assert len(path.read_text().splitlines()) - 1 >= handed  # all but this block
        handed += len(b)
    sink.close()
    assert len(path.read_text().splitlines()) - 1 == handed


def test_a_failed_write_tears_no_row(tmp_path: Path) -> None:
    """A file-size limit stands in for a full disk: the write fails part-way through a
    block; the file keeps whole blocks only and the error comes once, naming the file and
    its rows. SIGXFSZ, which would end the process, is not ignored here: the writer's
    thread does not take it."""
    script = textwrap.dedent("""
        import resource, sys
        import numpy as np
        from pathlib import Path
        from selfmotion.cosim.output.csv_sink import CsvSink, WriteError
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
        sink = CsvSink(Path(sys.argv[1]), ["time", "a", "b"])
        errors = []
        for k in range(40):
            try:
                sink.write(np.random.default_rng(k).normal(size=(64, 3)))
            except WriteError as e:
                errors.append(str(e))
        try:
            sink.close()
        except WriteError as e:
            errors.append(str(e))
        print(len(errors)); print(errors[0])
    """)
    path = tmp_path / "results.csv"
    done = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    count, message = done.stdout.splitlines()
    assert count == "1"
    text = path.read_text()
    rows = [line.split(",") for line in text.splitlines()[1:]]
    assert message == (f"writing {path} failed: File too large; its {len(rows)} rows "
                       f"before are on disk")
    assert text.endswith("\n") and 0 < len(text) <= 20000
    assert rows and len(rows) % 64 == 0 and all(len(r) == 3 for r in rows)
    expected = np.vstack([np.random.default_rng(k).normal(size=(64, 3))
                          for k in range(len(rows) // 64)])
    assert np.array_equal(bits(np.array(rows, dtype=float)), bits(expected))


WRITING = textwrap.dedent("""
    import atexit, sys
    import numpy as np
    from pathlib import Path
    atexit.register(lambda: print("handed", sink.rows, flush=True))  # after the sink's reap
    from selfmotion.cosim.output.csv_sink import CsvSink
    from selfmotion.cosim.run.lifetime import stop_on_signals
    stop_on_signals()  # SIGTERM raises, as in a run
    sink = CsvSink(Path(sys.argv[1]), [f"c{i}" for i in range(8)])
    rows = np.arange(2048.0)[:, None] + np.zeros(8)
    k = 0
    try:
        while True:
            sink.write(rows + 2048 * k)  # block k holds 2048k ... 2048k + 2047
            k += 1
            if k == 4:
                print("writing", flush=True)
    except KeyboardInterrupt as e:
        if sys.argv[2] == "closed":  # as the master does
            sink.close()
            print("stopped:", repr(e), flush=True)
        else:
            raise
""")
"""Writes blocks through a sink until a signal stops it; then closes the sink (`closed`) or
lets the KeyboardInterrupt end the process (`uncaught`); prints the rows handed over."""


def whole_rows(path: Path, columns: int) -> np.ndarray:
    text = path.read_text()
    assert text.endswith("\n")
    lines = text.splitlines()
    assert lines[0] == ",".join(f"c{i}" for i in range(columns))
    rows = np.array([line.split(",") for line in lines[1:]], dtype=float)
    assert rows.shape[1] == columns
    return rows


@pytest.mark.parametrize(("sig", "how"), [(signal.SIGINT, "closed"),
                                          (signal.SIGINT, "uncaught"),
                                          (signal.SIGTERM, "closed")])
def test_a_real_ctrl_c_keeps_every_row_handed_over(tmp_path: Path, sig: int,
                                                   how: str) -> None:
    """Ctrl-C as the terminal sends it (SIGINT to the process group) or SIGTERM, while
    blocks are being written: every row handed to the sink is on disk, whole, in order;
    the thread is gone with the process."""
    path = tmp_path / "results.csv"
    process = subprocess.Popen([sys.executable, "-c", WRITING, str(path), how],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        assert process.stdout.readline() == "writing\n", process.stderr.read()
        os.killpg(process.pid, sig)
        out, err = process.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    if how == "closed":
        assert process.returncode == 0, err
        assert "stopped: KeyboardInterrupt" in out or "stopped: Interrupted" in out
    else:
        assert process.returncode == -signal.SIGINT, err  # Python ends with the signal
        assert "KeyboardInterrupt" in err
    handed = int(out.split("handed ")[1])
    rows = whole_rows(path, 8)
    assert handed >= 4 * 2048 and handed % 2048 == 0
    assert len(rows) == handed
    assert np.array_equal(rows, np.arange(float(handed))[:, None] + np.zeros(8))


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                found.append(int(stat.parent.name))
    return found


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc")
def test_a_killed_run_keeps_what_was_written(tmp_path: Path) -> None:
    """SIGKILL: the blocks written before are on disk, whole; the writer was a thread of
    the killed process, no process of its own to outlive it."""
    script = textwrap.dedent("""
        import sys, time
        import numpy as np
        from pathlib import Path
        from selfmotion.cosim.output.csv_sink import CsvSink
        sink = CsvSink(Path(sys.argv[1]), ["time", "a", "b"])
        for k in range(3):
            sink.write(np.full((512, 3), float(k)))
        sink._blocks.join()  # the last block on disk too
        print("written", flush=True)
        time.sleep(60)
    """)
    path = tmp_path / "r.csv"
    process = subprocess.Popen([sys.executable, "-c", script, str(path)],
                               stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert process.stdout.readline() == "written\n"
        assert _children(process.pid) == []
        os.kill(process.pid, signal.SIGKILL)
        assert process.wait(timeout=30) == -signal.SIGKILL
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    assert np.array_equal(read_results(path)["time"], np.repeat([0.0, 1.0, 2.0], 512))


def test_a_sink_left_open_is_closed_at_exit(tmp_path: Path) -> None:
    """`reap` (registered at exit) finishes the blocks of the sinks still open."""
    sink = CsvSink(tmp_path / "r.csv", HEADER)
    for b in blocks():
        sink.write(b)
    reap()
    assert not writer_threads()
    assert len(read_results(tmp_path / "r.csv")["time"]) == sum(map(len, blocks()))
    sink.close()  # nothing left to do


def test_a_header_that_cannot_be_written(tmp_path: Path) -> None:
    sink = CsvSink(tmp_path / "missing" / "results.csv", HEADER)
    with pytest.raises(WriteError, match="missing/results.csv failed: No such file or "
                                         "directory; its 0 rows before are on disk"):
        sink.write(blocks()[0])
    sink.write(blocks()[1])  # nothing: the error was raised
    sink.close()  # once: the error was raised already
    assert not writer_threads()


def test_a_sink_closed_before_any_row_writes_no_file(tmp_path: Path) -> None:
    sink = CsvSink(tmp_path / "results.csv", HEADER)  # e.g. the check refused the run
    sink.close()
    assert not (tmp_path / "results.csv").exists()
    assert not writer_threads()
