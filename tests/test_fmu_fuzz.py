"""The FMI fuzzer (benchmarks/fmu_fuzz.py) on the real FMU: short runs, release and
ASan+UBSan, and planted bugs it must find (docs/fmu.md, "The fuzzer").

The fuzzer runs its sequences in a worker process, so a crash or a hang is a finding it
reports, not the end of pytest; each run here has a wall-clock limit too.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from selfmotion.fmu.build import (
    BuildError,
    binary_name,
    compile_binary,
    describe,
    platform_folder,
    write_sources,
)
from selfmotion.robot import PUMA560, ArmModel

ROOT = Path(__file__).parent.parent
FUZZER = ROOT / "benchmarks" / "fmu_fuzz.py"
C_LAYER = ROOT / "fmu" / "c" / "core.c"


def fuzz(*args: str, timeout: float = 120) -> tuple[int, str, dict[str, int]]:
    """Runs the fuzzer; returns its exit status, output and finding counts by kind."""
    result = subprocess.run([sys.executable, str(FUZZER), *args], cwd=ROOT, capture_output=True,
                            text=True, timeout=timeout)
    summary = re.search(r"(\d+) sequences, (\d+) calls \((\d+) fmi2OK\), (\d+) findings",
                        result.stdout)
    assert summary, result.stdout + result.stderr[-3000:]
    kinds = dict((k, int(n)) for k, n in re.findall(r"^  ([^-\s][^:]*): (\d+)$", result.stdout,
                                                     re.MULTILINE))
    return result.returncode, result.stdout, kinds


def counts(out: str) -> tuple[int, int, int, int]:
    m = re.search(r"(\d+) sequences, (\d+) calls \((\d+) fmi2OK\), (\d+) findings", out)
    return tuple(int(g) for g in m.groups())  # type: ignore[return-value]


def test_fuzz_release_build(fmu_path: Path) -> None:
    status, out, _ = fuzz("--fmu", str(fmu_path), "--sequences", "1500", "--seed", "13",
                          "--timeout", "10")
    sequences, calls, ok, findings = counts(out)
    assert (status, findings, sequences) == (0, 0, 1500), out
    assert calls > 50_000 and 0.3 < ok / calls < 0.8  # both accepted and refused calls


def sanitizer_available() -> bool:
    gcc = shutil.which("gcc")
    if gcc is None:
        return False
    libasan = subprocess.run([gcc, "-print-file-name=libasan.so"], capture_output=True,
                             text=True).stdout.strip()
    return Path(libasan).is_absolute()


@pytest.mark.skipif(not sanitizer_available(), reason="gcc with libasan is not available")
def test_fuzz_under_asan_and_ubsan(tmp_path: Path) -> None:
    from selfmotion.fmu import build_fmu

    try:
        fmu = build_fmu(tmp_path / "asan.fmu", sanitize=True)
    except BuildError as e:
        pytest.skip(f"the compiler cannot build with -fsanitize=address,undefined: {e}")
    status, out, _ = fuzz("--fmu", str(fmu), "--asan", "--sequences", "800", "--seed", "13",
                          "--timeout", "20")
    sequences, _, _, findings = counts(out)
    assert (status, findings, sequences) == (0, 0, 800), out


def mutant(folder: Path, old: str, new: str) -> Path:
    """An extracted FMU whose C layer has `old` replaced by `new` (a planted bug)."""
    source = C_LAYER.read_text()
    assert source.count(old) == 1, old
    sources = folder / "sources"
    model = ArmModel(PUMA560)
    guid, c_files = write_sources(sources, model)
    (sources / C_LAYER.name).write_text(source.replace(old, new))
    compile_binary(sources, c_files, folder / "binaries" / platform_folder() /
                   binary_name(PUMA560.model_identifier))
    (folder / "modelDescription.xml").write_bytes(describe(model, guid, c_files))
    return folder


@pytest.mark.parametrize(("old", "new", "kind"), [
    ("    if (s->magic != SNAPSHOT_MAGIC)\n        return fail(m, fn, \"the bytes",
     "    if (0)\n        return fail(m, fn, \"the bytes", "invalid state accepted"),
    ("    if (!(types & (1 << m->type)))", "    if (0)", "state machine"),
    # A freed state used: a crash, or a write into it seen first (as the allocator has it).
    ("    int live = p != NULL && isLiveState(p);", "    int live = p != NULL;",
     ("crash", "dead state")),
], ids=["no-magic-check", "no-type-check", "no-state-registry"])
def test_fuzzer_finds_a_planted_bug(tmp_path: Path, old: str, new: str,
                                    kind: str | tuple[str, ...]) -> None:
    folder = mutant(tmp_path / "mutant", old, new)
    status, out, kinds = fuzz("--fmu", str(folder), "--sequences", "400", "--seed", "13",
                              "--timeout", "10")
    assert status == 1 and any(k.startswith(kind) for k in kinds), out
