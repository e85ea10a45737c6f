"""Builds the FMU: CasADi generates the equations' C code, our FMI layer wraps it.

`build_fmu(params=...)` writes `<model_identifier>.fmu` with `modelDescription.xml`, the
sources (`sources/`, listed in `<SourceFiles>`) and a binary compiled with the machine's C
compiler in `binaries/<platform>/`. Everything arm-specific (sizes, names, the model
structure) is derived from the arm's `ArmParameters`.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import uuid
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import casadi as ca

from selfmotion.fmu.contract import point_outputs, rotation_outputs
from selfmotion.fmu.fmi import BINDINGS, binding
from selfmotion.fmu.model_description import Interfaces
from selfmotion.fmu.variables import (
    KIND_CODES,
    MAX_SUBSTEPS,
    Variable,
    fmu_variables,
)
from selfmotion.robot.compiled import LIBRARY_SUFFIX, CompileError, compile_c, temporary_folder
from selfmotion.robot.model import ArmModel
from selfmotion.robot.parameters import RUNTIME_PARAMETERS, ArmParameters
from selfmotion.robot.presets import PUMA560

C_DIR = Path(__file__).parent / "c"
CORE = ("core.c", "core.h", "model.h")
"""The generic FMI layer's version-neutral core (and model.h, what it needs of a model); a
model adds its adapter (model.c: CasADi's functions), an FMU the API of its version."""
FMI_VERSIONS = tuple(b.major for b in BINDINGS)
"""The FMI versions an FMU is built for (fmu/fmi.py `BINDINGS`: each version's API file over
the core and the standard's headers; a binary compiles one, and exports that version's
functions only)."""


class BuildError(RuntimeError):
    """The FMU could not be built (no compiler, compiler error, ...)."""


def default_path(params: ArmParameters, fmi: int = 2) -> Path:
    """Where `build_fmu` writes the arm's FMU by default: ``build/<model_identifier>.fmu``
    (FMI 3.0: ``build/fmi3/<model_identifier>.fmu``)."""
    return Path("build", *binding(fmi).build_folder) / f"{params.model_identifier}.fmu"


def binary_name(identifier: str) -> str:
    """The file name of an FMU's shared library on this machine, e.g. ``Planar4R.so``."""
    return identifier + LIBRARY_SUFFIX


def package_version() -> str:
    try:
        return version("selfmotion")
    except PackageNotFoundError:
        return "0+unknown"


def generation_time() -> str:
    """ISO 8601 UTC time of the build: SOURCE_DATE_EPOCH (s) if set, else now."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    try:
        when = datetime.fromtimestamp(int(epoch), UTC) if epoch else datetime.now(UTC)
    except (ValueError, OverflowError, OSError):
        raise BuildError(f"SOURCE_DATE_EPOCH = {epoch!r} is not a time in seconds") from None
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def platform_folder(fmi: int = 2) -> str:
    """The binaries' folder name on this machine for FMI `fmi` (its binding's)."""
    return binding(fmi).platform_folder()


def equations(model: ArmModel) -> list[ca.Function]:
    """The FMU's equations on t, x = [q; qd] (2n), u = tau (n) and the runtime parameters p
    (model.h's calling convention, the same for every model: t and u unused here).

    ``eq_ode(t, x, u, p) → ẋ``, ``eq_outputs(t, x, u, p) → y`` (the tool point, eq. 2,
    then the joint axes, in the order of fmu/contract.py `point_outputs`, m; then a
    spatial arm's orientation, `rotation_outputs`) and
    ``eq_directional(t, x, u, p, dx, du) → ∂[x; ẋ; y]/∂[x; u] · [dx; du]`` (forward-mode
    AD) for fmi2GetDirectionalDerivative.
    """
    n = model.n
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    u = ca.SX.sym("u", n)
    p = ca.SX.sym("p", len(RUNTIME_PARAMETERS))
    q, qd = x[:n], x[n:]
    xdot = ca.vertcat(qd, model.forward_dynamics(q, qd, u, p))
    points, R = model.frame_points(q, p), model.rotation(q, p)
    dimension = model.params.dimension
    y = ca.vertcat(*[points[row, column] for _, row, column in point_outputs(n, dimension)],
                   *[R[row, column] for _, row, column in rotation_outputs(dimension)])
    dx = ca.SX.sym("dx", 2 * n)
    du = ca.SX.sym("du", n)
    directional = ca.jtimes(ca.vertcat(x, xdot, y), ca.vertcat(x, u), ca.vertcat(dx, du))
    names = ["t", "x", "u", "p"]
    return [
        ca.Function("eq_ode", [t, x, u, p], [ca.densify(xdot)], names, ["xdot"]),
        ca.Function("eq_outputs", [t, x, u, p], [ca.densify(y)], names, ["y"]),
        ca.Function("eq_directional", [t, x, u, p, dx, du], [ca.densify(ca.cse(directional))],
                    [*names, "dx", "du"], ["dz"]),
    ]


def dependencies(model: ArmModel, variables: list[Variable]) -> dict[str, list[str]]:
    """The states, inputs and parameters (names) that each derivative and output depends
    on: the structural sparsity of CasADi's Jacobian of [ẋ; y] with respect to [x; u; p]."""
    ode, outputs, _ = equations(model)
    t, x, u, p = (ca.SX.sym(name, ode.size1_in(i)) for i, name in enumerate("txup"))
    jacobian = ca.jacobian(ca.vertcat(ode(t, x, u, p), outputs(t, x, u, p)),
                           ca.vertcat(x, u, p))
    name = {(v.kind, v.index): v.name for v in variables}
    rows = [name["derivative", i] for i in range(x.numel())] + \
        [name["output", i] for i in range(outputs.size1_out(0))]
    columns = [name["state", j] for j in range(x.numel())] + \
        [name["input", j] for j in range(u.numel())] + \
        [name["parameter", j] for j in range(p.numel())]
    found: dict[str, list[str]] = {r: [] for r in rows}
    for i, j in zip(*jacobian.sparsity().get_triplet(), strict=True):
        found[rows[i]].append(columns[j])
    return found


def describe(model: ArmModel, guid: str, source_files: list[str], fmi: int = 2) -> bytes:
    """modelDescription.xml of the arm's FMU (the model structure from `dependencies`)."""
    params = model.params
    variables = fmu_variables(params)
    found = dependencies(model, variables)
    return binding(fmi).describe(
        params.model_identifier, params.model_identifier, params.description, guid,
        package_version(), generation_time(), variables, found,
        Interfaces(model_exchange=True, state=True, directional=True), source_files=source_files)


def _c_double(x: float | None, default: str) -> str:
    if x is None:
        return default
    return repr(float(x)) if math.isfinite(x) else default


def _variables_c(variables: list[Variable]) -> str:
    def rows(kind: str) -> str:
        found = [
            f'    {{"{v.name}", {KIND_CODES[v.kind]}, {v.index}, {_c_double(v.start, "0.0")}, '
            f'{_c_double(v.min, "-INFINITY")}, {_c_double(v.max, "INFINITY")}, '
            f'{int(v.variability == "tunable")}, {-1 if v.starts is None else v.starts}}},'
            for v in variables if v.type == kind
        ]
        none = '    {"", 0, 0, 0.0, 0.0, 0.0, 0, -1}, /* none: C has no empty array */'
        return "\n".join(found) or none
    return (
        "/* Generated by fmu/build.py from the variable table: do not edit. */\n"
        "#include <math.h>\n#include \"model.h\"\n\n"
        "const VariableInfo modelRealVariables[ARRAY_SIZE(N_REAL)] = {\n"
        f"{rows('Real')}\n}};\n\n"
        "const VariableInfo modelBooleanVariables[ARRAY_SIZE(N_BOOLEAN)] = {\n"
        f"{rows('Boolean')}\n}};\n"
    )


@dataclass(frozen=True)
class Capabilities:
    """What a model's FMU can do, for config.h and modelDescription.xml."""

    model_exchange: bool = True
    directional_derivative: bool = True
    memory: bool = False
    """Outputs depend on earlier evaluations (the QP's warm start): no FMU state."""


PLANT = Capabilities()
"""The plant FMUs'."""


def _config_h(identifier: str, variables: list[Variable], guid: str,
              capabilities: Capabilities) -> str:
    def count(kind: str) -> int:
        return sum(v.kind == kind for v in variables)
    return (
        "/* Generated by fmu/build.py: do not edit. */\n"
        "#ifndef CONFIG_H\n#define CONFIG_H\n"
        f'#define MODEL_IDENTIFIER "{identifier}"\n'
        f'#define MODEL_GUID "{guid}"\n'
        f"#define HAS_MODEL_EXCHANGE {int(capabilities.model_exchange)}\n"
        f"#define PROVIDES_DIRECTIONAL_DERIVATIVE {int(capabilities.directional_derivative)}\n"
        f"#define MODEL_HAS_MEMORY {int(capabilities.memory)}\n"
        f"#define NX {count('state')}\n"
        f"#define NU {count('input')}\n"
        f"#define NY {count('output')}\n"
        f"#define NP {count('parameter')}\n"
        f"#define N_REAL {sum(v.type == 'Real' for v in variables)}\n"
        f"#define N_BOOLEAN {sum(v.type == 'Boolean' for v in variables)}\n"
        f"#define MAX_SUBSTEPS {MAX_SUBSTEPS}L\n"
        "#endif\n"
    )


C_FILES = ["core.c", "fmi2Functions.c", "model.c", "variables.c", "equations.c"]
"""The sources of every FMU, in `<SourceFiles>` order, with FMI 2.0's API file (an FMI 3.0
FMU compiles FMI 3.0's in its place: `api_files`)."""


def api_files(c_files: list[str], fmi: int) -> list[str]:
    """The .c files of an FMI `fmi` FMU from `C_FILES` (or a model's variant of it): FMI
    2.0's API file replaced by the version's."""
    return [binding(fmi).api if f == binding(2).api else f for f in c_files]


def write_api(folder: Path, fmi: int) -> None:
    """Puts FMI `fmi`'s API file and headers into the sources `folder`, and takes out
    another version's: the core is compiled under one API."""
    for other in BINDINGS:
        if other.major != fmi:
            for name in (other.api, *other.headers):
                (folder / name).unlink(missing_ok=True)
    api = binding(fmi)
    shutil.copy(C_DIR / api.api, folder / api.api)
    for name in api.headers:
        shutil.copy(C_DIR / "include" / name, folder / name)


def write_model_sources(folder: Path, identifier: str, functions: list[ca.Function],
                        variables: list[Variable], identity: str,
                        capabilities: Capabilities = PLANT, adapter: str = "model.c") -> str:
    """Writes the C sources of a model into `folder`: `functions` generated as
    equations.c (eq_ode, eq_outputs, eq_directional in model.h's convention, or what
    `adapter`, the hand-written C that implements model.h, calls instead); returns its
    GUID, a digest of the generated code, the variable table and `identity`."""
    folder.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator("equations.c", {"with_header": True, "with_export": False})
    for f in functions:
        gen.add(f)
    gen.generate(str(folder) + os.sep)
    digest = hashlib.sha256((folder / "equations.c").read_bytes() +
                            repr((identity, variables)).encode())
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "selfmotion:" + digest.hexdigest())) + "}"
    (folder / "variables.c").write_text(_variables_c(variables))
    (folder / "config.h").write_text(_config_h(identifier, variables, guid, capabilities))
    for name in (*CORE, adapter):
        shutil.copy(C_DIR / name, folder / name)
    write_api(folder, 2)  # the FMU's own version's in its place: `package`
    return guid


