"""Config files: read (bounded in size, UTF-8 TOML), their relative paths resolved, and a
resolved config written back as raw data (`config_data`, which `parse_config` reads)."""

from __future__ import annotations

import dataclasses
import os
import re
import tomllib
import warnings
from pathlib import Path
from typing import Any

from selfmotion.cosim.config.decode import ConfigError, sections
from selfmotion.cosim.config.overrides import apply_override, reason
from selfmotion.cosim.config.parse import ConfigDeprecation, moved_keys, parse_config
from selfmotion.cosim.config.sections import RunConfig

MAX_CONFIG_BYTES = 16 * 2**20
"""A config file's size at most."""


FILE_RELATIVE = tuple((section, f.name) for section, cls in sections(RunConfig, "")
                      for f in dataclasses.fields(cls) if f.metadata.get("file"))
"""Paths that a config file gives relative to its own folder: (section, key) of the fields
declared with `file_path`."""


def config_data(cfg: RunConfig) -> dict[str, Any]:
    """The resolved config as raw TOML data that `parse_config` reads back to `cfg` (None,
    unset, left out)."""
    return raw_config(cfg.to_dict())


def raw_config(value: Any) -> Any:  # noqa: ANN401 - a table's value
    """A config as `RunConfig.to_dict` gives it (summary.json's `config`: None for a key
    left unset) as a config file would have it: the None left out."""
    if isinstance(value, dict):
        return {k: raw_config(v) for k, v in value.items() if v is not None}
    if isinstance(value, tuple | list):
        return [raw_config(v) for v in value]
    return value


def _relative_to_file(data: dict[str, Any], folder: Path) -> None:
    """Makes the file's relative paths relative to where the program runs: lexically, as
    most tools do (`examples/../build/x.fmu` is `build/x.fmu`)."""
    for section, key in FILE_RELATIVE:
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str) and table[key] \
                and "\0" not in table[key] and not os.path.isabs(table[key]):
            table[key] = os.path.normpath(folder / table[key])


def _default_name(path: Path) -> str:
    """The run's name when the file gives none: its stem, made a valid name."""
    name = re.sub(r"[^A-Za-z0-9._-]", "_", path.stem)[:100]
    return name if name.strip(".") else "run"


def _read(path: Path) -> bytes:
    """The file's bytes, at most MAX_CONFIG_BYTES; only a regular file (a FIFO would block,
    a device such as /dev/zero never ends)."""
    if path.exists() and not path.is_dir() and not path.is_file():
        raise ConfigError(f"{path}: not a regular file")
    with path.open("rb") as f:
        data = f.read(MAX_CONFIG_BYTES + 1)
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES // 2**20} MiB; not a config "
                          "file")
    return data


def load_config(path: Path | str, overrides: list[str] | None = None) -> RunConfig:
    """The `RunConfig` of the TOML file at `path` with the `overrides` (``KEY=VALUE``, as
    `--set` takes them) applied; ConfigError naming the file or the key otherwise."""
    path = Path(path)
    try:
        text = _read(path).decode("utf-8").removeprefix("\ufeff")  # a BOM, as editors write
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a config file") from None
    except PermissionError:
        raise ConfigError(f"{path}: permission denied") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); "
                          "TOML files are UTF-8") from None
    except (OSError, ValueError) as e:  # e.g. a name too long, a NUL in the name
        raise ConfigError(f"{path}: cannot be read: {getattr(e, 'strerror', None) or e}") \
            from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    except (ValueError, RecursionError) as e:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{path}: not valid TOML: {reason(e)}") from None
    for message in moved_keys(data):
        warnings.warn(f"{path}: {message}", ConfigDeprecation, stacklevel=2)
    _relative_to_file(data, path.parent)
    data.setdefault("name", _default_name(path))
    for assignment in overrides or []:
        apply_override(data, assignment)
    return parse_config(data)
