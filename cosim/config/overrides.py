"""`--set KEY=VALUE`: one dotted key of the raw config set from a TOML value.

The key walks the raw tables as the sections' classes describe them (cosim/config/
sections.py), so that an index into an array of tables left at its default
(`obstacles.0.center`) starts from those defaults; bare words are strings.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from typing import Any

from selfmotion.controllers.settings import show
from selfmotion.cosim.config.decode import ConfigError, hints_of, inner
from selfmotion.cosim.config.sections import RunConfig


def _parse_value(text: str, key: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except (ValueError, RecursionError) as e:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"--set {key}: not a value: {reason(e)}") from None


def reason(e: BaseException) -> str:
    if isinstance(e, RecursionError):
        return "nested too deeply"
    if "int_max_str_digits" in str(e):
        return "an integer of more than 4300 digits"
    return str(e)


def _default_raw(value: Any) -> Any:
    """A default as it would be written in TOML (tables as dicts, arrays as lists)."""
    if dataclasses.is_dataclass(value):
        return {f.name: _default_raw(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, tuple):
        return [_default_raw(v) for v in value]
    return value


def _table_array(cls: Any, name: str) -> tuple[Any, tuple[Any, ...]] | None:
    """(entry class, default entries) if `name` of the table `cls` is an array of tables."""
    fields = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) \
        else {}
    if name not in fields:
        return None
    tp = inner(hints_of(cls)[name])
    args = typing.get_args(tp)
    if typing.get_origin(tp) is not tuple or len(args) != 2 or args[1] is not Ellipsis \
            or not dataclasses.is_dataclass(args[0]):
        return None
    f = fields[name]
    default = f.default if f.default is not dataclasses.MISSING else (
        f.default_factory() if f.default_factory is not dataclasses.MISSING else ())
    return args[0], default


def _table_of(cls: Any, name: str) -> Any:
    """The class of the table `name` in the table `cls` (None if not a table)."""
    if not isinstance(cls, type) or not dataclasses.is_dataclass(cls):
        return None
    hints = hints_of(cls)
    tp = inner(hints[name]) if name in hints else None
    return tp if dataclasses.is_dataclass(tp) else None


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Sets one dotted key of the raw config from `KEY=VALUE`."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {show(assignment)}: expected KEY=VALUE, e.g. "
                          "cosim.step=0.002")
    parts = key.split(".")
    if any(not p.strip() for p in parts):
        raise ConfigError(f"--set {key}: a part of the dotted key is empty")
    node: Any = data
    cls: Any = RunConfig  # the table class of `node`, as far as known
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) > len(node):
                raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is not an index "
                                  f"of a list of {len(node)} (or {len(node)}, to add one)")
            if int(part) == len(node):  # one past the end: a new entry, defaults unless set
                node.append({})
            node = node[int(part)]
            cls = cls if dataclasses.is_dataclass(cls) else None
        else:
            array = _table_array(cls, part)
            if part not in node and array is not None:
                # The config leaves a list at its default: index into that default.
                node = node.setdefault(part, [_default_raw(e) for e in array[1]])
                cls = array[0]
            else:
                node = node.setdefault(part, {})
                cls = array[0] if array is not None else _table_of(cls, part)
        if not isinstance(node, dict | list):
            raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is not a table")
    if isinstance(node, list):
        raise ConfigError(f"--set {key}: the last part must name a key, not a list index")
    node[parts[-1]] = _parse_value(text.strip(), key)


