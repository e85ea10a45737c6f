"""The FMU contract (docs/fmu.md): the names and the order of what the parts exchange.

The plant FMU of an n-joint arm has the states q[1..n], qd[1..n], which start from the
parameters q0[1..n], qd0[1..n] (`starts`), the inputs tau[1..n] and the point outputs:
the tool point x[1..k], then the axis of each joint joint[i].x[1..k] (k = 2 for a planar
arm, 3 for a spatial one: `dimension`). The master reads `plant_outputs(n)` each step, in that order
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


def point_outputs(n: int, dimension: int) -> list[tuple[str, int, int]]:
    """The point outputs in order, each (name, row, column) of `ArmModel.frame_points`
    (k×(n+1), k = `dimension`): the tool point x[1..k] (column n), then joint[i].x[1..k],
    the origin of joint i's axis frame (column i − 1; a planar arm's joint 1 is the
    shoulder)."""
    tool = [(f"x[{k + 1}]", k, n) for k in range(dimension)]
    joints = [(f"joint[{i + 1}].x[{k + 1}]", k, i) for i in range(n) for k in range(dimension)]
    return tool + joints


def rotation_outputs(dimension: int) -> list[tuple[str, int, int]]:
    """A spatial arm's (`dimension` 3) orientation outputs, each (name, row, column) of
    `ArmModel.rotation`: R[i,j] of the last DH frame in the base frame, row by row; none
    for a planar arm."""
    return [(f"R[{i + 1},{j + 1}]", i, j) for i in range(3) for j in range(3)] \
        if dimension == 3 else []


def plant_outputs(n: int, dimension: int) -> list[str]:
    """What the master reads from the plant each step: the states, the point outputs, then
    a spatial arm's orientation."""
    return [*states(n), *(name for name, _, _ in point_outputs(n, dimension)),
            *(name for name, _, _ in rotation_outputs(dimension))]


def controller_inputs(n: int) -> list[str]:
    """A controller FMU's inputs: q[1..n], then qd[1..n] (the plant's states)."""
    return states(n)


def joints_of(names: set[str]) -> int:
    """n of a plant FMU with these variables: its number of tau[i] inputs."""
    n = 0
    while f"tau[{n + 1}]" in names:
        n += 1
    return n


def dimension_of(names: set[str]) -> int:
    """k of a plant FMU (or results) with these variables: 3 with an x[3], else 2."""
    return 3 if "x[3]" in names else 2


@dataclass(frozen=True)
class PlantOutputs:
    """Where each part of `plant_outputs(n)` lies in the array the master reads."""

    n: int
    dimension: int
    """k: the coordinates of a point (2 planar, 3 spatial)."""

    @property
    def size(self) -> int:
        return len(plant_outputs(self.n, self.dimension))

    @property
    def q(self) -> slice:
        return slice(0, self.n)

    @property
    def qd(self) -> slice:
        return slice(self.n, 2 * self.n)

    @property
    def tool(self) -> slice:
        """x[1..k]: the tool point, m."""
        return slice(2 * self.n, 2 * self.n + self.dimension)

    @property
    def rotation(self) -> slice:
        """R[1,1], R[1,2], …, R[3,3] of a spatial arm (row by row; empty when planar)."""
        start = 2 * self.n + self.dimension * (self.n + 1)
        return slice(start, start + len(rotation_outputs(self.dimension)))

    @property
    def joints(self) -> slice:
        """joint[1].x[1], …, joint[n].x[k]: the axis frames' origins, column-major k×n, m."""
        start = 2 * self.n + self.dimension
        return slice(start, start + self.dimension * self.n)
