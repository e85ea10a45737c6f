"""CasADi functions as compiled C, called on preallocated buffers (docs/performance.md).

The shared code-generation helper: the controllers' laws and the master's recorder row use
it (the FMU generates its own sources, fmu/build.py).

`compiled(f)` generates C for `f`, compiles it once with the machine's C compiler (cached
by the hash of the generated code) and loads it with `casadi.external`. `Evaluator` calls
a function through `Function.buffer()` on numpy arrays it owns: no conversion per call.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np


def cache_folder() -> Path:
    """Where compiled functions live: $SELFMOTION_CACHE or ~/.cache/selfmotion; if that
    cannot be written, a folder of this user's in the system's temporary folder."""
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "selfmotion"
    configured = Path(os.environ.get("SELFMOTION_CACHE", default))
    fallback = Path(tempfile.gettempdir()) / f"selfmotion-cache-{os.getuid()}"
    for folder in (configured, fallback):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK | os.X_OK):
            return folder
    raise RuntimeError(f"no writable cache folder for compiled laws: {configured} and "
                       f"{fallback} cannot be written (set SELFMOTION_CACHE)")


def compiled(f: ca.Function) -> ca.Function:
    """`f` as generated C in a shared library, loaded with `casadi.external`."""
    with tempfile.TemporaryDirectory(prefix="selfmotion-cg-") as tmp:
        generator = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
        generator.add(f)
        source = Path(generator.generate(tmp + os.sep))  # not the working folder: shared
        code = source.read_bytes()
        digest = hashlib.sha256(code).hexdigest()[:16]
        folder = cache_folder()
        library = folder / f"{f.name()}_{digest}.so"
        if not library.exists():
            cc = os.environ.get("CC", "cc")
            # Compiled beside its final name, then renamed: atomic when processes race.
            partial = folder / f".{library.name}.{os.getpid()}.partial"
            result = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(partial),
                                     str(source), "-lm"], capture_output=True, text=True)
            if result.returncode != 0:
                partial.unlink(missing_ok=True)
                raise RuntimeError(f"compiling {f.name()} failed: {result.stderr[-2000:]}")
            os.replace(partial, library)
    return ca.external(f.name(), str(library))


class Evaluator:
    """Calls `f` on `self.inputs[i]` and writes `self.outputs[j]`, all dense numpy arrays."""

    def __init__(self, f: ca.Function) -> None:
        for j in range(f.n_out()):
            if not f.sparsity_out(j).is_dense():
                raise ValueError(f"{f.name()}: output {j} must be dense")
        self.function = f
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(j)) for j in range(f.n_out())]
        self._buffer, self._eval = f.buffer()
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a))
        for j, r in enumerate(self.outputs):
            self._buffer.set_res(j, memoryview(r))

    def bind_input(self, i: int, array: np.ndarray) -> None:
        """Reads input i from `array` (dense, contiguous, float64) from now on, without copying."""
        if array.dtype != np.float64 or not array.flags.c_contiguous or \
                array.size != self.inputs[i].size:
            raise ValueError(f"{self.function.name()}: input {i} needs {self.inputs[i].size} "
                             "contiguous float64 values")
        self.inputs[i] = array
        self._buffer.set_arg(i, memoryview(array))

    def __call__(self) -> None:
        self._eval()
