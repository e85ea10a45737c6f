"""The arms that selfmotion ships: `PRESETS[name]` (docs/robots.md gives their data).

- ``puma560``: the paper's arm, a PUMA 560 with θ1, θ4, θ6 locked: a planar 3R arm. The
  values are those of Corke's Robotics Toolbox `models.DH.Puma560`, from B. Armstrong,
  O. Khatib, J. Burdick, "The explicit dynamic model and inertial parameters of the PUMA 560
  arm", ICRA 1986, and P. Corke, B. Armstrong-Hélouvry, "A search for consensus among model
  parameters reported for the PUMA 560 robot", ICRA 1994.
- ``planar-4r`` and ``planar-7r``: planar arms in a vertical plane (θ = q, all joints free),
  built from aluminium tubes and joint actuators (`tube_link`); 7R is the usual
  hyper-redundant benchmark.
- ``puma560-6``: the whole PUMA 560 in 3-D, the same data, θ = q (the toolbox's coordinates).
- ``panda``: the Franka Emika Panda in 3-D (modified DH), θ = q.

A new preset is one entry here (and an example and a test).
"""

from __future__ import annotations

import math

import numpy as np

from selfmotion.robot.parameters import ArmParameters, LinkInertia

PUMA560_6 = ArmParameters(
    name="puma560-6",
    model_identifier="Puma560",
    description="PUMA 560, all six joints, in 3-D: with a tool point task, three redundant "
                "degrees of freedom (selfmotion)",
    # Standard DH, as Robotics Toolbox's `models.DH.Puma560` has it.
    d=(0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0),
    a=(0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
    alpha=(math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0),
    links=(
        LinkInertia(0.0, (0.0, 0.0, 0.0), (0.0, 0.35, 0.0), 200e-6, -62.6111),
        LinkInertia(17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539), 200e-6, 107.815),
        LinkInertia(4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0125), 200e-6, -53.7063),
        LinkInertia(0.82, (0.0, 0.019, 0.0), (1.8e-3, 1.3e-3, 1.8e-3), 33e-6, 76.0364),
        LinkInertia(0.34, (0.0, 0.0, 0.0), (0.3e-3, 0.4e-3, 0.3e-3), 33e-6, 71.923),
        LinkInertia(0.09, (0.0, 0.0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3), 33e-6, 76.686),
    ),
    free_joints=tuple(range(6)),
    joint_sign=1.0,
    plane=None,
    shoulder=(0.0, 0.0, 0.0),
    # The shoulder (frame 1), the elbow (2), the wrist centre (4): the planar preset's links.
    point_frames=(1, 2, 4),
    tool_axis=2,
    link_names=("upper_arm", "forearm", "hand"),
    # Armstrong, Khatib & Burdick 1986, Table 7.
    max_torque=(97.6, 186.4, 89.4, 24.2, 20.1, 21.3),
    # Corke's Robotics Toolbox `Puma560.qlim`.
    joint_limits=tuple((math.radians(lo), math.radians(hi)) for lo, hi in (
        (-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266))),
    tool_length=0.20,
    link_radius=(0.08, 0.06, 0.03),
)
"""The whole PUMA 560 in 3-D, θ = q (the toolbox's coordinates)."""

PUMA560 = PUMA560_6.with_(
    name="puma560",
    model_identifier="Puma560Planar",
    description="PUMA 560 with theta1, theta4, theta6 locked: a planar 3R arm with one "
                "redundant degree of freedom (selfmotion)",
    free_joints=(1, 2, 4),
    joint_sign=-1.0,
    plane=(0, 2),
    shoulder=(0.0, 0.0, 0.67183),
    link_radius=(),  # the paper's links are lines
)
"""The paper's arm: the whole PUMA 560 with θ1, θ4, θ6 locked at 0 and q = −(θ2, θ3, θ5),
in the base x–z plane from the shoulder."""

