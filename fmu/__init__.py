"""The plant as an FMI 2.0 FMU (Model Exchange and Co-Simulation), built from `robot/`.

The build (and CasADi with it) is imported when first used, so that `selfmotion.fmu.snapshot` loads
without it (the fuzzer's worker, which runs under AddressSanitizer)."""

from __future__ import annotations

from typing import Any

__all__ = ["DEFAULT_OUT", "MODEL_IDENTIFIER", "BuildError", "build_fmu"]


def __getattr__(name: str) -> Any:  # noqa: ANN401 - the build's names, on first use
    if name == "MODEL_IDENTIFIER":
        from selfmotion.fmu.model_description import MODEL_IDENTIFIER

        return MODEL_IDENTIFIER
    if name in ("DEFAULT_OUT", "BuildError", "build_fmu"):
        from selfmotion.fmu import build

        return getattr(build, name)
    raise AttributeError(f"module 'fmu' has no attribute {name!r}")
