"""Planar arms as CasADi symbolic models.

`ArmParameters` describes an arm (a DH table, its free joints, its plane, its runtime
parameters); `PRESETS` holds the shipped arms (the paper's PUMA 560 with θ1, θ4, θ6 locked,
planar 4R and 7R arms); `ArmModel` turns one into CasADi functions (kinematics, Jacobian,
dynamics, link geometry) that the FMU and the controllers share.
"""

from selfmotion.robot.model import ArmModel
from selfmotion.robot.parameters import RUNTIME_PARAMETERS, ArmParameters, LinkInertia
from selfmotion.robot.presets import PRESETS, PUMA560, preset

__all__ = ["PRESETS", "PUMA560", "RUNTIME_PARAMETERS", "ArmModel", "ArmParameters",
           "LinkInertia", "preset"]
