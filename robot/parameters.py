"""What defines an arm: a DH table (standard or modified) with some joints free, planar or spatial.

`ArmParameters` is the one description of an arm from which everything else derives: the
CasADi model (robot/model.py), the FMU's variables and modelDescription.xml (fmu/), the
config's validation and the result columns (cosim/). The presets are in robot/presets.py.

Coordinates (docs/method.md): the free joints' angles are q = s·θ[free_joints] (s = ±1), the
locked joints stay at θ = 0. A planar arm moves in the plane of two base axes, with
x = (p[plane[0]], p[plane[1]]) − shoulder, x2 vertical (gravity along −x2); a spatial arm
(`plane` None) has x = p, the base frame's coordinates, gravity along −z. All units SI: m,
rad, kg, kg·m², N·m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal, cast

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class LinkInertia:
    """Rigid-body data of one DH link, expressed in that link's DH frame."""

    mass: float
    """kg."""
    com: tuple[float, float, float]
    """Centre of mass in the link frame, m."""
    inertia: tuple[float, ...]
    """Inertia about the centre of mass in the link frame, kg·m²: the principal moments
    (Ixx, Iyy, Izz) along the frame's axes, or the whole tensor (Ixx, Iyy, Izz, Ixy, Iyz, Ixz),
    Robotics Toolbox's order."""
    motor_inertia: float
    """Rotor inertia Jm on the motor side, kg·m²."""
    gear_ratio: float
    """Gear ratio G (motor turns per joint turn; its sign is irrelevant here)."""

    def __post_init__(self) -> None:
        if len(self.inertia) not in (3, 6):
            raise ValueError("LinkInertia.inertia needs 3 principal moments or the 6 entries "
                             "Ixx, Iyy, Izz, Ixy, Iyz, Ixz")

    @property
    def tensor(self) -> np.ndarray:
        """The 3×3 inertia tensor about the centre of mass, link frame, kg·m²."""
        xx, yy, zz, xy, yz, xz = (*self.inertia, 0.0, 0.0, 0.0)[:6]
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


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

def dh_transform(convention: str, theta: ca.SX | float, d: float, a: float,
                 alpha: float) -> ca.SX | ca.DM:
    """One link's DH transform at θ (a number or a CasADi symbol): standard
    Rz(θ)·Tz(d)·Tx(a)·Rx(α), modified Rx(α)·Tx(a)·Rz(θ)·Tz(d). cos α and sin α within 1e-15
    of 0 are 0, so that a right angle's zeros are exact."""
    ct, st = ca.cos(theta), ca.sin(theta)
    c, s = math.cos(alpha), math.sin(alpha)
    c, s = (0.0 if abs(c) < 1e-15 else c), (0.0 if abs(s) < 1e-15 else s)
    if convention == "standard":
        rows = [(ct, -st * c, st * s, a * ct), (st, ct * c, -ct * s, a * st), (0, s, c, d)]
    else:
        rows = [(ct, -st, 0, a), (st * c, ct * c, -s, -s * d), (st * s, ct * s, c, c * d)]
    return ca.vertcat(*(ca.horzcat(*cast(Any, row)) for row in rows), ca.horzcat(0, 0, 0, 1))


MIN_SEGMENT = 1e-3
"""m: the shortest link segment (shorter, it degenerates to a point: its direction, and so
the Jacobian's derivatives, are undefined)."""


