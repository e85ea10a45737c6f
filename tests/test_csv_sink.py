"""results.csv through the writer process: every row on disk, one process per file and
reaped, nothing torn by a failed write, no writer left when the run's process is killed."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from selfmotion.cosim.output.csv_sink import CsvSink, WriteError, reap
from selfmotion.cosim.output.results import read_results

HEADER = ["time", "a", "b"]


def blocks() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [rng.normal(size=(n, 3)) for n in (256, 17)]


def check(path: Path) -> None:
    data = read_results(path)
    expected = np.vstack(blocks())
    for i, name in enumerate(HEADER):
        np.testing.assert_allclose(data[name], expected[:, i], rtol=1e-11)


def test_writer_process_per_file_is_reaped(tmp_path: Path) -> None:
    for run in ("one.csv", "two.csv"):
        sink = CsvSink(tmp_path / run, HEADER)
        for block in blocks():
            sink.write(block)
        sink.close()  # returns when the rows are on disk; the child is exiting
        check(tmp_path / run)
        reap()
        assert sink._process.returncode == 0


def test_a_failed_write_tears_no_row(tmp_path: Path) -> None:
    """A file-size limit stands in for a full disk: the write fails part-way through a
    block; the file keeps whole rows only and the error comes once, naming the file."""
    script = textwrap.dedent("""
        import resource, signal, sys
        import numpy as np
        from pathlib import Path
        from selfmotion.cosim.output.csv_sink import CsvSink, WriteError
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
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
    assert str(path) in message and "File too large" in message
    text = path.read_text()
    assert text.endswith("\n") and 0 < len(text) <= 20000
    rows = [line.split(",") for line in text.splitlines()[1:]]
    assert rows and all(len(r) == 3 for r in rows)
    assert all(np.isfinite(float(v)) for r in rows for v in r)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc")
@pytest.mark.parametrize("held", [False, True])
def test_no_writer_outlives_a_killed_run(tmp_path: Path, held: bool) -> None:
    """Killed with SIGKILL, the run's process leaves no writer behind, and the rows it sent
    are on disk; also when another process (`held`: a fork of the run's) holds the pipe."""
    script = textwrap.dedent(f"""
        import os, sys, time
        import numpy as np
        from pathlib import Path
        from selfmotion.cosim.output.csv_sink import CsvSink
        sink = CsvSink(Path(sys.argv[1]), ["time", "a", "b"])
        sink.write(np.zeros((4, 3)))
        print(sink._process.pid, flush=True)
        if {held} and os.fork() == 0:
            time.sleep(20)
            os._exit(0)
        time.sleep(60)
    """)
    process = subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "r.csv")],
                               stdout=subprocess.PIPE, text=True, start_new_session=True)
    child = int(process.stdout.readline())
    try:
        assert _alive(child)
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        deadline = time.monotonic() + 10
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child)
        assert len((tmp_path / "r.csv").read_text().splitlines()) == 5  # header, 4 rows
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            os.kill(child, signal.SIGKILL)


def test_ctrl_c_at_the_terminal_does_not_reach_the_writer(tmp_path: Path) -> None:
    sink = CsvSink(tmp_path / "r.csv", HEADER)
    assert os.getpgid(sink._process.pid) != os.getpgid(0)
    sink.write(blocks()[0])
    sink.close()


def test_a_header_that_cannot_be_written(tmp_path: Path) -> None:
    sink = CsvSink(tmp_path / "missing" / "results.csv", HEADER)
    with pytest.raises(WriteError, match="missing/results.csv failed: No such file or "
                                         "directory; its 0 rows before are on disk"):
        sink.write(blocks()[0])
    sink.close()  # once: the error was raised already


def test_a_sink_closed_before_any_row_writes_no_file(tmp_path: Path) -> None:
    sink = CsvSink(tmp_path / "results.csv", HEADER)  # e.g. the check refused the run
    sink.close()
    assert not (tmp_path / "results.csv").exists()
