"""Computed torque in task space with the pseudo-inverse, eqs. (7)–(8).

τ = A(q) J⁺ (w − J̇q̇) + Q(q, q̇),  w = ẍ_d + Kv (ẋ_d − ẋ) + Kp (x_d − x),
J⁺ = Jᵀ (J Jᵀ)⁻¹. The law uses the controller's own model, which may differ from the
plant's. It does not act on the self-motion: the null space of J is left to itself.
"""

from __future__ import annotations

import casadi as ca

from selfmotion.controllers.law import CompiledLaw, Reference, TaskSpace
from selfmotion.controllers.law_fmu import export_law
from selfmotion.controllers.registry import ControllerType
from selfmotion.controllers.tunable import Tunables
from selfmotion.robot import ArmModel


def pseudo_inverse(J: ca.SX) -> ca.SX:
    """J⁺ = Jᵀ (J Jᵀ)⁻¹, eq. (8)."""
    return J.T @ ca.inv(J @ J.T)


class PseudoInverse(CompiledLaw):
    controls_self_motion = False

    def __init__(self, model: ArmModel, reference: Reference, kp: float, kv: float) -> None:
        self.model, self.tunables = model, Tunables()
        self.kp = self.tunables.scalar("controller.kp", kp)
        self.kv = self.tunables.scalar("controller.kv", kv)
        super().__init__("pinv_law", model.params, reference)

    def build(self) -> ca.Function:
        task = TaskSpace(self.model)
        qdd = pseudo_inverse(task.J) @ (task.w(self.kp, self.kv) - task.jdot_qdot)
        return task.function("pinv_law", self.tunables.symbol, task.torque(qdd))


CONTROLLER = ControllerType(
    "pseudo-inverse", "computed torque with the pseudo-inverse, eqs. (7)-(8)",
    lambda c: PseudoInverse(c.model, c.reference, c.gains.kp, c.gains.damping),
    order=1, export=export_law,
)