@dataclass(frozen=True)
class ArmParameters:
    """Everything that defines an arm; the DH tuples have one entry per DH joint.

    Standard DH: link j's transform is Rz(θ_j) Tz(d_j) Tx(a_j) Rx(α_j), joint j turns about
    the z axis of frame j − 1 and link j's data are in frame j. Modified DH (Craig):
    Rx(α_{j−1}) Tx(a_{j−1}) Rz(θ_j) Tz(d_j), joint j turns about the z axis of frame j and
    link j's data are in frame j; `a` and `alpha` then hold a_{j−1}, α_{j−1}. The fields of
    `RUNTIME_PARAMETERS` can change at run time (FMU parameters); the rest is fixed when a
    model is built.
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
    plane: tuple[int, int] | None
    """A planar arm's base axes of x1 (horizontal) and x2 (vertical: gravity along −x2);
    None for a spatial arm (x in base coordinates, gravity along −z)."""
    shoulder: tuple[float, float, float]
    """Base-frame point of the plane's origin (the first free joint's axis), m; a spatial
    arm's is the base origin (0, 0, 0)."""
    point_frames: tuple[int, ...]
    """DH frames whose origins are the link points before the tool point: the link
    segments (capsules) run between consecutive points, the last one to the tool point."""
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
    convention: Literal["standard", "modified"] = "standard"
    """The DH convention of `d`, `a`, `alpha` (the class docstring)."""
    link_radius: tuple[float, ...] = ()
    """Radius of each link segment's capsule, m (none: 0, the paper's links are lines): a
    zone's protected radius grows by it for that link."""
    redundant_joints: tuple[int, ...] = ()
    """The joints (0-based indices of q) taken as redundant, in order: a task of m
    coordinates takes the first n − m, and the null basis of eq. (15) is built on the other
    joints' Jacobian columns (controllers/self_motion.py `null_basis`), which must position
    the tool by themselves (none: the last n − m joints)."""
    self_collision: tuple[tuple[int, int], ...] = ()
    """Pairs (i, j) of link segments (0-based, i + 1 < j) whose capsules can meet within the
    joint ranges: each pair is kept apart like a zone, by its two radii and
    robot/obstacles.py SELF_SAFETY (none: the links are not checked against each other)."""
    orientation: tuple[float, ...] = ()
    """A spatial arm's task may hold the last DH frame's orientation: R_d in the base frame,
    row by row (9 entries; none: the task is the tool point's position alone). The task
    then has m = 6 coordinates: the tool point, and φ = 2 tan(θ/2)·axis of the rotation
    from R_d to R, held at 0 (robot/model.py)."""

    def __post_init__(self) -> None:
        dh = len(self.d)
        for name in ("a", "alpha", "links", "max_torque", "joint_limits"):
            if len(getattr(self, name)) != dh:
                raise ValueError(f"ArmParameters.{name} needs {dh} entries (one per DH joint)")
        if not self.free_joints or sorted(set(self.free_joints)) != list(self.free_joints) \
                or not all(0 <= j < dh for j in self.free_joints):
            raise ValueError("ArmParameters.free_joints must be increasing DH indices")
        if not self.point_frames or len(self.link_names) != len(self.point_frames):
            raise ValueError("ArmParameters: one link_names entry per point_frames entry (one "
                             "link segment from each point)")
        if self.link_radius and (len(self.link_radius) != self.segments
                                 or not all(0 <= r < 1 for r in self.link_radius)):
            raise ValueError(f"ArmParameters.link_radius needs {self.segments} radii in [0, 1) "
                             "m, one per link segment")
        if not all(0 <= i and i + 1 < j < self.segments for i, j in self.self_collision) \
                or len(set(self.self_collision)) != len(self.self_collision):
            raise ValueError(f"ArmParameters.self_collision must be distinct pairs (i, j) of "
                             f"link segments 0..{self.segments - 1}, not adjacent (i + 1 < j)")
        if not all(0 <= k <= dh for k in self.point_frames):
            raise ValueError(f"ArmParameters.point_frames must be DH frames 0..{dh}")
        if self.tool_axis not in (0, 1, 2) or self.plane is not None and (
                len(set(self.plane)) != 2 or not set(self.plane) <= {0, 1, 2}):
            raise ValueError("ArmParameters.tool_axis and plane must be base axes 0, 1, 2 "
                             "(plane: two different ones)")
        if self.redundant_joints and (
                sorted(set(self.redundant_joints)) != sorted(self.redundant_joints)
                or not all(0 <= j < self.n for j in self.redundant_joints)
                or len(self.redundant_joints) < self.n - self.task_dimension):
            raise ValueError("ArmParameters.redundant_joints must be distinct joint indices, "
                             "at least n − m of them")
        if self.orientation:
            R = np.array(self.orientation, dtype=float)
            if R.shape != (9,) or self.plane is not None or not np.allclose(
                    R.reshape(3, 3) @ R.reshape(3, 3).T, np.eye(3), atol=1e-9) \
                    or np.linalg.det(R.reshape(3, 3)) < 0:
                raise ValueError("ArmParameters.orientation must be a rotation matrix's 9 "
                                 "entries, row by row, and only of a spatial arm")
        if self.convention not in ("standard", "modified"):
            raise ValueError("ArmParameters.convention must be 'standard' or 'modified'")
        axis_frames = [self.axis_frame(j) for j in self.free_joints]
        if not set(self.point_frames) <= set(axis_frames):
            raise ValueError("ArmParameters.point_frames must be axis frames of free joints "
                             f"({', '.join(map(str, axis_frames))}): their origins are the "
                             "FMU's joint outputs, from which the master measures clearances")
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
        """Free joints (the length of q)."""
        return len(self.free_joints)

    @property
    def spatial(self) -> bool:
        """True for an arm in 3-D (`plane` None)."""
        return self.plane is None

    @property
    def dimension(self) -> int:
        """Coordinates of a point: 2 (planar) or 3 (spatial)."""
        return 3 if self.plane is None else 2

    @property
    def task_dimension(self) -> int:
        """m: the task's coordinates, the tool point's (2 or 3) and, where the orientation
        is held, its 3."""
        return self.dimension + 3 * bool(self.orientation)

    def redundant(self) -> tuple[int, ...]:
        """The r = n − m redundant joints of this arm's task (`redundant_joints`)."""
        r = self.n - self.task_dimension
        if not self.redundant_joints:
            return tuple(range(self.task_dimension, self.n))
        return self.redundant_joints[:r]

    def target(self, x_d: Any) -> Any:  # noqa: ANN401
        """The task's desired value of a desired tool point x_d (numbers, or CasADi
        expressions; k, or k×K for K of them): x_d, and φ = 0 where the orientation is
        held."""
        if not self.orientation:
            return x_d
        if isinstance(x_d, ca.SX | ca.MX | ca.DM):
            return ca.vertcat(x_d, ca.DM.zeros(3, x_d.shape[1]))
        x_d = np.asarray(x_d, dtype=float)
        return np.concatenate([x_d, np.zeros((3, *x_d.shape[1:]))])

    @property
    def axes(self) -> tuple[int, ...]:
        """The base axes of a point's coordinates: `plane`, or all three."""
        return (0, 1, 2) if self.plane is None else self.plane

    @property
    def up(self) -> int:
        """The base axis gravity acts against: x2's for a planar arm, z for a spatial one."""
        return 2 if self.plane is None else self.plane[1]

    @property
    def gridded(self) -> bool:
        """True for a planar arm of three joints, whose self-motion (r = 1) is sampled
        exactly on a grid (robot/self_motion.py); any other arm's is planned
        (robot/planner.py)."""
        return self.plane is not None and self.n == 3

    @property
    def segments(self) -> int:
        """Link segments (capsules): one from each of `point_frames`."""
        return len(self.point_frames)

    @property
    def radii(self) -> np.ndarray:
        """Each link segment's capsule radius, m (`link_radius`, zeros when unset)."""
        return np.array(self.link_radius or (0.0,) * self.segments, dtype=float)

    @property
    def pair_names(self) -> tuple[str, ...]:
        """'<link>-<link>' of each self-collision pair (result columns, messages)."""
        return tuple(f"{self.link_names[i]}-{self.link_names[j]}"
                     for i, j in self.self_collision)

    @property
    def segment_columns(self) -> tuple[int, ...]:
        """The joint (0-based, a column of `ArmModel.frame_points`) at which each link
        segment starts: `point_frames` among the free joints' axis frames."""
        axis_frames = [self.axis_frame(j) for j in self.free_joints]
        return tuple(axis_frames.index(k) for k in self.point_frames)

    def axis_frame(self, joint: int) -> int:
        """The DH frame whose z axis DH joint `joint` (0-based) turns about: frame j − 1 in
        standard DH (0-based: `joint`), frame j in modified DH."""
        return joint + (self.convention == "modified")

    def transforms(self, theta: np.ndarray) -> list[np.ndarray]:
        """The base-frame 4×4 poses of DH frames 0..dh at the DH angles θ, with numbers."""
        frames = [np.eye(4)]
        for t, d, a, alpha in zip(theta, self.d, self.a, self.alpha, strict=True):
            frames.append(frames[-1] @ ca.DM(dh_transform(self.convention, float(t), d, a,
                                                          alpha)).full())
        return frames

    def with_(self, **changes: Any) -> ArmParameters:  # noqa: ANN401
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def runtime_vector(self) -> np.ndarray:
        """The `p` argument of every `ArmModel` function: `RUNTIME_PARAMETERS` in order."""
        return np.array([float(getattr(self, p.field)) for p in RUNTIME_PARAMETERS])

    def segment_lengths(self) -> np.ndarray:
        """Length of each link segment, m (fixed for the presets: a planar arm's joints turn
        about the plane's normal, a spatial preset's segments end on joint axes), from the
        DH chain at θ = 0 with numbers, so that a config is checked without building the
        model."""
        frames = self.transforms(np.zeros(len(self.d)))
        tool = frames[-1][:3, 3] + self.tool_length * frames[-1][:3, self.tool_axis]
        points = np.array([*(frames[k][:3, 3] for k in self.point_frames), tool])
        return np.linalg.norm(np.diff(points[:, list(self.axes)], axis=0), axis=1)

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