PANDA = ArmParameters(
    name="panda",
    model_identifier="Panda",
    description="Franka Emika Panda, 7 joints in 3-D: four redundant degrees of freedom with "
                "a tool point task, one with its orientation held (selfmotion)",
    convention="modified",
    # Modified DH (a_{j-1}, alpha_{j-1}, d_j) from Franka's documentation, as Robotics
    # Toolbox's `models.DH.Panda` has it; inertial data from C. Gaz, M. Cognetti, A. Oliva,
    # P. Robuffo Giordano, A. De Luca, "Dynamic identification of the Franka Emika Panda
    # robot with retrieval of feasible parameters using penalty-based optimization", IEEE
    # RA-L 4(4), 2019, through the same model (no motor data: Jm = 0).
    d=(0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.107),
    a=(0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088),
    alpha=(0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2,
           math.pi / 2),
    links=tuple(LinkInertia(m, r, inertia, 0.0, 1.0) for m, r, inertia in (
        (4.970684, (3.875e-3, 2.081e-3, 0.0),
         (0.70337, 0.70661, 0.009117, -0.000139, 0.019169, 0.006772)),
        (0.646926, (-3.141e-3, -0.02872, 3.495e-3),
         (0.007962, 0.02811, 0.025995, -0.003925, 0.000704, 0.010254)),
        (3.228604, (0.027518, 0.039252, -0.066502),
         (0.037242, 0.036155, 0.01083, -0.004761, -0.012805, -0.011396)),
        (3.587895, (-0.05317, 0.104419, 0.027454),
         (0.025853, 0.019552, 0.028323, 0.007796, 0.008641, -0.001332)),
        (1.225946, (-0.011953, 0.041065, -0.038437),
         (0.035549, 0.029474, 0.008627, -0.002117, 0.000229, -0.004037)),
        (1.666555, (0.060149, -0.014117, -0.010517),
         (0.001964, 0.004354, 0.005433, 0.000109, 0.000341, -0.001158)),
        (0.735522, (0.010517, -0.004252, -0.045403),
         (0.012516, 0.010027, 0.004815, -0.000428, -0.000741, -0.001196)),
    )),
    free_joints=tuple(range(7)),
    joint_sign=1.0,
    plane=None,
    shoulder=(0.0, 0.0, 0.0),
    # The shoulder (frame 1), the elbow (3, 4), the wrist (5), the flange (7).
    point_frames=(1, 3, 4, 5, 7),
    tool_axis=2,
    link_names=("upper_arm", "elbow", "forearm", "wrist", "hand"),
    # Franka's datasheet: 87 N·m on joints 1–4, 12 N·m on 5–7; ranges as Robotics Toolbox.
    max_torque=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
    joint_limits=((-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                  (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)),
    # Franka Hand: its tool centre point 0.1034 m beyond the flange (the toolbox: 0.103).
    tool_length=0.103,
    link_radius=(0.06, 0.06, 0.06, 0.05, 0.04),
    # The capsules that can meet within the ranges (tests/test_self_collision.py samples
    # them): the upper arm with the wrist and with the hand, the forearm with the hand. The
    # upper arm and the forearm overlap by 38 mm at the elbow in every configuration (the
    # elbow's offset, 0.0825 m, is shorter than their radii): a joint, not a collision.
    self_collision=((0, 3), (0, 4), (2, 4)),
    # Joint 3 swings the elbow about the shoulder–wrist line (the usual redundancy of a
    # 7-joint arm), the wrist's joints leave the tool point nearly where it is: joints 1, 2,
    # 4 position it by themselves, 1, 2, 4, 5, 6, 7 position and orient it.
    redundant_joints=(2, 4, 5, 6),
)

TUBE_DENSITY = 2700.0 * 2 * math.pi * 0.030 * 0.003
"""kg/m: an aluminium tube (2700 kg/m³) of 30 mm radius and 3 mm wall: 1.53 kg/m."""
TUBE_RADIUS = 0.030
"""m."""


def tube_link(length: float, distal_mass: float, motor_inertia: float,
              gear_ratio: float = 100.0) -> LinkInertia:
    """A link of standard DH (frame at its distal end, x along it): a uniform tube of
    `length` m with a point mass of `distal_mass` kg at its end (the next joint's actuator
    or the tool flange). COM and principal moments about it, by the parallel-axis theorem."""
    tube = TUBE_DENSITY * length
    mass = tube + distal_mass
    com_x = -0.5 * length * tube / mass  # tube centred at −a/2, the point mass at 0
    # about the COM: the tube (thin wall: I_axial = m r², I_transverse = m(a²/12 + r²/2)) and
    # the point mass, each shifted along x.
    shift = tube * (com_x + 0.5 * length) ** 2 + distal_mass * com_x ** 2
    transverse = tube * (length ** 2 / 12 + TUBE_RADIUS ** 2 / 2) + shift
    return LinkInertia(mass, (com_x, 0.0, 0.0), (tube * TUBE_RADIUS ** 2, transverse, transverse),
                       motor_inertia, gear_ratio)


def planar(name: str, identifier: str, lengths: tuple[float, ...],
           distal_masses: tuple[float, ...], motor_inertias: tuple[float, ...],
           max_torque: tuple[float, ...], limit_deg: float = 160.0) -> ArmParameters:
    """An nR arm in the base's x–y plane (DH: d = 0, α = 0), gravity along −y, θ = q."""
    n = len(lengths)
    return ArmParameters(
        name=name,
        model_identifier=identifier,
        description=f"planar {n}R arm in a vertical plane, {n - 2} redundant degrees of "
                    "freedom (selfmotion)",
        d=(0.0,) * n,
        a=tuple(lengths),
        alpha=(0.0,) * n,
        links=tuple(tube_link(a, m, jm) for a, m, jm in
                    zip(lengths, distal_masses, motor_inertias, strict=True)),
        free_joints=tuple(range(n)),
        joint_sign=1.0,
        plane=(0, 1),
        shoulder=(0.0, 0.0, 0.0),
        point_frames=tuple(range(n)),
        tool_axis=0,
        link_names=tuple(f"link{i + 1}" for i in range(n)),
        max_torque=tuple(max_torque),
        joint_limits=((-math.radians(limit_deg), math.radians(limit_deg)),) * n,
    )


PLANAR_4R = planar(
    "planar-4r", "Planar4R", lengths=(0.35, 0.30, 0.20, 0.15),
    distal_masses=(1.5, 1.0, 0.6, 0.3), motor_inertias=(20e-6, 12e-6, 8e-6, 5e-6),
    max_torque=(80.0, 40.0, 15.0, 5.0),
)
PLANAR_7R = planar(
    "planar-7r", "Planar7R", lengths=(0.15,) * 7,
    distal_masses=(0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.2),
    motor_inertias=(12e-6, 10e-6, 8e-6, 7e-6, 6e-6, 5e-6, 4e-6),
    max_torque=(80.0, 60.0, 40.0, 25.0, 15.0, 8.0, 3.0),
)

PRESETS: dict[str, ArmParameters] = {p.name: p for p in (PUMA560, PLANAR_4R, PLANAR_7R,
                                                          PUMA560_6, PANDA)}
"""Every shipped arm by name."""


def preset(name: str) -> ArmParameters:
    """The arm called `name`; ValueError naming the presets otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown robot preset {name!r}; one of {', '.join(PRESETS)}") \
            from None


def static_torques(params: ArmParameters) -> np.ndarray:
    """|τ| that holds the arm at q = 0 against gravity, N·m: for the planar arms straight
    out horizontally, their worst static load (docs/robots.md compares it with the torque
    limits); for the PUMA, whose forearm points up at q = 0, not the worst."""
    from selfmotion.robot.model import ArmModel

    model = ArmModel(params)
    q = np.zeros(params.n)
    return np.abs(model.gravity_torque(q, params.runtime_vector()).full().ravel())
