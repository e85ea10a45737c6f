"""A controller FMU from anywhere in the loop: ``controller.type = "fmu"``.

``controller_fmu.path = PATH`` names an FMI 2.0 or 3.0 Co-Simulation FMU with inputs q[i],
qd[i] and outputs tau[i] (i = 1..n; fmu/contract.py); its other Real outputs become the
run's diagnostics. An FMU that `selfmotion export` wrote is one (docs/fmu.md);
`FMUController` steps it to the time of each communication point, sets its inputs and
reads τ (its files and instances: fmu/files.py). Its parameters named as the task's
numbers are (cosim/run/parameters.py: `controller.kp`, `obstacles[1].center[1]`, …) are set
to the config's values, so the loop is the config's, which the master judges it against;
the number of zones an exported FMU was built for cannot change.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from selfmotion.controllers.base import Controller, central_difference_gains
from selfmotion.controllers.registry import Context, ControllerType
from selfmotion.controllers.settings import check_path, file_path, require
from selfmotion.fmu.files import ControllerFiles, ControllerInstance, FMUFileError
from selfmotion.robot.parameters import ArmParameters


class FMUController:
    """A controller FMU as the master's `Controller` (controller.type = "fmu"): τ(t, q, q̇)
    is the FMU's outputs at time t after its inputs are set to q, q̇.

    `controls_self_motion` comes from the FMU's selfmotion annotation (an FMU of this
    package's `export`); an FMU from elsewhere is taken to control it (the stability check
    then judges every mode). `gains` are its directional derivatives if it provides them,
    else central differences (`linearisation` says which)."""

    def __init__(self, path: Path, key: str, n: int,
                 parameters: dict[str, float] | None = None) -> None:
        self.files = ControllerFiles(path, key, n)
        annotation = self.files.annotation
        task = parameters or {}
        if annotation is not None:
            self._check_task(task)
        self.parameters = {name: task[name] for name in self.files.parameters if name in task}
        """The FMU's parameters set from the config (by name)."""
        self.controls_self_motion = annotation.controls_self_motion if annotation else True
        self.exported_from = annotation.controller if annotation else None
        """The controller this package exported the FMU from (its figures and events)."""
        self.diagnostic_names = self.files.diagnostic_names
        self.linearisation = "directional derivatives" if self.files.directional \
            else "finite differences"
        self._main = ControllerInstance(self.files, "controller", {
            self.files.parameters[name]: value for name, value in self.parameters.items()})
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

    def _check_task(self, task: dict[str, float]) -> None:
        """FMUFileError unless this package's FMU reads the config's task: its zones'
        parameters (their number is compiled in) those of the config."""
        where = f"controller_fmu.path = {str(self.files.path)!r}"
        if not self.files.parameters:
            raise FMUFileError(f"{where}: exported by an earlier selfmotion, its task compiled "
                              "in as constants: export it again (its task is now parameters)")

        def zones(names: Iterable[str]) -> set[str]:  # obstacles[k] and virtual_obstacle
            return {name.split(".")[0] for name in names
                    if name.startswith(("obstacles[", "virtual_obstacle."))}

        theirs, ours = zones(self.files.parameters), zones(task)
        if theirs and theirs != ours:  # (a law that reads no zone takes any)
            raise FMUFileError(f"{where}: exported for the zones {', '.join(sorted(theirs))}; "
                              f"the config has {', '.join(sorted(ours)) or 'none'}: the "
                              "number of zones is compiled in (export it again with this "
                              "config)")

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
    return FMUController(Path(c.settings.path), "controller_fmu.path", c.model.n,
                         c.parameters)


CONTROLLER = ControllerType(
    "fmu", "a controller FMU (FMI 2.0 or 3.0 Co-Simulation, inputs q and qd, outputs tau) "
    "at controller_fmu.path", _build, order=50, section="controller_fmu",
    settings=FMUControllerSettings, formerly={"fmu": "path"}, check=_check,
    files=lambda s: () if s.path is None else (s.path,), external=True,
)
