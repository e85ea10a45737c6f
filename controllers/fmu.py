"""A controller FMU from anywhere in the loop: ``controller.type = "fmu"``.

``controller.fmu = PATH`` names an FMI 2.0 Co-Simulation FMU with inputs q[i], qd[i] and
outputs tau[i] (i = 1..n); its other Real outputs become the run's diagnostics. An FMU that
`selfmotion export` wrote is one (docs/fmu.md); the master steps it to the time of each
communication point, sets its inputs and reads τ (cosim/components.py `FMUController`).
What an exported FMU has compiled in of its task (its constants: the gains, the
half-circle, the zones) must be the config's: the master judges the run against the config.
"""

from __future__ import annotations

from pathlib import Path

from selfmotion.controllers.base import Controller
from selfmotion.controllers.registry import Context, ControllerType
from selfmotion.fmu.controller import task_constants


def _build(c: Context) -> Controller:
    from selfmotion.cosim.components import FMUController  # the master's FMI side

    controller = FMUController(Path(c.gains.fmu), "controller.fmu", c.model.n)
    r = c.reference
    controller.check_task(task_constants(c.gains.kp, c.gains.damping, r.radius, r.center,
                                         r.duration, c.circles))
    return controller


CONTROLLER = ControllerType(
    "fmu", "a controller FMU (FMI 2.0 Co-Simulation, inputs q and qd, outputs tau) at "
    "controller.fmu", _build, order=50, external=True,
)
