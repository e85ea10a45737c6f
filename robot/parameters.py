"""What defines an arm: a standard DH table with some joints free, moving in a vertical plane.

`ArmParameters` is the one description of an arm from which everything else derives: the
CasADi model (robot/model.py), the FMU's variables and modelDescription.xml (fmu/), the
config's validation and the result columns (cosim/). The presets are in robot/presets.py.

Coordinates (docs/method.md): the free joints' angles are q = s·θ[free_joints] (s = ±1), the
locked joints stay at θ = 0; the arm moves in the plane of two base axes, with
x = (p[plane[0]], p[plane[1]]) − shoulder, x2 vertical (gravity along −x2). All units SI: m,
rad, kg, kg·m², N·m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np


@dataclass(frozen=True)
class LinkInertia:
    """Rigid-body data of one DH link, expressed in that link's DH frame."""

    mass: float
    """kg."""
    com: tuple[float, float, float]
    """Centre of mass in the link frame, m."""
    inertia: tuple[float, float, float]
    """Principal moments about the centre of mass, along the link frame axes, kg·m²."""
    motor_inertia: float
    """Rotor inertia Jm on the motor side, kg·m²."""
    gear_ratio: float
    """Gear ratio G (motor turns per joint turn; its sign is irrelevant here)."""


@dataclass(frozen=True)
class RuntimeParameter:
    """A parameter that can change without rebuilding the model: an FMU parameter.

    Each is an `ArmParameters` field of the same name as its config key (`plant.<field>`);
    the FMU calls it `name`. Its default is the preset's value."""

    name: str
    """The FMU variable's name."""
    field: str
    """The `ArmParameters` field (and config key)."""
    type: Literal["Real", "Boolean"]
    unit: str
    low: float | None
    """Smallest accepted value (None: no bound; Booleans: None)."""
    high: float | None
    description: str


RUNTIME_PARAMETERS: tuple[RuntimeParameter, ...] = (
    RuntimeParameter("L", "tool_length", "Real", "m", 0.0, 10.0,
                     "tool length: the tool point lies this far beyond the last link frame, "
                     "along the hand"),
    RuntimeParameter("g", "gravity", "Real", "m/s2", -1000.0, 1000.0, "gravity along -x2"),
    RuntimeParameter("payload_mass", "payload_mass", "Real", "kg", 0.0, 1000.0,
                     "point mass at the tool point"),
    RuntimeParameter("rotor_inertia", "rotor_inertia", "Boolean", "", None, None,
                     "include the reflected rotor inertia G^2*Jm"),
)
"""The entries of every model function's `p`, in order (`ArmParameters.runtime_vector`)."""

MIN_SEGMENT = 1e-3
"""m: the shortest link segment (shorter, it degenerates to a point: its direction, and so
the Jacobian's derivatives, are undefined)."""


