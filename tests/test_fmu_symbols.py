"""The FMI layer's C (fmu/c/): a binary exports the API of its FMI version only (the core
under one API file), every file compiles without a warning, and an instance answers only
the API that made it (a binary of the core under both API files, made here)."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from ctypes import (
    CDLL,
    CFUNCTYPE,
    POINTER,
    byref,
    c_bool,
    c_char_p,
    c_double,
    c_int,
    c_size_t,
    c_void_p,
)
from pathlib import Path

import pytest
from fmpy import read_model_description

from selfmotion.fmu.build import C_DIR, binary_name, platform_folder
from selfmotion.fmu.fmi import FMILog

from conftest import errors

WARNINGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


def standard_functions(fmi: int) -> set[str]:
    """The functions that FMI `fmi`'s header (fmi2Functions.h, fmi3Functions.h) declares."""
    text = (C_DIR / "include" / f"fmi{fmi}Functions.h").read_text()
    return set(re.findall(rf"FMI{fmi}_Export\s+fmi{fmi}\w+TYPE\s+(fmi{fmi}\w+);", text))


def exported(binary: Path) -> set[str]:
    """The FMI functions (fmi2*, fmi3*) a shared library exports: its dynamic symbols by
    nm, or, without nm, the functions of both standards that the loader finds in it."""
    nm = shutil.which("nm")
    if nm is None:
        lib = CDLL(str(binary))
        return {f for fmi in (2, 3) for f in standard_functions(fmi) if hasattr(lib, f)}
    out = subprocess.run([nm, "-D", "--defined-only", str(binary)], capture_output=True,
                         text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines()
            if line.split() and re.match(r"fmi[23]", line.split()[-1])}


def binary(fmu: Path, folder: Path) -> Path:
    """The FMU's shared library for this machine, extracted into `folder`."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    md = read_model_description(str(folder))
    identifier = (md.coSimulation or md.modelExchange).modelIdentifier
    return folder / "binaries" / platform_folder(int(md.fmiVersion[0])) / binary_name(identifier)


def assert_exports_its_api_only(fmu: Path, fmi: int, folder: Path) -> None:
    found = exported(binary(fmu, folder))
    other = 5 - fmi
    assert not {f for f in found if f.startswith(f"fmi{other}")}, f"FMI {other}.0 exported"
    assert found == standard_functions(fmi)


def test_the_standards_declare_what_the_binaries_must_export() -> None:
    assert (len(standard_functions(2)), len(standard_functions(3))) == (44, 75)


def test_fmi2_plant_exports_no_fmi3_function(fmu_path: Path, tmp_path: Path) -> None:
    assert_exports_its_api_only(fmu_path, 2, tmp_path)


def test_fmi3_plant_exports_no_fmi2_function(plant3: Path, tmp_path: Path) -> None:
    assert_exports_its_api_only(plant3, 3, tmp_path)
    sources = tmp_path / "sources"
    assert not list(sources.glob("fmi2*")), "FMI 2.0's sources in an FMI 3.0 FMU"
    assert (sources / "buildDescription.xml").read_text().count("fmi3Functions.c") == 1


def test_fmi2_qp_controller_exports_no_fmi3_function(qp_loop: dict[str, Path], tmp_path: Path
                                                     ) -> None:
    assert_exports_its_api_only(qp_loop["controller"], 2, tmp_path)


# ------------------------------------------------------------------ no warnings

@needs_cc
def test_every_file_of_the_layer_compiles_without_warnings(unzipped: Path, qp_loop: dict[str, Path],
                                                            tmp_path: Path) -> None:
    """Every .c of fmu/c (the core, both API files, the plant's and the QP's adapters) and
    the generated variables.c, against the generated sources of the plant's FMU and the
    QP controller's (qp_model.c), with the FMI 3.0 headers too."""
    with zipfile.ZipFile(qp_loop["controller"]) as z:
        z.extractall(tmp_path / "qp")
    plant, qp_sources = unzipped / "sources", tmp_path / "qp" / "sources"
    layer = sorted(C_DIR.glob("*.c"))
    assert {p.name for p in layer} >= {"core.c", "fmi2Functions.c", "fmi3Functions.c",
                                       "model.c", "qp_model.c"}
    for source, sources in [*((p, qp_sources if p.name == "qp_model.c" else plant)
                              for p in layer),
                            (plant / "variables.c", plant), (qp_sources / "variables.c",
                                                             qp_sources)]:
        done = subprocess.run(["cc", *WARNINGS, "-c", str(source), "-I", str(sources), "-I",
                               str(C_DIR / "include"), "-o", str(tmp_path / "x.o")],
                              capture_output=True, text=True)
        assert done.returncode == 0, f"{source.name}:\n{done.stderr}"


# ------------------------------------------------- an instance answers its own API

LOG_MESSAGE = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)


