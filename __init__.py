"""selfmotion: redundant robot arms controlled through FMI co-simulation.

The repository's top folders are installed as the subpackages of this one name:
`selfmotion.robot` (arm models), `selfmotion.fmu` (the FMU build), `selfmotion.controllers`
(control laws) and `selfmotion.cosim` (the co-simulation master and its command line).

The Python interface (selfmotion/api.py, docs/python.md) is this package's top level:
`load_config`, `run`, `compare`, `sweep`, `suite`, `export`, the `Run` they return and the
exceptions they raise. They are imported when first used, so that `import selfmotion` stays
light (the command's start imports nothing it does not run).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from selfmotion.api import (
        Aborted,
        ConfigError,
        Diverged,
        Failed,
        Failure,
        Infeasible,
        Refused,
        Run,
        RunError,
        Study,
        Summary,
        Verdict,
        compare,
        export,
        load_config,
        report,
        run,
        suite,
        sweep,
    )

__all__ = ["Aborted", "ConfigError", "Diverged", "Failed", "Failure", "Infeasible", "Refused",
           "Run", "RunError", "Study", "Summary", "Verdict", "compare", "export", "load_config",
           "report", "run", "suite", "sweep"]


def __getattr__(name: str) -> Any:  # noqa: ANN401
    if name in __all__:
        from selfmotion import api

        return getattr(api, name)
    raise AttributeError(f"module 'selfmotion' has no attribute {name!r}")