@dataclass(frozen=True)
class ArmParameters:
    """Everything that defines an arm; the DH tuples have one entry per DH joint.

    Standard DH: Rz(θ) Tz(d) Tx(a) Rx(α). The fields of `RUNTIME_PARAMETERS` can change at
    run time (FMU parameters); the rest is fixed when a model is built.
    """

    name: str
    """The preset's name, e.g. ``puma560``."""
    model_identifier: str
    """The FMU's model identifier (and file name), a C identifier."""
    description: str
    """One line for modelDescription.xml."""
    d: tuple[float, ...]
    """DH link offsets d, m."""
    a: tuple[float, ...]
    """DH link lengths a, m."""
    alpha: tuple[float, ...]
    """DH link twists α, rad."""
    links: tuple[LinkInertia, ...]
    """Inertial data of each DH link."""
    free_joints: tuple[int, ...]
    """0-based DH indices of the free joints, in the order of q."""
    joint_sign: float
    """s of q = s·θ[free_joints]: −1 for the paper's PUMA (q = −θ), +1 otherwise."""
    plane: tuple[int, int]
    """Base axes of x1 (horizontal) and x2 (vertical: gravity along −x2)."""
    shoulder: tuple[float, float, float]
    """Base-frame point of the plane's origin (the first free joint's axis), m."""
    point_frames: tuple[int, ...]
    """DH frames whose origins are the joint points before the tool point: the link
    segments run between consecutive points, the last one to the tool point."""
    tool_axis: int
    """Axis (0 x, 1 y, 2 z) of the last DH frame along which the tool point lies."""
    link_names: tuple[str, ...]
    """One name per link segment (result columns, messages)."""
    max_torque: tuple[float, ...]
    """|τ| bound of each DH joint, N·m."""
    joint_limits: tuple[tuple[float, float], ...]
    """[θ_min, θ_max] of each DH joint, rad."""
    tool_length: float = 0.0
    """L, m: the tool point beyond the last DH frame's origin along `tool_axis`."""
    gravity: float = 9.81
    """Gravity along −x2, m/s²."""
    payload_mass: float = 0.0
    """Point mass at the tool point, kg."""
    rotor_inertia: bool = True
    """Add the reflected rotor inertia G²·Jm to the diagonal of A(q)."""

    def __post_init__(self) -> None:
        dh = len(self.d)
        for name in ("a", "alpha", "links", "max_torque", "joint_limits"):
            if len(getattr(self, name)) != dh:
                raise ValueError(f"ArmParameters.{name} needs {dh} entries (one per DH joint)")
        if not self.free_joints or sorted(set(self.free_joints)) != list(self.free_joints) \
                or not all(0 <= j < dh for j in self.free_joints):
            raise ValueError("ArmParameters.free_joints must be increasing DH indices")
        if len(self.point_frames) != self.n or len(self.link_names) != self.n:
            raise ValueError(f"ArmParameters: {self.n} free joints need {self.n} point_frames "
                             "and link_names (one link segment per joint)")
        if not all(0 <= k <= dh for k in self.point_frames):
            raise ValueError(f"ArmParameters.point_frames must be DH frames 0..{dh}")
        if self.tool_axis not in (0, 1, 2) or len(set(self.plane)) != 2 \
                or not set(self.plane) <= {0, 1, 2}:
            raise ValueError("ArmParameters.tool_axis and plane must be base axes 0, 1, 2 "
                             "(plane: two different ones)")
        if self.joint_sign not in (1.0, -1.0):
            raise ValueError("ArmParameters.joint_sign must be +1 or -1")
        for p in RUNTIME_PARAMETERS:
            value = getattr(self, p.field)
            if p.type == "Boolean":
                continue
            if not math.isfinite(value):
                raise ValueError(f"ArmParameters.{p.field} must be finite")
            if p.low is not None and value < p.low or p.high is not None and value > p.high:
                raise ValueError(f"ArmParameters.{p.field} must be in [{p.low}, {p.high}] "
                                 f"{p.unit}, got {value!r}")

    @property
    def n(self) -> int:
        """Joints of the planar arm (the length of q)."""
        return len(self.free_joints)

    def with_(self, **changes: Any) -> ArmParameters:  # noqa: ANN401
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def runtime_vector(self) -> np.ndarray:
        """The `p` argument of every `ArmModel` function: `RUNTIME_PARAMETERS` in order."""
        return np.array([float(getattr(self, p.field)) for p in RUNTIME_PARAMETERS])

    def segment_lengths(self) -> np.ndarray:
        """Length of each link segment, m (fixed: every joint turns about the plane's
        normal), from the DH chain at θ = 0 with numbers, so that a config is checked
        without building the model."""
        frame, origins = np.eye(4), [np.zeros(3)]
        for d, a, alpha in zip(self.d, self.a, self.alpha, strict=True):
            ca_, sa = math.cos(alpha), math.sin(alpha)
            frame = frame @ np.array([[1, 0, 0, a], [0, ca_, -sa, 0], [0, sa, ca_, d],
                                      [0, 0, 0, 1]])
            origins.append(frame[:3, 3])
        tool = frame[:3, 3] + self.tool_length * frame[:3, self.tool_axis]
        points = np.array([*(origins[k] for k in self.point_frames), tool])[:, list(self.plane)]
        return np.linalg.norm(np.diff(points, axis=0), axis=1)

    @property
    def free_torque_limits(self) -> np.ndarray:
        """|τ| bound of each q_i, N·m."""
        return np.array([self.max_torque[j] for j in self.free_joints])

    @property
    def free_joint_limits(self) -> np.ndarray:
        """[[q_min, q_max]] of each q_i, rad (q = s·θ: s = −1 flips the DH ranges)."""
        s = self.joint_sign
        return np.array([sorted((s * self.joint_limits[j][0], s * self.joint_limits[j][1]))
                         for j in self.free_joints])

    @property
    def reflected_rotor_inertia(self) -> np.ndarray:
        """G²·Jm of the free joints, kg·m²."""
        return np.array([self.links[j].gear_ratio ** 2 * self.links[j].motor_inertia
                         for j in self.free_joints])
