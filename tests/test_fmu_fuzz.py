"""The FMI fuzzer (benchmarks/fmu_fuzz.py) on the real FMUs: the plant and the controllers,
FMI 2.0 and 3.0, short runs, release and ASan+UBSan, and planted bugs it must find
(docs/fmu.md, "The fuzzer").

The fuzzer runs its sequences in a worker process, so a crash or a hang is a finding it
reports, not the end of pytest; each run here has a wall-clock limit too.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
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
SUMMARY = r"(\d+) sequences, (\d+) calls \((\d+) OK\), (\d+) findings"


def fuzz(*args: str, timeout: float = 120) -> tuple[int, str, dict[str, int]]:
    """Runs the fuzzer; returns its exit status, output and finding counts by kind."""
    result = subprocess.run([sys.executable, str(FUZZER), *args], cwd=ROOT, capture_output=True,
                            text=True, timeout=timeout)
    summary = re.search(SUMMARY, result.stdout)
    assert summary, result.stdout + result.stderr[-3000:]
    kinds = dict((k, int(n)) for k, n in re.findall(r"^  ([^-\s][^:]*): (\d+)$", result.stdout,
                                                     re.MULTILINE))
    return result.returncode, result.stdout, kinds


def counts(out: str) -> tuple[int, int, int, int]:
    m = re.search(SUMMARY, out)
    return tuple(int(g) for g in m.groups())  # type: ignore[return-value]


def test_fuzz_release_build(fmu_path: Path) -> None:
    status, out, _ = fuzz("--fmu", str(fmu_path), "--sequences", "1500", "--seed", "13",
                          "--timeout", "10")
    sequences, calls, ok, findings = counts(out)
    assert (status, findings, sequences) == (0, 0, 1500), out
    assert calls > 50_000 and 0.3 < ok / calls < 0.8  # both accepted and refused calls


@pytest.mark.parametrize(("fixture", "key", "sequences", "says"), [
    ("plant3", None, 1000, "FMI 3.0 FMU Puma560Planar (ModelExchange and CoSimulation)"),
    ("loop3", "controller", 1000, "FMI 3.0 FMU ExtendedJacobianPuma560Planar (CoSimulation)"),
    ("qp_loop", "controller", 400, "FMI 2.0 FMU QpPuma560Planar (CoSimulation; no FMU states; "
     "no directional derivatives; one instance per process)"),
], ids=["plant-fmi3", "extended-jacobian-fmi3", "qp-fmi2"])
def test_fuzz_fmi3_and_the_controller_fmus(request: pytest.FixtureRequest, fixture: str,
                                           key: str | None, sequences: int, says: str) -> None:
    fmu = request.getfixturevalue(fixture)
    fmu = fmu[key] if key else fmu
    status, out, _ = fuzz("--fmu", str(fmu), "--sequences", str(sequences), "--seed", "13",
                          "--timeout", "10")
    done, calls, ok, findings = counts(out)
    assert (status, findings, done) == (0, 0, sequences), out
    assert says in out and 0.3 < ok / calls < 0.8, out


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


@pytest.mark.skipif(not sanitizer_available(), reason="gcc with libasan is not available")
def test_fuzz_a_controller_under_asan_and_ubsan(loop3: dict[str, Path]) -> None:
    """The extended Jacobian's FMI 3.0 FMU, its binary compiled again from its sources/
    with the sanitizers."""
    status, out, _ = fuzz("--fmu", str(loop3["controller"]), "--asan", "--sequences", "300",
                          "--seed", "13", "--timeout", "20")
    sequences, _, _, findings = counts(out)
    assert (status, findings, sequences) == (0, 0, 300) and "ASan+UBSan FMI 3.0" in out, out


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


def test_fuzzer_finds_a_planted_bug_in_fmi3(tmp_path: Path, plant3: Path) -> None:
    """The FMI 3.0 plant with the table of allowed states unread: calls in any state."""
    folder = tmp_path / "mutant3"
    with zipfile.ZipFile(plant3) as z:
        z.extractall(folder)
    core = folder / "sources" / "core.c"
    old = "if (!(m->s.state & allowed[op].states))"
    assert core.read_text().count(old) == 1
    core.write_text(core.read_text().replace(old, "if (0)"))
    files = [f.get("name") for f in ET.parse(folder / "sources" / "buildDescription.xml")
             .getroot().iter("SourceFile")]
    compile_binary(folder / "sources", files, folder / "binaries" / platform_folder(3) /
                   binary_name(PUMA560.model_identifier))
    status, out, kinds = fuzz("--fmu", str(folder), "--sequences", "200", "--seed", "13",
                              "--timeout", "10")
    assert status == 1 and kinds.get("state machine", 0) > 0, out