@pytest.fixture(scope="module")
def both(unzipped: Path, tmp_path_factory: pytest.TempPathFactory) -> CDLL:
    """The plant's core under both API files in one library (no FMU has that)."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    sources = unzipped / "sources"
    out = tmp_path_factory.mktemp("both") / "both.so"
    files = [C_DIR / f for f in ("core.c", "fmi2Functions.c", "fmi3Functions.c", "model.c")] + \
        [sources / f for f in ("variables.c", "equations.c")]
    subprocess.run(["cc", "-shared", "-fPIC", "-O1", "-fvisibility=hidden", "-std=c99",
                    "-pthread", "-I", str(sources), "-I", str(C_DIR / "include"), "-o",
                    str(out), *map(str, files), "-lm"], check=True)
    lib = CDLL(str(out))
    assert exported(out) == standard_functions(2) | standard_functions(3)
    signatures = {
        "fmi2Instantiate": ([c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int],
                            c_void_p),
        "fmi2FreeInstance": ([c_void_p], None),
        "fmi2SetupExperiment": ([c_void_p, c_int, c_double, c_double, c_int, c_double], c_int),
        "fmi2EnterInitializationMode": ([c_void_p], c_int),
        "fmi2ExitInitializationMode": ([c_void_p], c_int),
        "fmi2DoStep": ([c_void_p, c_double, c_double, c_int], c_int),
        "fmi2Reset": ([c_void_p], c_int),
        "fmi3InstantiateCoSimulation": ([c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool,
                                         c_bool, c_void_p, c_size_t, c_void_p, LOG_MESSAGE,
                                         c_void_p], c_void_p),
        "fmi3FreeInstance": ([c_void_p], None),
        "fmi3EnterInitializationMode": ([c_void_p, c_bool, c_double, c_double, c_bool,
                                         c_double], c_int),
        "fmi3ExitInitializationMode": ([c_void_p], c_int),
        "fmi3DoStep": ([c_void_p, c_double, c_double, c_bool, POINTER(c_bool), POINTER(c_bool),
                        POINTER(c_bool), POINTER(c_double)], c_int),
        "fmi3Reset": ([c_void_p], c_int),
    }
    for name, (argtypes, restype) in signatures.items():
        getattr(lib, name).argtypes, getattr(lib, name).restype = argtypes, restype
    return lib


def fmi3_do_step(lib: CDLL, instance: int, t: float, h: float) -> int:
    flags = [c_bool() for _ in range(3)]
    return lib.fmi3DoStep(instance, t, h, True, *map(byref, flags), byref(c_double()))


def test_an_fmi2_instance_is_refused_by_fmi3(both: CDLL, unzipped: Path) -> None:
    """fmi3FreeInstance of an fmi2Instantiate instance freed the caller's
    componentEnvironment ('free(): invalid size', abort) when FMI 3.0 was a shell."""
    log = FMILog()
    environment = log.environment  # the importer's, not the FMU's to free
    environment.value = b"the importer's"
    guid = read_model_description(str(unzipped)).guid.encode()
    c = both.fmi2Instantiate(b"two", 1, guid, b"", byref(log.callbacks), 0, 0)
    assert c
    assert both.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
    assert both.fmi2EnterInitializationMode(c) == 0
    assert both.fmi2ExitInitializationMode(c) == 0
    both.fmi3FreeInstance(c)  # refused: the instance lives on, its state unchanged
    assert errors(log) == ["fmi3FreeInstance: refused: the instance was made through "
                            "FMI 2.0, not FMI 3.0"]
    assert fmi3_do_step(both, c, 0.0, 1e-3) == 3
    assert errors(log)[-1].startswith("fmi3DoStep: refused")
    assert both.fmi2DoStep(c, 0.0, 1e-3, 1) == 0  # not in the error state
    assert both.fmi3Reset(c) == 3 and both.fmi2Reset(c) == 0
    both.fmi2FreeInstance(c)
    log.messages.clear()
    assert both.fmi2Reset(c) == 3 and both.fmi3Reset(c) == 3  # freed: not logged
    both.fmi3FreeInstance(c)
    both.fmi2FreeInstance(c)
    assert log.messages == []
    assert environment.value == b"the importer's"


def test_an_fmi3_instance_is_refused_by_fmi2(both: CDLL, unzipped: Path) -> None:
    messages: list[tuple[int, str]] = []
    logger = LOG_MESSAGE(lambda env, status, category, message:
                         messages.append((status, message.decode())))
    guid = read_model_description(str(unzipped)).guid.encode()
    instance = both.fmi3InstantiateCoSimulation(b"three", guid, None, False, False, False,
                                                False, None, 0, None, logger, None)
    assert instance
    assert both.fmi3EnterInitializationMode(instance, False, 0.0, 0.0, False, 0.0) == 0
    assert both.fmi3ExitInitializationMode(instance) == 0
    both.fmi2FreeInstance(instance)
    assert messages == [(3, "fmi2FreeInstance: refused: the instance was made through "
                            "FMI 3.0, not FMI 2.0")]
    assert both.fmi2DoStep(instance, 0.0, 1e-3, 1) == 3
    assert messages[-1][1].startswith("fmi2DoStep: refused")
    assert fmi3_do_step(both, instance, 0.0, 1e-3) == 0  # not in the error state
    both.fmi3FreeInstance(instance)
    messages.clear()
    assert both.fmi3Reset(instance) == 3 and both.fmi2Reset(instance) == 3
    assert messages == []