def write_sources(folder: Path, model: ArmModel) -> tuple[str, list[str]]:
    """Writes every C source of the arm's FMU into `folder`; returns the GUID and the .c
    files. The GUID changes with the arm (and with any start value, bound or name)."""
    params = model.params
    guid = write_model_sources(folder, params.model_identifier, equations(model),
                               fmu_variables(params),
                               repr((params.model_identifier, params.description)))
    return guid, C_FILES


SANITIZE_FLAGS = ("-O1", "-g", "-fno-omit-frame-pointer",
                  "-fsanitize=address,undefined,float-cast-overflow",
                  "-fno-sanitize-recover=undefined,float-cast-overflow")
"""Compiler flags of a sanitized build (`sanitize=True`): AddressSanitizer, and
UndefinedBehaviorSanitizer with float-to-integer overflow (not in gcc's `undefined`), every
report fatal. Loading such a library into Python needs libasan preloaded (docs/fmu.md)."""


LARGE_SOURCES = 4_000_000
"""bytes: an FMU's C beyond this is compiled with -O1, not -O2: the Panda's extended Jacobian
with its orientation held writes 8.5 MB of equations (the law and its derivatives), which
gcc -O2 takes minutes over and -O1 about a minute. Every plant FMU and the planar arms'
controller FMUs are far below it (their binaries are unchanged)."""


