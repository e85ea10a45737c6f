"""A controller FMU from anywhere in the loop: ``controller.type = "fmu"``.

``controller.fmu = PATH`` names an FMI 2.0 Co-Simulation FMU with inputs q[i], qd[i] and
outputs tau[i] (i = 1..n); its other Real outputs become the run's diagnostics. An FMU that
`selfmotion export` wrote is one (docs/fmu.md); the master steps it to the time of each
communication point, sets its inputs and reads τ (cosim/components.py `FMUController`).
"""

from __future__ import annotations

from pathlib import Path

from selfmotion.controllers.base import Controller
from selfmotion.controllers.registry import Context, ControllerType


def _build(c: Context) -> Controller:
    from selfmotion.cosim.components import FMUController  # the master's FMI side

    return FMUController(Path(c.gains.fmu), "controller.fmu", c.model.n)


CONTROLLER = ControllerType(
    "fmu", "a controller FMU (FMI 2.0 Co-Simulation, inputs q and qd, outputs tau) at "
    "controller.fmu", _build, order=50, external=True,
)
