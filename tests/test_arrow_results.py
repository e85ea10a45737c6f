"""results.arrow (output.results): the blocks as written, read by pyarrow, pandas and polars;
both files from one run alike; the key validated; a failed write or a killed run leaving
whole blocks; read_results reading either file or a run folder."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from selfmotion.cosim.cli import main
from selfmotion.cosim.config import ConfigError, config_data, load_config, parse_config
from selfmotion.cosim.output.arrow_sink import ArrowSink, read_arrow
from selfmotion.cosim.output.csv_sink import CsvSink, WriteError
from selfmotion.cosim.output.results import (
    TeeSink,
    columns,
    read_results,
    results_file,
    results_sink,
)
from selfmotion.cosim.output.run_folder import RunFolder
from selfmotion.robot import PUMA560

ROOT = Path(__file__).parent.parent
FIG2 = ROOT / "examples" / "paper_fig2_pinv.toml"
HEADER = columns(PUMA560, ["obstacle", "virtual"])
CSV_RTOL = 0.0
"""results.csv holds each value as the shortest decimal of its float64: exact
(cosim/output/csv_sink.py)."""


def blocks() -> list[np.ndarray]:
    """Blocks as the recorder hands them (256 rows, the last one shorter), with the values
    that text would change: NaN, ±inf, -0.0, a subnormal."""
    rng = np.random.default_rng(7)
    out = [rng.normal(scale=10.0, size=(n, len(HEADER))) for n in (256, 256, 17)]
    out[1][3, :5] = [np.nan, np.inf, -np.inf, -0.0, 5e-324]
    return out


def bits(values: np.ndarray) -> np.ndarray:
    """The float64s' bit patterns: equal only if the values are exactly the same."""
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def write(sink: ArrowSink | CsvSink | TeeSink, rows: list[np.ndarray]) -> None:
    """Through one reused block array, as the recorder does."""
    block = np.empty((256, len(HEADER)))
    for b in rows:
        block[:len(b)] = b
        sink.write(block[:len(b)])
    sink.close()


def test_arrow_sink_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "results.arrow"
    sink = ArrowSink(path, HEADER)
    write(sink, blocks())
    sink.close()  # again: nothing
    expected = np.vstack(blocks())
    assert sink.rows == len(expected)
    with pa.memory_map(str(path)) as source:
        reader = pa.ipc.open_file(source)
        assert reader.schema.names == HEADER
        assert all(t == pa.float64() for t in reader.schema.types)
        assert reader.num_record_batches == 3
        table = reader.read_all()
    for i, name in enumerate(HEADER):
        assert np.array_equal(bits(table.column(name).to_numpy()), bits(expected[:, i]))
    frame = pd.read_feather(path)
    assert list(frame.columns) == HEADER
    assert np.array_equal(bits(frame.to_numpy()), bits(expected))
    polars = pytest.importorskip("polars")
    frame = polars.read_ipc(path)
    assert frame.columns == HEADER
    assert np.array_equal(bits(frame.to_numpy()), bits(expected))
    data = read_results(path)
    assert list(data) == HEADER
    assert all(np.array_equal(bits(data[n]), bits(expected[:, i]))
               for i, n in enumerate(HEADER))


def test_a_sink_closed_with_no_block_writes_no_file(tmp_path: Path) -> None:
    sink = ArrowSink(tmp_path / "results.arrow", HEADER)
    sink.close()
    assert not (tmp_path / "results.arrow").exists()


def test_a_missing_folder_is_a_write_error(tmp_path: Path) -> None:
    sink = ArrowSink(tmp_path / "missing" / "results.arrow", HEADER)
    with pytest.raises(WriteError, match="missing/results.arrow failed: No such file or "
                                         "directory; its 0 rows before are on disk"):
        sink.write(blocks()[0])
    sink.write(blocks()[1])  # once only
    sink.close()


def _ends(tmp_path: Path, header: list[str], rows: list[np.ndarray]) -> tuple[list[int], int]:
    """The file's size after each block and its footer's size, written without a limit."""
    sink = ArrowSink(tmp_path / "reference.arrow", header)
    ends = []
    for b in rows:
        sink.write(b)
        ends.append(sink._end)
    sink.close()
    return ends, (tmp_path / "reference.arrow").stat().st_size - ends[-1]


