"""A controller FMU from anywhere in the loop: ``controller.type = "fmu"``.

``controller_fmu.path = PATH`` names an FMI 2.0 or 3.0 Co-Simulation FMU with inputs q[i],
qd[i] and outputs tau[i] (i = 1..n; fmu/contract.py); its other Real outputs become the
run's diagnostics. An FMU that `selfmotion export` wrote is one (docs/fmu.md);
`FMUController` steps it to the time of each communication point, sets its inputs and
reads τ (its files and instances: fmu/files.py). What an exported FMU has compiled in of
its task (its constants: the gains, the half-circle, the zones) must be the config's: the
master judges the run against the config.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from selfmotion.controllers.base import Controller, central_difference_gains
from selfmotion.controllers.registry import Context, ControllerType
from selfmotion.controllers.settings import check_path, file_path, require
from selfmotion.fmu.controller import Constant, task_constants
from selfmotion.fmu.files import ControllerFiles, ControllerInstance, FMUFileError
from selfmotion.robot.parameters import ArmParameters


class FMUController:
    """A controller FMU as the master's `Controller` (controller.type = "fmu"): τ(t, q, q̇)
    is the FMU's outputs at time t after its inputs are set to q, q̇.

    `controls_self_motion` comes from the FMU's selfmotion annotation (an FMU of this
    package's `export`); an FMU from elsewhere is taken to control it (the stability check
    then judges every mode). `gains` are its directional derivatives if it provides them,
    else central differences (`linearisation` says which)."""

    def __init__(self, path: Path, key: str, n: int) -> None:
        self.files = ControllerFiles(path, key, n)
        annotation = self.files.annotation
        self.controls_self_motion = annotation.controls_self_motion if annotation else True
        self.exported_from = annotation.controller if annotation else None
        """The controller this package exported the FMU from (its figures and events)."""
        self.diagnostic_names = self.files.diagnostic_names
        self.linearisation = "directional derivatives" if self.files.directional \
            else "finite differences"
        self._main = ControllerInstance(self.files, "controller")
        weakref.finalize(self, self._main.close)
        self._tau = self._main.outputs[:n]
        self._diagnostics = self._main.outputs[n:]

    def _sample(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        """The FMU brought to t, its inputs set to q, q̇ and its outputs read."""
        n, main = self.files.n, self._main
        main.at(t)
        main.inputs[:n], main.inputs[n:] = q, qd
        main.evaluate()

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        self._sample(float(t), q, qd)
        return self._tau.copy()

    def torques(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ at M points (times in any order), the FMU reset before and after (as the QP
        resets: an FMU may remember, and may allow one instance at a time)."""
        self.reset()
        tau = np.empty((len(t), self.files.n))
        for i in range(len(t)):
            tau[i] = self.torque(float(t[i]), q[i], qd[i])
        self.reset()
        return tau

    def gains(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """∂τ/∂[q, q̇] at N points (N×n×2n): the FMU's directional derivatives, or central
        differences of `torques`."""
        if not self.files.directional:
            return central_difference_gains(self.torques, t, X)
        n, main = self.files.n, self._main
        K = np.empty((len(t), n, 2 * n))
        self.reset()
        for i in range(len(t)):
            main.at(float(t[i]))
            main.inputs[:] = X[i]
            main.evaluate()
            for j, known in enumerate(self.files.input_vr):
                K[i, :, j] = main.derivative(known)
        self.reset()
        return K

    def check_task(self, expected: tuple[Constant, ...]) -> None:
        """FMUFileError unless the FMU's constants (if it lists any) are `expected`: the
        config's gains, half-circle and zones, against which the run is judged."""
        have = self.files.constants
        if not have:
            return
        where = f"controller_fmu.path = {str(self.files.path)!r}"
        zones = {c.name.split(".")[1] for c in expected if c.name.startswith("zone.")}
        theirs = {name.split(".")[1] for name in have if name.startswith("zone.")}
        if zones != theirs:
            raise FMUFileError(f"{where}: exported with the zones {', '.join(sorted(theirs))}; "
                              f"the config has {', '.join(sorted(zones))}: what the FMU has "
                              "compiled in cannot change (export it again with this config)")
        for c in expected:
            value = have.get(c.name)
            if value is not None and not math.isclose(value, c.value, rel_tol=1e-12,
                                                      abs_tol=1e-15):
                raise FMUFileError(f"{where}: exported with {c.name} = {value:.12g}; the config "
                                  f"has {c.value:.12g}: what the FMU has compiled in cannot "
                                  "change (export it again with this config)")

    def diagnostics(self) -> np.ndarray:
        return self._diagnostics

    def figures(self) -> dict[str, str | None]:
        """For the summary: which FMU, exported from what, linearised how."""
        return {"controller_fmu": str(self.files.path), "controller_fmu_exported_from":
                self.exported_from, "controller_linearisation": self.linearisation}

    def reset(self) -> None:
        self._main.restart()

    def bind(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray
             ) -> tuple[Callable[[], None], np.ndarray, np.ndarray]:
        def step() -> None:
            self._sample(float(t[0]), q, qd)

        return step, self._tau, self._diagnostics


@dataclass(frozen=True)
class FMUControllerSettings:
    """[controller_fmu]: the controller FMU that ``controller.type = "fmu"`` runs."""

    path: str | None = file_path(None)
    """The FMU file (FMI 2.0 or 3.0 Co-Simulation; docs/fmu.md)."""

    def __post_init__(self) -> None:
        if self.path is not None:
            check_path(self.path, "path")


def _check(settings: FMUControllerSettings, arm: ArmParameters, configured: bool) -> None:
    require(not configured or settings.path is not None, "path",
            'the controller FMU\'s path is needed with controller.type = "fmu"')
    require(configured or settings.path is None, "path",
            'is set, but controller.type is not "fmu": set type = "fmu" to use the FMU')


def _build(c: Context) -> Controller:
    controller = FMUController(Path(c.settings.path), "controller_fmu.path", c.model.n)
    r = c.reference
    controller.check_task(task_constants(c.gains.kp, c.gains.damping, r.radius, r.center,
                                         r.duration, c.circles))
    return controller


CONTROLLER = ControllerType(
    "fmu", "a controller FMU (FMI 2.0 or 3.0 Co-Simulation, inputs q and qd, outputs tau) "
    "at controller_fmu.path", _build, order=50, section="controller_fmu",
    settings=FMUControllerSettings, formerly={"fmu": "path"}, check=_check,
    files=lambda s: () if s.path is None else (s.path,), external=True,
)
