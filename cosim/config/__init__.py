"""Run configuration: TOML files, validated before anything runs (docs/config.md).

`load_config(path, overrides)` returns a `RunConfig` or raises `ConfigError`, whose
message names the dotted key and what is wrong with it. Overrides are `KEY=VALUE` strings
with a dotted key (`cosim.step=0.002`) and a TOML value (bare words are strings).

One module a job: the sections (`sections`), the generic decoder (`decode`), `--set`
(`overrides`), the checks across sections (`checks`), raw data → `RunConfig` (`parse`),
files (`files`). A controller's own section, with its ranges and checks, is declared by
its module in controllers/.
"""

from selfmotion.cosim.config.decode import ConfigError
from selfmotion.cosim.config.files import FILE_RELATIVE, config_data, load_config
from selfmotion.cosim.config.overrides import apply_override
from selfmotion.cosim.config.parse import ConfigDeprecation, parse_config
from selfmotion.cosim.config.sections import (
    COUPLINGS,
    FMU_PARAMETERS,
    LAWS,
    MAX_STABILITY_POINTS,
    RunConfig,
    WatchConfig,
)

__all__ = ["COUPLINGS", "FILE_RELATIVE", "FMU_PARAMETERS", "LAWS", "MAX_STABILITY_POINTS",
           "ConfigDeprecation", "ConfigError", "RunConfig", "WatchConfig", "apply_override",
           "config_data", "load_config", "parse_config"]
