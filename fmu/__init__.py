"""The plant as an FMI 2.0 or 3.0 FMU (Model Exchange and Co-Simulation), built from
`robot/` for any arm (`build_fmu(params=...)`).

The build (and CasADi with it) is imported when first used, so that `selfmotion.fmu.snapshot` loads
without it (the fuzzer's worker, which runs under AddressSanitizer)."""

from __future__ import annotations

from typing import Any

__all__ = ["BuildError", "build_fmu", "default_path"]


def __getattr__(name: str) -> Any:  # noqa: ANN401 - the build's names, on first use
    if name in __all__:
        from selfmotion.fmu import build

        return getattr(build, name)
    raise AttributeError(f"module 'selfmotion.fmu' has no attribute {name!r}")
