"""The files of a run: the columns of its rows, the sinks that write them (results.csv,
results.arrow, as `output.results` says), summary.json, reading results back."""

from __future__ import annotations

import errno
import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from selfmotion.cosim.output.arrow_sink import ArrowSink, read_arrow
from selfmotion.cosim.output.csv_sink import CsvSink
from selfmotion.fmu import contract
from selfmotion.robot.parameters import ArmParameters

SELF = "self"
"""The name of the arm's self-collision pairs where zones' names go (columns, the summary's
min_clearance_m), so no zone may have it."""
RESULTS_FILES = {"csv": "results.csv", "arrow": "results.arrow"}
"""The formats of `output.results` and the file each writes in the run folder."""


def columns(params: ArmParameters, obstacles: list[str],
            diagnostics: tuple[str, ...] = ()) -> list[str]:
    """results.csv's columns for this arm (docs/config.md): the plant's states and inputs by
    their FMU names (fmu/contract.py), then the task's (k = 2 or 3 coordinates; a held
    orientation's error angle, rad), then a clearance per zone and link segment, then one
    per self-collision pair (`clearance.self.<link>-<link>`)."""
    n = params.n
    task = [f"{base}[{k + 1}]" for base in ("x", "xd", "e") for k in range(params.dimension)]
    held = ["orientation_error"] if params.orientation else []
    return ["time", *contract.states(n), *contract.tau(n), *task, "error_energy", *held,
            *(f"clearance.{o}.{link}" for o in obstacles for link in params.link_names),
            *(f"clearance.{SELF}.{pair}" for pair in params.pair_names), *diagnostics]


class ResultsSink(Protocol):
    """Where the recorder hands its blocks of rows (cosim/loop/recorder.py)."""

    def write(self, block: np.ndarray) -> None: ...

    def close(self) -> None: ...


class TeeSink:
    """Each block to every one of `sinks`; each is written and closed even when another
    fails, and the first error is raised after."""

    def __init__(self, sinks: list[ResultsSink]) -> None:
        self.sinks = sinks

    def _each(self, call: Callable[[ResultsSink], None]) -> None:
        first: BaseException | None = None
        for sink in self.sinks:
            try:
                call(sink)
            except BaseException as e:  # raised once every sink had its turn
                first = first or e
        if first is not None:
            raise first

    def write(self, block: np.ndarray) -> None:
        self._each(lambda sink: sink.write(block))

    def close(self) -> None:
        self._each(lambda sink: sink.close())


SINKS: dict[str, Callable[[Path, list[str]], ResultsSink]] = {"csv": CsvSink,
                                                              "arrow": ArrowSink}


def results_sink(folder: Path, header: list[str], formats: tuple[str, ...]) -> ResultsSink:
    """The sink of a run's rows: a file in `folder` for each of `formats` (`output.results`,
    at least one), a `TeeSink` for more than one."""
    sinks: list[ResultsSink] = []
    try:
        for name in formats:
            sinks.append(SINKS[name](folder / RESULTS_FILES[name], header))
    except BaseException:
        TeeSink(sinks).close()  # those made write no file (no block)
        raise
    return sinks[0] if len(sinks) == 1 else TeeSink(sinks)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _clean(value: Any) -> Any:
    """JSON has no NaN or Inf: they become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        return _clean(value.item())
    return value


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """Atomically (a temporary file renamed); an OSError names `path`."""
    write_whole(path, json.dumps(_clean(summary), indent=2) + "\n")


def write_whole(path: Path, text: str) -> None:
    """`text` into `path` as UTF-8, whole or not at all (a temporary file renamed, e.g.
    summary.json.partial); an OSError names `path`."""
    partial = path.with_suffix(path.suffix + ".partial")
    try:
        partial.write_text(text, encoding="utf-8")
        partial.replace(path)
    except OSError as e:
        partial.unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror, str(path)) from None


def results_file(folder: Path) -> Path | None:
    """The file of a run folder's rows: results.arrow if the run wrote one (exact values,
    read without parsing), else results.csv; None if it has neither."""
    for name in (RESULTS_FILES["arrow"], RESULTS_FILES["csv"]):
        if (folder / name).is_file():
            return folder / name
    return None


def read_results(path: Path) -> dict[str, np.ndarray]:
    """Column name → values of a results.csv or a results.arrow (by its suffix), or of the
    run folder `path` (`results_file`); empty if there are no rows."""
    if path.is_dir():
        found = results_file(path)
        if found is None:
            raise FileNotFoundError(errno.ENOENT, "no results.arrow or results.csv in the "
                                    "folder", str(path))
        path = found
    if path.suffix == ".arrow":
        return read_arrow(path)
    data = np.genfromtxt(path, delimiter=",", names=True, deletechars="", ndmin=1)
    if data.size == 0:
        return {}
    return {name: np.atleast_1d(data[name]) for name in data.dtype.names or ()}
