"""CasADi functions as compiled C, called on preallocated buffers (docs/performance.md).

The shared code-generation helper: the controllers' laws and the master's recorder row use
it (the FMU generates its own sources, fmu/build.py).

`compiled(f)` generates C for `f`, compiles it once with the machine's C compiler (cached
by the hash of the generated code) and loads it with `casadi.external`. `cached(name, key,
build)` does the same for a function described by `key` (what it is generated from): a
second call with the same key, in any process, loads the library without calling `build`,
so neither the CasADi expressions nor the C are made again. `Evaluator` calls a function
through `Function.buffer()` on numpy arrays it owns: no conversion per call.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import platform
import re
import shutil
import stat
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca
import numpy as np


def _configured() -> Path:
    """$SELFMOTION_CACHE, else ~/.cache/selfmotion (under $XDG_CACHE_HOME if set)."""
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "selfmotion"
    return Path(os.environ.get("SELFMOTION_CACHE", default))


class CacheError(RuntimeError):
    """No private cache folder can be had (the system's temporary folder cannot be written)."""


class CacheWarning(UserWarning):
    """The configured cache folder is not used (the message says why and what instead)."""


SUBFOLDERS = ("keys", "objects", "fmus", "runs", "locks")
"""The cache's own folders, each as private as the cache (`unsafe`)."""


def cache_folder() -> Path:
    """Where compiled functions live: $SELFMOTION_CACHE or ~/.cache/selfmotion; if that
    cannot be written or is not private (`unsafe`), this user's folder in the system's
    temporary folder, and if that one is not private either (someone else made it first),
    a new private one for this process (`tempfile.mkdtemp`): code is loaded from the
    cache, so nobody else may put anything there. A configured folder that is not used
    is said once (CacheWarning)."""
    configured = _configured()
    fallback = Path(tempfile.gettempdir()) / f"selfmotion-cache-{os.getuid()}"
    refused: list[str] = []
    for folder in (configured, fallback):
        why = _usable(folder)
        if why is None:
            if refused:
                _say_refused(tuple(refused), folder)
            remove_leftovers(folder)
            return folder
        refused.append(f"{folder} {why}")
    return _own_temporary_cache(tuple(refused))


@functools.cache
def _own_temporary_cache(refused: tuple[str, ...]) -> Path:
    """A new private cache folder of this process (found by none after it), removed at its
    exit (at the next start if it is killed: `remove_leftovers`)."""
    try:
        folder = temporary_path("cache")
    except OSError as e:
        raise CacheError(f"no private, writable cache folder for compiled laws: "
                         f"{'; '.join(refused)}; and the temporary folder cannot be written "
                         f"({e}); set SELFMOTION_CACHE to a folder of yours") from None
    atexit.register(shutil.rmtree, folder, True)
    _say_refused(refused, folder)
    return folder


@functools.cache
def _say_refused(refused: tuple[str, ...], used: Path) -> None:
    warnings.warn(f"the cache folder {'; '.join(refused)}: using {used}", CacheWarning,
                  stacklevel=3)


def _usable(folder: Path) -> str | None:
    """Why the cache cannot live in `folder` (None if it can): made private if new (its
    missing parents too), it must be writable and not `unsafe`."""
    try:
        _make_private(folder)
    except OSError as e:
        return f"cannot be made ({e.strerror or e})"
    why = unsafe(folder)
    if why is None and not os.access(folder, os.W_OK | os.X_OK):
        return "cannot be written"
    return why


def _make_private(folder: Path) -> None:
    """Makes `folder` and its missing parents, each mode 0700 (Path.mkdir gives parents
    the umask's mode: 0775 under a umask of 002, where a group member could move the cache
    away and put another in its place)."""
    missing = []
    for path in (folder, *folder.parents):
        if path.exists() or path.is_symlink():
            break
        missing.append(path)
    for path in reversed(missing):
        with contextlib.suppress(FileExistsError):
            path.mkdir(mode=PRIVATE_FOLDER)


def temporary_folder(kind: str) -> tempfile.TemporaryDirectory:
    """A temporary folder of this process, ``selfmotion-<kind>-<pid>-…`` in the system's
    temporary folder, removed when it is done with; one that a killed process left behind
    goes at the next start (`remove_leftovers`)."""
    return tempfile.TemporaryDirectory(prefix=_temporary_prefix(kind))


def temporary_path(kind: str) -> Path:
    """As `temporary_folder`, for the caller to remove (e.g. at exit)."""
    return Path(tempfile.mkdtemp(prefix=_temporary_prefix(kind)))


TEMPORARY_KINDS = ("cg", "fmu", "osqp", "ssp", "unzip", "cache")
"""What the package's temporary folders are for: generated C, an FMU being built, the QP's
solver code, an SSP's FMUs, an FMU extracted to be run, a process's own cache."""


def _temporary_prefix(kind: str) -> str:
    if kind not in TEMPORARY_KINDS:
        raise ValueError(f"a temporary folder for {kind!r}: one of {TEMPORARY_KINDS}")
    return f"selfmotion-{kind}-{os.getpid()}-"


LEFTOVER_FOLDER = re.compile(rf"selfmotion-({'|'.join(TEMPORARY_KINDS)})-(?P<pid>\d+)-"
                             r"[a-z0-9_]{8}")
"""A `temporary_folder` (tempfile's 8 characters after the prefix): a user's own folder
that merely starts with selfmotion- is no leftover."""
LEFTOVER_FILE = re.compile(r"\..+\.(?P<pid>\d+)\.partial")
"""A file of the cache being written (`keep`, the compilers' outputs, kept FMUs)."""


def _dead(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OverflowError):  # another user's, or no pid at all
        return False
    return False


@functools.cache
def remove_leftovers(cache: Path) -> None:
    """Once per process: removes what processes of this user that died without cleaning
    up (kill -9) left behind: the cache's partial files and their temporary folders,
    named by their pids (a live process's are left alone)."""
    places = [(cache, LEFTOVER_FILE), *((cache / sub, LEFTOVER_FILE) for sub in SUBFOLDERS),
              (Path(tempfile.gettempdir()), LEFTOVER_FOLDER)]
    for folder, pattern in places:
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            match = pattern.fullmatch(entry.name)
            try:
                st = entry.stat(follow_symlinks=False)
                if match is None or st.st_uid != os.getuid() or not _dead(int(match["pid"])) \
                        or entry.is_dir(follow_symlinks=False) and st.st_mode & 0o077:
                    continue
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                else:
                    os.unlink(entry.path)
            except OSError:
                continue


def cache_folders() -> list[Path]:
    """Where cached files are looked for, in order: the configured folder ($SELFMOTION_CACHE
    or ~/.cache/selfmotion) when it is private but cannot be written (a read-only cache
    serves what it holds), then `cache_folder()`, where new ones go."""
    configured = _configured()
    writable = cache_folder()
    read_only = configured != writable and unsafe(configured) is None and \
        os.access(configured, os.R_OK | os.X_OK)
    return [configured, writable] if read_only else [writable]


def in_cache(name: str | Path, valid: Callable[[Path], bool]) -> Path | None:
    """The first file `name` (relative to a cache folder) of `cache_folders` that is
    `valid`, or None."""
    for folder in cache_folders():
        if valid(folder / name):
            return folder / name
    return None


PRIVATE_FOLDER, PRIVATE_FILE = 0o700, 0o600
"""The modes of the cache's folders and files, whatever the umask (a umask of 002 made
them group-writable: a group member could plant a library)."""


def unsafe(folder: Path) -> str | None:
    """Why `folder` is no private cache (None if it is): it and each of its own folders
    (SUBFOLDERS) must be a real folder (not a link) owned by this user that neither its
    group nor others can write. An own folder of this user's that others could write (an
    earlier layout under a umask of 002 left them 0775) is removed first, with what is in
    it: anything there may have been planted."""
    why = _not_private(folder)
    if why:
        return why
    for sub in SUBFOLDERS:
        path = folder / sub
        try:
            st = path.lstat()
        except FileNotFoundError:
            continue
        except OSError as e:
            return f"has {sub}/, which cannot be read ({e.strerror or e})"
        if stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and st.st_mode & 0o022:
            # What others could write there may be theirs: gone (it is made again).
            shutil.rmtree(path, ignore_errors=True)
            continue
        why = _not_private(path)
        if why:
            return f"has {sub}/, which {why}"
    return None


def _not_private(folder: Path) -> str | None:
    try:
        st = folder.lstat()
    except OSError as e:
        return f"cannot be read ({e.strerror or e})"
    if stat.S_ISLNK(st.st_mode):
        return "is a link"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if st.st_uid != os.getuid():
        return f"is owned by another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return f"is writable by its group or others (mode {st.st_mode & 0o777:o})"
    return None


def own_bytes(path: Path) -> bytes:
    """The contents of the cache's file `path`, if it is a regular file of this user's alone:
    not a link (symbolic, or hard: one name only), not writable by its group or others,
    checked on the one descriptor it is read through (opened without blocking: a planted
    FIFO is refused, not waited on); else OSError."""
    descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(descriptor, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid() or st.st_nlink != 1 \
                or st.st_mode & 0o022:
            raise PermissionError(f"{path}: not a file of this user's alone")
        return f.read()


class Library(NamedTuple):
    """A function compiled into a shared library and loaded from it."""

    function: ca.Function
    path: Path


PACKAGES = ("robot", "controllers", "cosim", "fmu")
"""The package's parts whose sources a cached artefact may depend on."""


def _source_digest() -> str:
    """The hash of this package's sources (Python and C) and of CasADi's version: part of
    every cache key, so that a changed package never loads what an older one made. Taken
    when this module is imported (with the package's other modules, before any is cached):
    sources edited later do not label what the loaded ones make. Without sources on disk
    (a zipped install), a digest of this process alone: nothing is found again."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256(ca.CasadiMeta.version().encode())
    found = 0
    for part in PACKAGES:
        for path in sorted((root / part).rglob("*")):
            if path.suffix in (".py", ".c", ".h"):
                digest.update(path.relative_to(root).as_posix().encode())
                digest.update(path.read_bytes())
                found += 1
    if not found:
        digest.update(os.urandom(16))
    return digest.hexdigest()


SOURCE_DIGEST = _source_digest()


def plain(value: Any) -> Any:  # noqa: ANN401 - any description of an artefact
    """`value` as JSON data, exactly (floats by repr) and distinctly: numbers, strings,
    numpy arrays (as lists), lists and tuples, dicts with string keys, dataclasses by their
    class (module and name) and fields. Anything else is a TypeError: a key must say all
    that an artefact is made from."""
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        return {f"{cls.__module__}.{cls.__qualname__}": {
            f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    raise TypeError(f"cannot key an artefact by a {type(value).__name__}: {value!r}")


def key_digest(key: Any) -> str:  # noqa: ANN401
    """The hash of `key` (what an artefact is made from) with the package's sources."""
    text = json.dumps([plain(key), SOURCE_DIGEST], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def cached(name: str, key: Any, build: Callable[[], ca.Function],  # noqa: ANN401
           flags: Sequence[str] = ("-O2",)) -> Library:
    """The function `build()` returns (its name `name`), compiled with `flags`: from the
    cache when a function of the same `key` was compiled before; `build` is then not called.

    The cache's index (keys/: key → the library's file name and the SHA-256 it had when
    it was compiled for that key) is apart from the libraries (named by the hash of their
    C, `compiled`): a new key whose C was compiled before costs the expressions and the
    code generation, not the compiler; a library that is not the one the key's entry
    names (damaged, or swapped with another together with its .sha256) is a miss."""
    entry = f"{name}_{key_digest([key, *flags])}"
    found = _indexed(name, entry)
    if found is not None:
        return found
    index = cache_folder() / "keys" / entry
    with exclusive(entry):  # a process that built it meanwhile: its library
        found = _indexed(name, entry)
        if found is not None:
            return found
        f = build()
        if f.name() != name:
            raise ValueError(f"cached: built {f.name()!r}, expected {name!r}")
        result = compiled(f, flags)
        keep(index, f"{result.path.name} {hashlib.sha256(result.path.read_bytes()).hexdigest()}")
    return result


def _indexed(name: str, entry: str) -> Library | None:
    """The library the index file keys/`entry` of a cache folder names, if it is there
    and the one it names (in the same folder)."""
    for folder in cache_folders():
        try:
            file_name, digest = own_bytes(folder / "keys" / entry).decode().split()
            library = folder / file_name
            if library.parent == folder and library.suffix == LIBRARY_SUFFIX and \
                    hashlib.sha256(own_bytes(library)).hexdigest() == digest:
                return Library(ca.external(name, str(library)), library)
        except (OSError, ValueError):  # none, or not one (an empty or garbled index file)
            continue
    return None


@contextlib.contextmanager
def exclusive(name: str) -> Iterator[None]:
    """Held by one process at a time: while this one builds what `name` says (a library's
    key, a run's start), processes that need the same at once (a suite's or a sweep's
    workers) wait for it, then find it in the cache, instead of each making it too (an
    advisory lock on the cache's locks/`name`; none where the folder or fcntl cannot give
    one)."""
    locks = cache_folder() / "locks"
    try:
        import fcntl

        locks.mkdir(mode=PRIVATE_FOLDER, exist_ok=True)
        descriptor = os.open(locks / name, os.O_RDWR | os.O_CREAT, PRIVATE_FILE)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # releases the lock


def keep(path: Path, text: str) -> None:
    """Writes a file of the cache whole or not at all (processes may race: each writes its
    own, renamed into place); one that cannot be written costs time, not the run."""
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        path.parent.mkdir(mode=PRIVATE_FOLDER, exist_ok=True)
        descriptor = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, PRIVATE_FILE)
        with os.fdopen(descriptor, "w") as f:
            f.write(text)
        os.replace(partial, path)
    except OSError:
        partial.unlink(missing_ok=True)


def compiled(f: ca.Function, flags: Sequence[str] = ("-O2",)) -> Library:
    """`f` as generated C in a shared library compiled with `flags` (`shared_library`),
    loaded with `casadi.external`."""
    with temporary_folder("cg") as tmp:
        generator = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
        generator.add(f)
        source = Path(generator.generate(tmp + os.sep))  # not the working folder: shared
        library = shared_library(source, flags)
    return Library(ca.external(f.name(), str(library)), library)


def intact(library: Path, made_from: str) -> bool:
    """Whether the library (or object) is the one compiled from `made_from` (the hash of
    its source): the file beside it (`sealed`) holds its SHA-256 and that hash. A truncated
    or damaged file would crash the process that loads it; one swapped with another,
    together with the file beside it, would be the other's code."""
    try:
        return own_bytes(library.with_suffix(".sha256")).decode() == \
            f"{hashlib.sha256(own_bytes(library)).hexdigest()} {made_from}"
    except (OSError, ValueError):  # none, another's, or not text
        return False


def sealed(partial: Path, final: Path, made_from: str) -> None:
    """Puts the compiled file `partial` at `final`, private, with its SHA-256 and the hash
    of what it was made from beside it (`intact`)."""
    os.chmod(partial, PRIVATE_FILE)  # read by this user's loader alone
    keep(final.with_suffix(".sha256"),
         f"{hashlib.sha256(partial.read_bytes()).hexdigest()} {made_from}")
    os.replace(partial, final)


LIBRARY_SUFFIX = {"Linux": ".so", "Darwin": ".dylib", "Windows": ".dll"}[platform.system()]
"""A shared library's file name ending on this machine."""


class CompileError(RuntimeError):
    """C could not be compiled: no compiler, or the compiler's errors (in the message)."""


def compile_c(files: Sequence[Path], out: Path, flags: Sequence[str] = ("-O2",),
              cc: str | None = None, kept_objects: bool = False) -> None:
    """Compiles the C `files` into the shared library `out` with the C compiler `cc` (default
    $CC, else cc) and `flags`: the one compile of the package (the compiled laws, the
    master's loop and recorder, the FMUs' binaries). With `kept_objects`, a file that
    includes no header of its own (a CasADi-generated one) is compiled once into an object
    kept in the cache folder by its contents, the flags and the compiler (`kept_object`):
    an FMU of the same law for another task links it instead of compiling it again."""
    cc = cc or os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise CompileError(f"no C compiler: '{cc}' is not on PATH (set CC or install gcc)")
    out.parent.mkdir(parents=True, exist_ok=True)
    inputs = [kept_object(f, flags, cc) if kept_objects and _self_contained(f) else f
              for f in files]
    _run_compiler([cc, "-shared", "-fPIC", *flags, "-o", str(out), *map(str, inputs), "-lm"],
                  files)


def _run_compiler(cmd: list[str], files: Sequence[Path]) -> None:
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise CompileError(f"compiling {', '.join(f.name for f in files)} failed:\n"
                           f"{' '.join(cmd)}\n{result.stderr[-4000:]}")


def _self_contained(source: Path) -> bool:
    """Whether the C file includes only system headers (<...>), none of its folder's."""
    return b'#include "' not in source.read_bytes()


def kept_object(source: Path, flags: Sequence[str], cc: str) -> Path:
    """The self-contained C file `source` compiled (-c -fPIC `flags`) into an object in the
    cache folder, named by the hash of its contents, the flags (but the include folders)
    and the compiler's version, unless it is there already (and `intact`)."""
    digest = hashlib.sha256(source.read_bytes())
    folders = {i + 1 for i, flag in enumerate(flags) if flag == "-I"}  # (it includes none)
    used = [flag for i, flag in enumerate(flags) if flag != "-I" and i not in folders]
    digest.update(json.dumps([used, _compiler_version(cc)]).encode())
    name = f"{source.stem}_{digest.hexdigest()[:24]}.o"
    found = in_cache(Path("objects") / name, lambda path: intact(path, digest.hexdigest()))
    if found is not None:
        return found
    folder = cache_folder() / "objects"
    folder.mkdir(mode=PRIVATE_FOLDER, exist_ok=True)
    kept = folder / name
    if not intact(kept, digest.hexdigest()):
        partial = folder / f".{kept.name}.{os.getpid()}.partial"
        try:
            _run_compiler([cc, "-c", "-fPIC", *flags, "-o", str(partial), str(source)],
                          [source])
        except CompileError:
            partial.unlink(missing_ok=True)
            raise
        sealed(partial, kept, digest.hexdigest())
    return kept


@functools.cache
def _compiler_version(cc: str) -> str:
    return subprocess.run([cc, "--version"], capture_output=True, text=True).stdout


def shared_library(source: Path, flags: Sequence[str] = ("-O2",)) -> Path:
    """The C file `source` compiled with `flags` (`compile_c`), in the cache folder named by
    the hash of the source and the flags, unless it is there already (and `intact`)."""
    digest = hashlib.sha256(source.read_bytes() + repr(list(flags)).encode()).hexdigest()
    name = f"{source.stem}_{digest[:16]}{LIBRARY_SUFFIX}"
    found = in_cache(name, lambda path: intact(path, digest))
    if found is not None:
        return found
    library = cache_folder() / name
    if not intact(library, digest):
        # Compiled beside its final name, then renamed: atomic when processes race.
        partial = library.parent / f".{library.name}.{os.getpid()}.partial"
        try:
            compile_c([source], partial, flags)
        except CompileError:
            partial.unlink(missing_ok=True)
            raise
        sealed(partial, library, digest)
    return library


class Evaluator:
    """Calls the compiled function on `self.inputs[i]` and writes `self.outputs[j]`, numpy
    arrays of their nonzeros (column-major); the outputs must be dense unless not `dense`."""

    def __init__(self, library: Library, dense: bool = True) -> None:
        f = library.function
        self.library = library.path
        for j in range(f.n_out()):
            if dense and not f.sparsity_out(j).is_dense():
                raise ValueError(f"{f.name()}: output {j} must be dense")
        self.function = f
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(j)) for j in range(f.n_out())]
        self._buffer, self._eval = f.buffer()
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for j, r in enumerate(self.outputs):
            self._buffer.set_res(j, memoryview(r))  # type: ignore[call-arg, arg-type]

    def bind_input(self, i: int, array: np.ndarray) -> None:
        """Reads input i from `array` (dense, contiguous, float64) from now on, without copying."""
        if array.dtype != np.float64 or not array.flags.c_contiguous or \
                array.size != self.inputs[i].size:
            raise ValueError(f"{self.function.name()}: input {i} needs {self.inputs[i].size} "
                             "contiguous float64 values")
        self.inputs[i] = array
        self._buffer.set_arg(i, memoryview(array))  # type: ignore[call-arg, arg-type]

    def __call__(self) -> None:
        self._eval()
