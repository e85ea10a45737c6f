"""Co-simulation components: the plant FMU, its linearisation, and a controller law."""

from __future__ import annotations

from ctypes import c_double, c_uint

import numpy as np

from selfmotion.controllers.base import Controller
from selfmotion.fmu import contract
from selfmotion.fmu.files import FMUError, FMUFiles
from selfmotion.fmu.fmi import FMILog, binding


class _Opened:
    """An instantiated and initialised FMU with its value references."""

    def __init__(self, files: FMUFiles, kind: str, name: str,
                 parameters: dict[str, float | bool], start: dict[str, float]) -> None:
        self.vr, self.types, self.version = files.vr, files.types, files.version
        self.binding = b = binding(files.version)
        self.log = FMILog()
        self.fmu = b.open(kind, files.guid, files.unzipped, files.identifier, name, self.log)

        def values() -> None:
            for key, value in {**parameters, **start}.items():
                b.set_value(self.fmu, self.vr[key], value, self.types[key] == "Boolean")

        try:
            b.initialize(self.fmu, 0.0, values)
        except Exception as e:
            raise FMUError(f"initialising {files.path}: {e}: {self.log.last()}") from e

    def close(self) -> None:
        self.fmu.freeInstance()


class PlantFMU:
    """The plant FMU (Co-Simulation) through fmpy, with fixed value-reference arrays.

    outputs() = the values of fmu/contract.py `plant_outputs(n, k)`: [q (n), q̇ (n), x (k),
    joint points (k·n)].
    """

    def __init__(self, files: FMUFiles, parameters: dict[str, float | bool],
                 q0: np.ndarray) -> None:
        n = files.n
        start = dict(zip(contract.starts(n), np.concatenate([q0, np.zeros(n)]), strict=True))
        self._opened = _Opened(files, "cs", "plant", parameters, start)
        o = self._opened
        self.fmu, self.binding = o.fmu, o.binding
        names_in, names_out = contract.tau(n), contract.plant_outputs(n, files.dimension)
        self.input_vr = (c_uint * len(names_in))(*[o.vr[name] for name in names_in])
        self.output_vr = (c_uint * len(names_out))(*[o.vr[name] for name in names_out])
        self.input_buffer = (c_double * len(names_in))()
        self.output_buffer = (c_double * len(names_out))()
        self._set_inputs = o.binding.setter(o.fmu, self.input_vr, self.input_buffer)
        self._get_outputs = o.binding.getter(o.fmu, self.output_vr, self.output_buffer)
        self._do_step = o.binding.stepper(o.fmu)
        self._u = np.ctypeslib.as_array(self.input_buffer)
        self._y = np.ctypeslib.as_array(self.output_buffer)

    def failure(self, what: str, status: int) -> FMUError:
        """The error of a call (`what` it did) that returned `status`, with the FMU's log."""
        return FMUError(f"{what} returned status {status}: {self._opened.log.last()}")

    def set_inputs(self, u: np.ndarray) -> None:
        self._u[:] = u
        status = self._set_inputs()
        if status > 1:
            raise self.failure("setting the inputs", status)

    def step(self, t: float, h: float) -> None:
        status = self._do_step(t, h)
        if status > 1:  # the message is built only when needed: this is the per-step path
            raise self.failure(f"the step at t = {t:.6g} s", status)

    def outputs(self) -> np.ndarray:
        status = self._get_outputs()
        if status > 1:
            raise self.failure("getting the outputs", status)
        return self._y

    def close(self) -> None:
        self._opened.close()


class PlantLinearisation:
    """∂ẋ/∂x and ∂ẋ/∂τ of the plant FMU (Model Exchange, fmi2GetDirectionalDerivative),
    one column per call on preallocated buffers."""

    def __init__(self, files: FMUFiles, parameters: dict[str, float | bool]) -> None:
        self._opened = _Opened(files, "me", "linearisation", parameters, {})
        o = self._opened
        o.fmu.enterContinuousTimeMode()
        n = files.n
        self.nx, self.nu = 2 * n, n
        unknowns = (c_uint * self.nx)(*[o.vr[name] for name in contract.derivatives(n)])
        self._knowns = [o.vr[name] for name in (*contract.states(n), *contract.tau(n))]
        self._x, self._u = (c_double * self.nx)(), (c_double * self.nu)()
        self._column = (c_double * self.nx)()
        self._set_states = o.binding.state_setter(o.fmu)
        self._set_inputs = o.binding.setter(
            o.fmu, (c_uint * self.nu)(*[o.vr[name] for name in contract.tau(n)]), self._u)
        self._derivative = o.binding.directional(o.fmu, unknowns, self._column)

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise FMUError(f"{what} returned status {status}: {self._opened.log.last()}")

    def __call__(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (N×2n×2n) and B (N×2n×n) at the states X (N×2n) and torques U (N×n)."""
        nx, nu = self.nx, self.nu
        jac = np.empty((len(X), nx, nx + nu))
        column = np.ctypeslib.as_array(self._column)
        x, u = np.ctypeslib.as_array(self._x), np.ctypeslib.as_array(self._u)
        for i in range(len(X)):
            x[:], u[:] = X[i], U[i]
            self._check(self._set_states(self._x, nx), "setting the continuous states")
            self._check(self._set_inputs(), "setting the inputs")
            for j, known in enumerate(self._knowns):
                self._check(self._derivative(known), "the directional derivative")
                jac[i, :, j] = column
        return jac[:, :, :nx], jac[:, :, nx:]

    def close(self) -> None:
        self._opened.close()


class ControllerComponent:
    """A controller law as a component: inputs [q, q̇, …] with the time of their sample,
    output τ of those inputs at that time.

    The torque is evaluated when it is read, from the latest inputs and their time: under
    Gauss-Seidel coupling those of the same communication point, under Jacobi those of the
    previous one (then x_d is that of the previous point too: the law sees a consistent
    sample, one step old). The law reads `self.time` and `self.inputs` and writes `torque`
    and `diagnostics` in place (`Controller.bind`): nothing is allocated per step.
    """

    def __init__(self, controller: Controller, n: int, t0: float = 0.0) -> None:
        self.controller = controller
        controller.reset()
        self.time = np.array([t0])
        self.inputs = np.zeros(2 * n)
        self.evaluate, self.torque, self.diagnostics = controller.bind(
            self.time, self.inputs[:n], self.inputs[n:])
        """The law's call: an `Evaluator` for a compiled law (cosim/loop/compiled_loop.py)."""

    def set_inputs(self, u: np.ndarray, t: float) -> None:
        """The plant's outputs sampled at time t (the first 2n: q, q̇)."""
        self.inputs[:] = u[:len(self.inputs)]
        self.time[0] = t

    def outputs(self) -> np.ndarray:
        self.evaluate()
        return self.torque
