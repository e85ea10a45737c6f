"""The numbers of a task as one input p of a compiled function, not constants in its C.

A law, the QP's matrices and the master's recorder row are compiled once per arm and shape
of task (the controller, the number of zones, the distance, …) and read the task's numbers
(the trajectory, the zones, the gains) from p at run time: a new obstacle position or gain
costs no code generation and no compiler. `Tunables` hands out p's symbols by name while the
expressions are built and keeps their values in the same order:

    tunables = Tunables()
    kp = tunables.scalar("controller.kp", 100.0)   # an SX element of p
    reference = tunables.reference(half_circle)     # its fields symbols of p
    f = ca.Function("law", [t, q, qd, tunables.symbol], [...])
    f(t, q, qd, tunables.values)

What a compiled function is made from is then its structure (robot/compiled.py `cached`
keys it by `names`, never by `values`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, TypeVar, cast

import casadi as ca
import numpy as np

from selfmotion.robot.obstacles import ProtectedCircle

D = TypeVar("D")


def with_symbols(instance: D, **fields: Any) -> D:  # noqa: ANN401 - any field's symbol
    """The dataclass `instance` with `fields` replaced (dataclasses.replace) by CasADi
    symbols: its numbers where expressions are built from it."""
    return cast(D, dataclasses.replace(cast(Any, instance), **fields))


class Tunables:
    """p's elements by name, their symbols and their values (module docstring)."""

    def __init__(self) -> None:
        self._symbols: list[ca.SX] = []
        self._values: list[float] = []
        self.names: list[str] = []
        """p's elements' names, in order: part of a compiled function's structure."""
        self._declared: set[str] = set()

    def scalar(self, name: str, value: float) -> ca.SX:
        """A new element of p called `name`, `value` at run time."""
        if name in self._declared:
            raise ValueError(f"tunable {name!r} declared twice")
        self._declared.add(name)
        symbol = ca.SX.sym(name)
        self._symbols.append(symbol)
        self._values.append(float(value))
        self.names.append(name)
        return symbol

    def vector(self, name: str, values: Sequence[float] | np.ndarray) -> ca.SX:
        """Elements `name`[1..k] of p (FMI's structured names), a k×1 symbol."""
        return ca.vertcat(*[self.scalar(f"{name}[{i + 1}]", v)
                            for i, v in enumerate(np.ravel(values))])

    def matrix(self, name: str, values: np.ndarray) -> ca.SX:
        """Elements `name`[i,j] of p (i, j from 1), a symbol of the shape of `values`."""
        rows, columns = values.shape
        return ca.vertcat(*[ca.horzcat(*[self.scalar(f"{name}[{i + 1},{j + 1}]", values[i, j])
                                         for j in range(columns)]) for i in range(rows)])

    def reference(self, reference: D, name: str = "trajectory") -> D:
        """The half-circle `reference` (a dataclass with radius, center and duration, eq. 6,
        and in 3-D its plane's normal and start direction) with those fields elements of
        p."""
        r: Any = reference
        planes = {key: tuple(self.scalar(f"{name}.{key}[{i + 1}]", c)
                             for i, c in enumerate(getattr(r, key)))
                  for key in ("normal", "start") if getattr(r, key, ())}
        return with_symbols(
            reference, radius=self.scalar(f"{name}.radius", r.radius),
            center=tuple(self.scalar(f"{name}.center[{i + 1}]", c)
                         for i, c in enumerate(r.center)),
            duration=self.scalar(f"{name}.duration", r.duration), **planes)

    def circles(self, circles: list[ProtectedCircle]) -> list[ProtectedCircle]:
        """The protected circles with centre, radius and ρ elements of p (`zone[k].…`,
        k from 1); whether a circle has ρ is structure."""
        return [with_symbols(
            c, center=tuple(self.scalar(f"zone[{k}].center[{i + 1}]", v)
                            for i, v in enumerate(c.center)),
            radius=self.scalar(f"zone[{k}].radius", c.radius),
            rho=tuple(self.scalar(f"zone[{k}].rho[{i + 1}]", v) for i, v in enumerate(c.rho)))
            for k, c in enumerate(circles, start=1)]

    @property
    def symbol(self) -> ca.SX:
        """p, the function's input (0×1 when there is none)."""
        return ca.vertcat(*self._symbols) if self._symbols else ca.SX(0, 1)

    @property
    def values(self) -> np.ndarray:
        """p's values, in the order of `names`."""
        return np.array(self._values, dtype=float)
