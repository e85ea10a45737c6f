"""Settings of a configuration section: dataclass fields that carry their own range.

A section (a controller's own, or one of the master's in cosim/config.py) is a frozen
dataclass; a numeric field declared with `bounded` (or `positive`, `nonnegative`) has its
`Bound` in the field's metadata, which the config's decoder checks for every value (each
entry of an array) and docs/config.md's table lists. `__post_init__` checks what a range
cannot say through `require`, raising `SettingError` with the key within the section.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Any

STIFFNESS = 1e9
"""1/s²: gains k of q̈ = −k e at most: the sampled loop is then stable only for h below
about 2/√k = 63 µs. At this bound (and DAMPING's), with the watch at its own bounds, the
check refuses every controller cleanly; far beyond, its arithmetic overflows."""
DAMPING = 1e5
"""1/s: gains of q̈ = −k ė at most: above 2√STIFFNESS = 6.3e4, the critical damping of the
stiffest loop; the loop is then stable only for h below about 2/k = 20 µs."""


PATH_MAX, NAME_MAX = 4095, 255
"""Bytes of a path and of each of its parts at most (Linux)."""


class SettingError(ValueError):
    """A setting is invalid; `key` names it within its section."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


def show(value: Any) -> str:  # noqa: ANN401
    """`value` for a message: huge integers by their size, long text cut short."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**21:
        sign = "a negative" if value < 0 else "an"
        try:
            return f"{sign} integer of {len(str(abs(value)))} digits"
        except ValueError:  # past sys.get_int_max_str_digits()
            return f"{sign} integer of thousands of digits"
    try:
        text = repr(value)
    except (ValueError, RecursionError):  # an int past sys.get_int_max_str_digits() inside
        return f"a {type(value).__name__}"
    return text if len(text) <= 80 else f"{text[:60]}... ({len(text)} characters)"


def require(ok: bool, key: str, message: str) -> None:
    """SettingError(key, message) unless `ok`."""
    if not ok:
        raise SettingError(key, message)


def one_of(value: str, options: tuple[str, ...], key: str) -> None:
    """SettingError naming the options unless `value` is one of them."""
    require(value in options, key, f"must be one of {', '.join(options)}, got {value!r}")


def check_path(value: str, key: str) -> None:
    """A path the system can take: not empty, no NUL, within PATH_MAX and NAME_MAX."""
    require(value != "", key, "must not be empty")
    require("\0" not in value, key, f"must not contain a NUL character, got {show(value)}")
    try:
        encoded = os.fsencode(value)
    except UnicodeError:
        raise SettingError(key, f"cannot be encoded as a file name, got {show(value)}") from None
    require(len(encoded) <= PATH_MAX, key,
            f"{len(encoded)} bytes long, more than the maximum {PATH_MAX}")
    longest = max(len(part) for part in encoded.split(b"/"))
    require(longest <= NAME_MAX, key,
            f"has a part of {longest} bytes, more than the maximum {NAME_MAX}")


@dataclass(frozen=True)
class Bound:
    """The range of a numeric key, of every entry of an array key (None: open that side)."""

    low: float | None
    high: float | None
    unit: str = ""
    above: bool = False
    """`low` itself is out: value > low."""
    fmu_low: bool = False
    """`low` is the FMU's declared minimum (fmu/variables.py)."""
    fmu_high: bool = False

    def violation(self, value: float) -> str | None:
        """What is wrong with `value` (for a message after its key), or None."""
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and (value <= self.low if self.above else value < self.low):
            if self.low == 0:
                return f"must be {'>' if self.above else '>='} 0{unit}, got {show(value)}"
            whose = "the FMU's" if self.fmu_low else "the"
            return f"{show(value)}{unit} is less than {whose} minimum {self.low:g}{unit}"
        if self.high is not None and value > self.high:
            whose = "the FMU's" if self.fmu_high else "the"
            return f"{show(value)}{unit} is more than {whose} maximum {self.high:g}{unit}"
        return None

    def describe(self) -> tuple[str, str]:
        """(minimum, maximum) for the docs' table."""
        if self.low is None:
            low = "—"
        elif self.low == 0:
            low = "> 0" if self.above else "≥ 0"
        else:
            low = f"{self.low:g}"
        low += " (FMU)" if self.fmu_low and not self.above else ""  # > is stricter
        high = "—" if self.high is None else f"{self.high:g}"
        return low, high + (" (FMU)" if self.fmu_high else "")


def bounded(default: Any, bound: Bound) -> Any:  # noqa: ANN401
    """A field with this default (a tuple for an array key) and range."""
    return dataclasses.field(default=default, metadata={"bound": bound})


def positive(default: Any, high: float, unit: str = "") -> Any:  # noqa: ANN401
    """A field in (0, high]."""
    return bounded(default, Bound(0.0, high, unit, above=True))


def nonnegative(default: Any, high: float, unit: str = "") -> Any:  # noqa: ANN401
    """A field in [0, high]."""
    return bounded(default, Bound(0.0, high, unit))


def file_path(default: str | None) -> Any:  # noqa: ANN401
    """A field that is a path: relative to its config file's folder when a file gives it."""
    return dataclasses.field(default=default, metadata={"file": True})


def bound_of(cls: type, name: str) -> Bound | None:
    """The range of the field `name` of the section `cls`, if it has one."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata.get("bound")
    return None


def check_bounds(section: Any) -> None:  # noqa: ANN401
    """SettingError (the key within the section, with [i] for an array's entry) for the
    first value outside its field's range."""
    for f in dataclasses.fields(section):
        bound, value = f.metadata.get("bound"), getattr(section, f.name)
        if bound is None or value is None:
            continue
        values = enumerate(value) if isinstance(value, tuple) else [(None, value)]
        for i, v in values:
            problem = bound.violation(v)
            if problem is not None:
                raise SettingError(f.name if i is None else f"{f.name}[{i}]", problem)