@pytest.mark.parametrize("footer", [True, False])
def test_a_failed_write_keeps_whole_blocks(tmp_path: Path, footer: bool) -> None:
    """A file-size limit stands in for a full disk: the third block fails part-way; the
    error comes once, naming the file; the file keeps the two whole blocks, with its footer
    where the limit leaves room for it (`footer`), else readable by read_results only."""
    rows = [np.full((256, len(HEADER)), float(k)) for k in range(6)]
    ends, footer_bytes = _ends(tmp_path, HEADER, rows)
    limit = ends[1] + (footer_bytes + 64 if footer else 16)
    assert limit < ends[2]
    script = textwrap.dedent("""
        import resource, signal, sys
        import numpy as np
        from pathlib import Path
        from selfmotion.cosim.output.arrow_sink import ArrowSink
        from selfmotion.cosim.output.csv_sink import WriteError
        header, limit = sys.argv[2].split(","), int(sys.argv[3])
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        sink = ArrowSink(Path(sys.argv[1]), header)
        errors = []
        for k in range(6):
            try:
                sink.write(np.full((256, len(header)), float(k)))
            except WriteError as e:
                errors.append(str(e))
        try:
            sink.close()
        except WriteError as e:
            errors.append(str(e))
        print(len(errors)); print(errors[0])
    """)
    path = tmp_path / "results.arrow"
    done = subprocess.run([sys.executable, "-c", script, str(path), ",".join(HEADER),
                           str(limit)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    count, message = done.stdout.splitlines()
    assert count == "1"
    assert message == f"writing {path} failed: File too large; its 512 rows before are on disk"
    data = read_results(path)
    assert np.array_equal(data["time"], np.repeat([0.0, 1.0], 256))
    if footer:
        assert len(pd.read_feather(path)) == 512
    else:
        assert path.stat().st_size == ends[1]
        with pytest.raises(pa.ArrowInvalid):
            pd.read_feather(path)


def test_a_killed_run_leaves_its_whole_blocks(tmp_path: Path) -> None:
    """SIGKILL after three blocks: no footer, the blocks there for read_results (and a block
    torn by the kill is left out)."""
    path = tmp_path / "results.arrow"
    script = textwrap.dedent("""
        import os, signal, sys
        import numpy as np
        from pathlib import Path
        from selfmotion.cosim.output.arrow_sink import ArrowSink
        header = sys.argv[2].split(",")
        sink = ArrowSink(Path(sys.argv[1]), header)
        for k in range(3):
            sink.write(np.full((256, len(header)), float(k)))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", script, str(path), ",".join(HEADER)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == -9, done.stderr
    with pytest.raises(pa.ArrowInvalid):
        pa.ipc.open_file(str(path))
    assert np.array_equal(read_results(path)["time"], np.repeat([0.0, 1.0, 2.0], 256))
    whole = path.read_bytes()
    path.write_bytes(whole[:-100])  # the kill tore the last block
    assert np.array_equal(read_arrow(path)["time"], np.repeat([0.0, 1.0], 256))
    path.write_bytes(whole[:5])  # or came before the first one was whole
    assert read_arrow(path) == {}
    path.write_bytes(b"time,q[1]\n")
    with pytest.raises(ValueError, match="not an Arrow IPC file"):
        read_arrow(path)


def test_both_formats_hold_the_same_rows(tmp_path: Path) -> None:
    sink = results_sink(tmp_path, HEADER, ("csv", "arrow"))
    assert isinstance(sink, TeeSink)
    write(sink, blocks())
    expected = np.vstack(blocks())
    from_csv, from_arrow = (read_results(tmp_path / name)
                            for name in ("results.csv", "results.arrow"))
    assert list(from_csv) == list(from_arrow) == HEADER
    for i, name in enumerate(HEADER):
        assert np.array_equal(bits(from_arrow[name]), bits(expected[:, i]))
        np.testing.assert_allclose(from_csv[name], from_arrow[name], rtol=CSV_RTOL, atol=0)
    assert results_file(tmp_path) == tmp_path / "results.arrow"  # exact: preferred


def test_one_format_one_sink(tmp_path: Path) -> None:
    arrow = results_sink(tmp_path, HEADER, ("arrow",))
    csv = results_sink(tmp_path, HEADER, ("csv",))
    assert isinstance(arrow, ArrowSink) and arrow.path == tmp_path / "results.arrow"
    assert isinstance(csv, CsvSink) and csv.path == tmp_path / "results.csv"
    arrow.close()
    csv.close()
    assert results_file(tmp_path) is None
    with pytest.raises(FileNotFoundError, match="no results.arrow or results.csv"):
        read_results(tmp_path)


class Failing:
    """A sink whose every call fails."""

    def __init__(self) -> None:
        self.closed = False

    def write(self, block: np.ndarray) -> None:
        raise WriteError("writing failing.csv failed: No space left on device")

    def close(self) -> None:
        self.closed = True
        raise WriteError("closing failing.csv failed")


def test_the_tee_writes_and_closes_each_sink_when_another_fails(tmp_path: Path) -> None:
    failing, arrow = Failing(), ArrowSink(tmp_path / "results.arrow", HEADER)
    tee = TeeSink([failing, arrow])
    with pytest.raises(WriteError, match="failing.csv failed: No space"):
        tee.write(blocks()[0])
    with pytest.raises(WriteError, match="closing failing.csv"):
        tee.close()
    assert failing.closed
    assert len(pd.read_feather(tmp_path / "results.arrow")) == 256  # its footer written


def test_read_results_reads_arrow_as_it_reads_csv(tmp_path: Path) -> None:
    """A run folder with only results.arrow reads as one with results.csv of the same
    rows."""
    for name, fmt in (("a", "arrow"), ("c", "csv")):
        (tmp_path / name).mkdir()
        write(results_sink(tmp_path / name, HEADER, (fmt,)), blocks())
    assert results_file(tmp_path / "a") == tmp_path / "a" / "results.arrow"
    assert results_file(tmp_path / "c") == tmp_path / "c" / "results.csv"
    arrow, csv = read_results(tmp_path / "a"), read_results(tmp_path / "c")
    assert list(arrow) == list(csv) == HEADER
    for name in HEADER:
        assert arrow[name].dtype == csv[name].dtype == np.float64
        assert arrow[name].shape == csv[name].shape
        np.testing.assert_allclose(arrow[name], csv[name], rtol=CSV_RTOL, atol=0)


def test_an_earlier_runs_arrow_file_is_cleared(tmp_path: Path) -> None:
    (tmp_path / "results.arrow").write_bytes(b"an earlier run's")
    with RunFolder(tmp_path, "output folder"):
        assert not (tmp_path / "results.arrow").exists()


@pytest.mark.parametrize(("value", "message"), [
    ('["parquet"]', 'output.results[0]: must be one of "csv", "arrow", got \'parquet\''),
    ('["csv", "feather"]', "output.results[1]: must be one of"),
    ("arrow", "output.results: expected array of strings, got 'arrow'"),
    ('"csv"', "output.results: expected array of strings, got 'csv'"),
    ("[]", 'output.results: must not be empty: one or more of "csv", "arrow"'),
    ('["arrow", "arrow"]', "output.results[1]: 'arrow' is also results[0]; each format once"),
    ("[1]", "output.results[0]: expected a string, got 1"),
])
def test_bad_formats_name_the_key(value: str, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        load_config(FIG2, [f"output.results={value}"])
    assert message in str(e.value)


def test_formats_from_a_file_and_back(tmp_path: Path) -> None:
    assert load_config(FIG2).output.results == ("csv",)
    config = tmp_path / "run.toml"
    config.write_text('[output]\nresults = ["arrow", "csv"]\n')
    cfg = load_config(config)
    assert cfg.output.results == ("arrow", "csv")
    assert parse_config(config_data(cfg)) == cfg
    assert cfg.to_dict()["output"]["results"] == ("arrow", "csv")


@pytest.mark.parametrize("formats", [["arrow"], ["csv", "arrow"]])
def test_a_run_writes_the_formats_asked(fmu_path: Path, tmp_path: Path,
                                        formats: list[str]) -> None:
    """End to end: `--set 'output.results=[...]'`; the figures are drawn from results.arrow
    alone."""
    code = main(["run", str(FIG2), "--quiet", "--out", str(tmp_path),
                 "--set", f"fmu.path={fmu_path}", "--set", f"output.results={json.dumps(formats)}",
                 "--set", "cosim.duration=0.2"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code in (0, 5) and summary["status"] == "completed", summary["reason"]
    assert (tmp_path / "results.csv").exists() == ("csv" in formats)
    data = read_results(tmp_path / "results.arrow")
    assert len(data["time"]) == summary["steps"] + 1
    assert data["time"][-1] == pytest.approx(0.2)
    assert (tmp_path / "trajectory.png").exists()
    if "csv" in formats:
        csv = read_results(tmp_path / "results.csv")
        assert list(csv) == list(data)
        for name in data:
            np.testing.assert_allclose(csv[name], data[name], rtol=CSV_RTOL, atol=0)


@pytest.mark.parametrize("footer", [True, False])
def test_a_damaged_results_arrow_is_said_to_be(tmp_path: Path, footer: bool) -> None:
    """Each record batch carries the CRC-32 of its values (custom metadata): 50 single-byte
    flips in the middle of the file each either raise "damaged" or read back the very
    values (a flip in padding); none gives other values quietly (50 of 50 did). The same
    for a file without its footer (a killed run's)."""
    path = tmp_path / "results.arrow"
    write(ArrowSink(path, HEADER), blocks())
    data = path.read_bytes()
    if not footer:
        data = data[:data.rindex(b"ARROW1") - 16]  # the footer and its tail cut off
    expected = np.vstack(blocks())
    rng = np.random.default_rng(11)
    damaged = 0
    for at in rng.integers(len(data) // 4, 3 * len(data) // 4, size=50):
        flipped = bytearray(data)
        flipped[at] ^= 0x5A
        path.write_bytes(bytes(flipped))
        try:
            got = read_results(path)
        except ValueError as e:
            assert "damaged" in str(e) or "not an Arrow" in str(e), e
            damaged += 1
            continue
        rows = len(got["time"]) if got else 0
        assert all(np.array_equal(bits(got[n]), bits(expected[:rows, i]))
                   for i, n in enumerate(HEADER)), f"byte {at}: other values, no error"
    assert damaged >= 40
