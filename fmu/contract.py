"""The FMU contract (docs/fmu.md): the names and the order of what the parts exchange.

The plant FMU of an n-joint arm has the states q[1..n], qd[1..n], which start from the
parameters q0[1..n], qd0[1..n] (`starts`), the inputs tau[1..n] and the point outputs:
the tool point x[1], x[2], then the axis of each joint joint[i].x[1],
joint[i].x[2]. The master reads `plant_outputs(n)` each step, in that order
(`PlantOutputs` is its layout); the recorder, the figures, the export and the controller
FMUs name variables only through this module. A controller FMU has the inputs
`controller_inputs(n)` (q, then qd) and the outputs tau[1..n], then its diagnostics.

Adding a plant output is one entry in `point_outputs` (a point of `ArmModel.joint_points`)
or in `plant_outputs`; the FMU, its modelDescription.xml and the master follow.
"""

from __future__ import annotations

from dataclasses import dataclass


def q(n: int) -> list[str]:
    return [f"q[{i + 1}]" for i in range(n)]


def qd(n: int) -> list[str]:
    return [f"qd[{i + 1}]" for i in range(n)]


def tau(n: int) -> list[str]:
    """The plant's inputs and the controller's first outputs: tau[1..n], N·m."""
    return [f"tau[{i + 1}]" for i in range(n)]


def states(n: int) -> list[str]:
    """The plant's continuous states: q[1..n] (rad), qd[1..n] (rad/s)."""
    return [*q(n), *qd(n)]


def starts(n: int) -> list[str]:
    """The plant's start parameters q0[1..n] (rad), qd0[1..n] (rad/s): the states, in the
    order of `states`, start from them (any FMI tool sets a parameter; few set a state)."""
    return [*(f"q0[{i + 1}]" for i in range(n)), *(f"qd0[{i + 1}]" for i in range(n))]


def derivatives(n: int) -> list[str]:
    """der(q[i]), der(qd[i]): the plant's state derivatives, in the order of `states`."""
    return [f"der({s})" for s in states(n)]


def point_outputs(n: int) -> list[tuple[str, int, int]]:
    """The point outputs in order, each (name, row, column) of `ArmModel.joint_points`
    (2×(n+1)): the tool point x[1], x[2] (column n), then joint[i].x[1], joint[i].x[2], the
    axis of joint i (column i − 1; joint 1 is the shoulder)."""
    tool = [(f"x[{k + 1}]", k, n) for k in range(2)]
    joints = [(f"joint[{i + 1}].x[{k + 1}]", k, i) for i in range(n) for k in range(2)]
    return tool + joints


def plant_outputs(n: int) -> list[str]:
    """What the master reads from the plant each step: the states, then the point outputs."""
    return [*states(n), *(name for name, _, _ in point_outputs(n))]


def controller_inputs(n: int) -> list[str]:
    """A controller FMU's inputs: q[1..n], then qd[1..n] (the plant's states)."""
    return states(n)


def joints_of(names: set[str]) -> int:
    """n of a plant FMU with these variables: its number of tau[i] inputs."""
    n = 0
    while f"tau[{n + 1}]" in names:
        n += 1
    return n


@dataclass(frozen=True)
class PlantOutputs:
    """Where each part of `plant_outputs(n)` lies in the array the master reads."""

    n: int

    @property
    def size(self) -> int:
        return len(plant_outputs(self.n))

    @property
    def q(self) -> slice:
        return slice(0, self.n)

    @property
    def qd(self) -> slice:
        return slice(self.n, 2 * self.n)

    @property
    def tool(self) -> slice:
        """x[1], x[2]: the tool point, m."""
        return slice(2 * self.n, 2 * self.n + 2)

    @property
    def joints(self) -> slice:
        """joint[1].x[1], joint[1].x[2], …, joint[n].x[2]: column-major 2×n, m."""
        return slice(2 * self.n + 2, 4 * self.n + 2)