def compile_binary(sources: Path, c_files: list[str], out: Path, cc: str | None = None,
                   sanitize: bool = False) -> None:
    """Compiles the sources into the shared library `out` with the C compiler `cc`
    (robot/compiled.py `compile_c`: only the FMI functions exported), -O2 (-O1 above
    LARGE_SOURCES); with `sanitize`, instrumented with ASan and UBSan (`SANITIZE_FLAGS`),
    for the fuzzer."""
    size = sum((sources / f).stat().st_size for f in c_files)
    flags = list(SANITIZE_FLAGS) if sanitize else ["-O1" if size > LARGE_SOURCES else "-O2"]
    try:
        compile_c([sources / f for f in c_files], out,
                  [*flags, "-fvisibility=hidden", "-std=c99", "-pthread", "-I", str(sources)], cc,
                  kept_objects=True)
    except CompileError as e:
        raise BuildError(f"the FMU's binary: {e}") from e


def package(out: Path, identifier: str, sources: Callable[[Path], str],
            description: Callable[[str], bytes], sanitize: bool = False,
            resources: dict[str, bytes] | None = None,
            c_files: list[str] | None = None, fmi: int = 2) -> Path:
    """Builds an FMU of FMI version `fmi` at `out`: `sources(folder)` writes its C
    (`c_files`, default `C_FILES`, FMI 2.0's API file among them: `write_api` puts the
    version's in its place) and returns the GUID, `description(guid)` is its
    modelDescription.xml, `resources` the files of its resources/ folder. Written beside
    `out`, then renamed."""
    if fmi not in FMI_VERSIONS:
        raise BuildError(f"FMI {fmi}: one of {', '.join(map(str, FMI_VERSIONS))}")
    if out.exists() and not out.is_file():  # a folder, /dev/null: never replaced
        raise BuildError(f"{out}: exists and is not a regular file")
    files = api_files(list(c_files or C_FILES), fmi)
    with temporary_folder("fmu") as tmp:
        root = Path(tmp)
        guid = sources(root / "sources")
        write_api(root / "sources", fmi)
        for name, data in binding(fmi).build_files(identifier, files).items():
            (root / "sources" / name).write_bytes(data)
        compile_binary(root / "sources", files, root / "binaries" / platform_folder(fmi) /
                       binary_name(identifier), sanitize=sanitize)
        (root / "modelDescription.xml").write_bytes(description(guid))
        for name, data in (resources or {}).items():
            (root / "resources").mkdir(exist_ok=True)
            (root / "resources" / name).write_bytes(data)
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    z.write(path, path.relative_to(root).as_posix())
        partial.replace(out)
    return out


def build_fmu(out: Path | str | None = None, params: ArmParameters = PUMA560,
              sanitize: bool = False, fmi: int = 2) -> Path:
    """Builds the FMI `fmi` FMU of the arm `params` at `out` (default
    `default_path(params, fmi)`, e.g. `build/Puma560Planar.fmu`) and returns its path.

    `sanitize=True` compiles the binary with AddressSanitizer and UndefinedBehaviorSanitizer
    (`SANITIZE_FLAGS`): for the fuzzer (benchmarks/fmu_fuzz.py --asan), not for shipping.
    """
    model = ArmModel(params)
    return package(Path(out) if out is not None else default_path(params, fmi),
                   params.model_identifier, lambda folder: write_sources(folder, model)[0],
                   lambda guid: describe(model, guid, C_FILES, fmi), sanitize, fmi=fmi)
