"""Config fuzz: every documented key with hostile values, one at a time, in seeded random
combinations and written in files. `load_config` returns a RunConfig or raises a
ConfigError that names the key (or the file); never any other exception."""

from __future__ import annotations

import dataclasses
import random
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from selfmotion.cosim.config import ConfigError, RunConfig, load_config

SEED = 13


@dataclasses.dataclass(frozen=True)
class Key:
    dotted: str
    """As --set takes it: `obstacles.0.radius`."""
    shown: str
    """As messages name it: `obstacles[0].radius`."""
    tp: Any
    setup: tuple[str, ...] = ()
    """Overrides that make the key's table valid apart from it (an entry of an array)."""


def _inner(tp: Any) -> Any:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
    return tp


def _table_array(tp: Any) -> Any:
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple and len(args) == 2 and args[1] is Ellipsis \
            and dataclasses.is_dataclass(args[0]):
        return args[0]
    return None


ENTRY_SETUP = {"requirements.zones": ("requirements.zones.0.name='virtual'",
                                      "requirements.zones.0.min_clearance_m=0")}
"""Entries that have required keys: a valid first entry to fuzz one key of."""


def keys(cls: type = RunConfig, dotted: str = "", shown: str = "",
         setup: tuple[str, ...] = ()) -> Iterator[Key]:
    """Every key of the config, tables and arrays of tables included, by walking the
    dataclasses."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        d = f"{dotted}.{f.name}" if dotted else f.name
        s = f"{shown}.{f.name}" if shown else f.name
        tp = _inner(hints[f.name])
        yield Key(d, s, tp, setup)
        if dataclasses.is_dataclass(tp):
            yield from keys(tp, d, s, setup)
        elif (entry := _table_array(tp)) is not None:
            yield from keys(entry, f"{d}.0", f"{s}[0]", setup + ENTRY_SETUP.get(d, ()))


ALL_KEYS = list(keys())

HOSTILE = [
    "nan", "-nan", "inf", "-inf", "0", "-0.0", "-1", "1", "0.5", "1e308", "-1e308", "1e-300",
    "5e-324", "9" * 400, "-" + "9" * 400, str(2**63 - 1), str(2**64), "1_000_000_000", '""',
    '"  "', "true", "false", "[]", "[1]", "[1, 2]", "[1.0, 2.0, 3.0]", "[1, 2, 3, 4]",
    "[nan, 0, 0]", "[1e308, -1e308, 1e308]", '["a", "b"]', "[[1, 2]]", "[{}]",
    "[{name = 'x'}]", "{}", "{a = 1}", "{name = 'virtual'}", '"日本語"', '"\\u0000"',
    '"../x"', '"/"', '"."', '"$x^$"', '"' + "x" * 300 + '"', "1979-05-27",
    "1979-05-27T07:32:00Z", "07:32:00", "hello", '"virtual"', '"obstacle"', "[1, 'a', 2]",
    "[" * 50 + "]" * 50,
]
"""TOML values (a bare word is a string) of every kind, at every extreme."""


def typed_values(tp: Any) -> list[str]:
    """A few more for the key's own type: near its bounds and just past them."""
    if tp is float:
        return ["1e-10", "1e-9", "1e5", "1e6", "1e9", "1e12", "-1e-300", "2.0", "0.0015"]
    if tp is int:
        return ["1", "2000", "2001", "100000", "100001", "-9223372036854775808"]
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple and args[1:] != (Ellipsis,):
        n = len(args)
        return [f"[{', '.join(['0.1'] * n)}]", f"[{', '.join(['-0.1'] * n)}]",
                f"[{', '.join(['100.5'] * n)}]", f"[{', '.join(['inf'] * n)}]",
                f"[{', '.join(['1e6'] * n)}]"]
    return []


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small config file: the defaults, so that parsing it costs little."""
    path = tmp_path_factory.mktemp("fuzz") / "fuzz.toml"
    path.write_text('name = "fuzz"\n')
    return path


def check(path: Path, overrides: list[str], named: list[Key]) -> None:
    """Either a RunConfig, or a ConfigError naming one of `named` (or the file)."""
    try:
        cfg = load_config(path, overrides)
    except ConfigError as e:
        message = str(e)
        names = [n for k in named for n in (k.dotted, k.shown)] + [str(path)]
        assert any(n in message for n in names), (overrides, message)
        assert len(message) < 1000, (overrides, message)
    except Exception as e:  # noqa: BLE001 - the point of the test
        pytest.fail(f"{overrides}: {type(e).__name__}: {e}")
    else:
        assert isinstance(cfg, RunConfig)


def test_keys_cover_the_documented_ones() -> None:
    docs = (Path(__file__).parent.parent / "docs" / "config.md").read_text()
    leaves = [k for k in ALL_KEYS if not dataclasses.is_dataclass(k.tp)
              and _table_array(k.tp) is None]
    assert len(leaves) > 60
    for k in leaves:  # the docs name obstacles.radius for obstacles.0.radius
        documented = k.dotted.replace(".0.", ".")
        section = documented.rpartition(".")[0]
        assert f"`{documented}`" in docs or f"`{section}.*`" in docs \
            or f"`{documented.rpartition('.')[2]}`" in docs, documented


@pytest.mark.parametrize("key", ALL_KEYS, ids=lambda k: k.dotted)
def test_each_key_with_hostile_values(base: Path, key: Key) -> None:
    for value in HOSTILE + typed_values(key.tp):
        check(base, [*key.setup, f"{key.dotted}={value}"], [key])


def test_random_combinations(base: Path) -> None:
    rng = random.Random(SEED)
    for _ in range(3000):
        chosen = rng.sample(ALL_KEYS, rng.randint(2, 4))
        overrides = [o for k in chosen for o in k.setup]
        overrides += [f"{k.dotted}={rng.choice(HOSTILE + typed_values(k.tp))}" for k in chosen]
        check(base, overrides, chosen)


def _file_text(key: Key, value: str) -> str:
    """The key written in a TOML file: `[a.b]` then `c = value`, `[[obstacles]]` for an
    entry of an array of tables (after the entry's setup)."""
    parts = key.dotted.split(".")
    if "0" in parts:
        i = parts.index("0")
        table, rest = ".".join(parts[:i]), parts[i + 1:]
        lines = [f"[[{table}]]"]
        lines += [f"{s.partition('=')[0].split('.')[-1]} = {s.partition('=')[2]}"
                  for s in key.setup if s.partition("=")[0].split(".")[-1] != rest[-1]]
        if len(rest) > 1:
            lines.append(f"[{table}.{'.'.join(rest[:-1])}]")
        return "\n".join([*lines, f"{rest[-1]} = {value}", ""])
    if len(parts) == 1:
        return f"{parts[0]} = {value}\n"
    return f"[{'.'.join(parts[:-1])}]\n{parts[-1]} = {value}\n"


def test_hostile_files(tmp_path: Path) -> None:
    rng = random.Random(SEED + 1)
    for i in range(600):
        key = rng.choice(ALL_KEYS)
        value = rng.choice(HOSTILE + typed_values(key.tp))
        stem = rng.choice(["run", "a b", "..", "Lauf-ü", "x" * 150, "$x^$", f"p{i}"])
        folder = tmp_path / f"{i}"
        folder.mkdir()
        path = folder / f"{stem}.toml"
        path.write_text(_file_text(key, value), encoding="utf-8")
        check(path, [], [key])
