"""The PUMA 560 with θ1, θ4, θ6 locked, as a CasADi symbolic model.

`ArmParameters` holds the published numbers; `ArmModel` turns them into CasADi
functions (kinematics, Jacobian, dynamics, link geometry) that the FMU and the
controllers share.
"""

from selfmotion.robot.model import RUNTIME_PARAMETERS, ArmModel
from selfmotion.robot.parameters import ArmParameters, LinkInertia

__all__ = ["ArmModel", "ArmParameters", "LinkInertia", "RUNTIME_PARAMETERS"]
