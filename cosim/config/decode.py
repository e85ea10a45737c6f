"""The generic decoder of a run's configuration: raw TOML data → typed sections.

Each section is a frozen dataclass (cosim/config/sections.py, and each controller's own);
`decode(cls, data, prefix)` checks the keys, converts each value to its field's type,
builds the section (whose `__post_init__` checks what a range cannot say) and checks every
bounded field against its range (controllers/settings.py). Every error is a `ConfigError`
naming the dotted key.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from typing import Any

from selfmotion.controllers.settings import SettingError, bound_of, check_bounds, show


class ConfigError(ValueError):
    """A configuration that cannot run; the message names the key."""


def sections(cls: Any, prefix: str) -> list[tuple[str, Any]]:  # noqa: ANN401
    """(dotted key, class) of `cls` and every table below it, in field order."""
    out = [(prefix, cls)]
    hints = hints_of(cls)
    for f in dataclasses.fields(cls):
        tp = inner(hints[f.name])
        if typing.get_origin(tp) is tuple and typing.get_args(tp)[1:] == (Ellipsis,):
            tp = typing.get_args(tp)[0]
        if dataclasses.is_dataclass(tp):
            out += sections(tp, f"{prefix}.{f.name}" if prefix else f.name)
    return out


def inner(tp: Any) -> Any:
    """`X` of `X | None`."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
    return tp


@functools.cache
def hints_of(cls: Any) -> dict[str, Any]:  # noqa: ANN401
    return typing.get_type_hints(cls)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}s"
        return f"array of {len(args)} numbers"
    if dataclasses.is_dataclass(tp):
        return "table"
    return {float: "number", bool: "boolean", str: "string", int: "integer"}.get(tp, str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _convert(value, inner(tp), key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {show(value)}")
        return decode(tp, value, key)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {show(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {len(value)} values")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args,
                                                                                  strict=True)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {show(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the doubles
            raise ConfigError(f"{key}: {show(value)} is too large for a number") from None
        if not math.isfinite(number):
            raise ConfigError(f"{key}: must be finite, got {show(value)}")
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {show(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {show(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {show(value)}")
        return value
    raise TypeError(f"unsupported config type {tp}")


def decode(cls: Any, data: dict[str, Any], prefix: str) -> Any:  # noqa: ANN401
    """The section `cls` from its raw table `data`; `prefix` is its dotted key."""
    def where(key: str) -> str:
        return f"{prefix}.{key}" if prefix else key

    hints = hints_of(cls)
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    for key in data:
        if key not in names:
            raise ConfigError(f"{where(key)}: unknown key (known: {', '.join(names)})")
    for f in fields:
        if f.name not in data and f.default is dataclasses.MISSING \
                and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where(f.name)}: required (expected {_type_name(hints[f.name])})")
    kwargs = {k: _convert(v, hints[k], where(k)) for k, v in data.items()}
    try:
        obj = cls(**kwargs)
        check_bounds(obj)
    except SettingError as e:
        raise ConfigError(f"{where(e.key)}: {e}") from None
    return obj


def bounds_table(root: Any) -> str:  # noqa: ANN401
    """The Markdown table of docs/config.md's "Bounds" for the sections of `root` (a test
    keeps the two the same)."""
    rows = ["| key | minimum | maximum | unit |", "|---|---|---|---|"]
    for section, cls in sections(root, ""):
        for f in dataclasses.fields(cls):
            b = bound_of(cls, f.name)
            if b is None:
                continue
            low, high = b.describe()
            key = f"{section}.{f.name}" if section else f.name
            rows.append(f"| `{key}` | {low} | {high} | {b.unit} |")
    return "\n".join(rows)


