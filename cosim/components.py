"""Co-simulation components: the plant FMU, its linearisation, and a controller law."""

from __future__ import annotations

import math
import os
import shutil
import weakref
import zipfile
from collections.abc import Callable
from ctypes import c_double, c_uint
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
from fmpy import extract, platform, platform_tuple, read_model_description, sharedLibraryExtension

from selfmotion.controllers.base import Controller
from selfmotion.cosim.config import ConfigError
from selfmotion.cosim.fmi import (
    VERSIONS,
    FMILog,
    directional,
    getter,
    initialize,
    open_fmu,
    reset,
    set_value,
    setter,
    state_setter,
    stepper,
)
from selfmotion.fmu.controller import Constant, read_annotation
from selfmotion.fmu.variables import output_points


def states(n: int) -> list[str]:
    """The plant FMU's states of an n-joint arm (docs/fmu.md): q[1..n], qd[1..n]."""
    return [f"{base}[{i + 1}]" for base in ("q", "qd") for i in range(n)]


def outputs(n: int) -> list[str]:
    """What the master reads from the plant each step: the states, then the FMU's point
    outputs in their order (fmu/variables.py `output_points`: the tool point x, then the
    joints' positions joint[i].x[j], the link segments' ends)."""
    return [*states(n), *(name for name, _, _ in output_points(n))]


def inputs(n: int) -> list[str]:
    """The plant FMU's inputs: tau[1..n]."""
    return [f"tau[{i + 1}]" for i in range(n)]


def joints_of(names: set[str]) -> int:
    """n of a plant FMU with these variables: its number of tau[i] inputs."""
    n = 0
    while f"tau[{n + 1}]" in names:
        n += 1
    return n


class FMUError(RuntimeError):
    """An FMI call returned an error; the message carries what the FMU logged."""


def _fmi_version(path: Path, where: str) -> str:
    """The fmiVersion of the FMU's modelDescription.xml; ConfigError if it has none."""
    try:
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    except KeyError:
        raise ConfigError(f"{where}: not an FMU (no modelDescription.xml)") from None
    except (ElementTree.ParseError, zipfile.BadZipFile, OSError) as e:
        raise ConfigError(f"{where}: not an FMU (modelDescription.xml: {e})") from None
    return root.get("fmiVersion", "(no fmiVersion)")


def _read_fmu(path: Path, where: str, what: str) -> tuple[str, Any]:
    """The FMI version and fmpy's model description of the FMU file at `path`; ConfigError
    (`where`: the config key and path) if it is none, or of a version the master does not
    run (`what` names what it is for)."""
    if path.is_dir():
        raise ConfigError(f"{where}: a folder, not an FMU file")
    if not path.exists():
        raise ConfigError(f"{where}: no such file")
    if not zipfile.is_zipfile(path):
        raise ConfigError(f"{where}: not an FMU (not a zip archive)")
    version = _fmi_version(path, where)
    if version not in VERSIONS:
        raise ConfigError(f"{where}: an FMI {version} FMU; {what} must be FMI 2.0 or 3.0")
    try:
        return version, read_model_description(str(path), validate=False)
    except Exception as e:  # noqa: BLE001 - whatever fmpy finds wrong with the archive
        raise ConfigError(f"{where}: not an FMU: not a valid FMI {version} model description "
                          f"({type(e).__name__}: {e})") from None


def _extracted(owner: object, path: Path) -> str:
    """The FMU at `path` extracted into a temporary folder removed with `owner`."""
    folder = extract(str(path))
    weakref.finalize(owner, shutil.rmtree, folder, True)
    return folder


class FMUFiles:
    """An FMU extracted once, with what its model description says; removed at exit.

    Raises ConfigError, naming `key` (the config key the path came from), when the file is
    not an FMU, not an FMI 2.0 or 3.0 plant FMU of an arm of `n` joints (the variables of
    `outputs` and `inputs`, read from its modelDescription.xml), or its binary does not load
    and instantiate on this platform."""

    def __init__(self, path: Path, key: str, n: int) -> None:
        self.path = path
        where = f"{key} = {str(path)!r}"
        version, md = _read_fmu(path, where, "the plant")
        names = {v.name for v in md.modelVariables}
        if md.coSimulation is not None and md.modelExchange is not None \
                and joints_of(names) not in (0, n):
            raise ConfigError(f"{where}: a plant FMU of an arm of {joints_of(names)} joints "
                              f"({md.modelName}); the configured arm (robot.preset) has {n}")
        needed = [*outputs(n), *inputs(n)]
        missing = [name for name in needed if name not in names]
        if md.coSimulation is None or md.modelExchange is None or missing:
            raise ConfigError(f"{where}: not a plant FMU of this arm (it needs Co-Simulation "
                              "and Model Exchange and the variables "
                              f"{', '.join(needed)}; missing: "
                              f"{', '.join(missing) or 'an interface'}); an FMU of an "
                              "earlier version is rebuilt by `selfmotion fmu build --robot "
                              "NAME`)")
        self.n = n
        self.version = version
        self.unzipped = _extracted(self, path)
        folder = platform if version == "2.0" else platform_tuple
        binary = Path(self.unzipped, "binaries", folder,
                      md.coSimulation.modelIdentifier + sharedLibraryExtension)
        if not binary.exists():
            raise ConfigError(f"{where}: has no binary for this platform ({folder}); "
                              "rebuild it with `selfmotion fmu build`")
        self.guid = md.guid
        self.identifier = md.coSimulation.modelIdentifier
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.bounds = {v.name: (float(v.min) if v.min is not None else -math.inf,
                                float(v.max) if v.max is not None else math.inf)
                       for v in md.modelVariables if v.type in ("Real", "Float64")}
        cwd = os.getcwd()  # (the CLI has checked that it exists)
        for kind in ("cs", "me"):  # a wrong GUID, a broken binary: said now
            log = FMILog()
            try:
                open_fmu(version, kind, self.guid, self.unzipped, self.identifier, "check",
                         log).freeInstance()
            except Exception as e:  # noqa: BLE001 - fmpy raises Exception
                raise ConfigError(f"{where}: does not load and instantiate "
                                  f"({kind.upper()}): {e}: {log.last()}") from None
            finally:
                os.chdir(cwd)  # fmpy leaves the binary's folder as the working one on failure

    def check_parameters(self, values: dict[str, float | bool], keys: dict[str, str]) -> None:
        """Each parameter is one the FMU has, within its min/max; else a ConfigError naming
        the config key (`keys`: FMU name → config key)."""
        for name, value in values.items():
            if name not in self.vr:
                raise ConfigError(f"{keys[name]}: the FMU {self.path} has no parameter {name}")
            low, high = self.bounds.get(name, (-math.inf, math.inf))
            if not low <= value <= high:
                raise ConfigError(f"{keys[name]}: {value:g} is outside the FMU's range for "
                                  f"{name}, [{low:g}, {high:g}] (its modelDescription.xml)")


class _Opened:
    """An instantiated and initialised FMU with its value references."""

    def __init__(self, files: FMUFiles, kind: str, name: str,
                 parameters: dict[str, float | bool], start: dict[str, float]) -> None:
        self.vr, self.types, self.version = files.vr, files.types, files.version
        self.log = FMILog()
        self.fmu = open_fmu(files.version, kind, files.guid, files.unzipped, files.identifier,
                            name, self.log)

        def values() -> None:
            for key, value in {**parameters, **start}.items():
                set_value(self.fmu, self.version, self.vr[key], value,
                          self.types[key] == "Boolean")

        try:
            initialize(self.fmu, self.version, 0.0, values)
        except Exception as e:
            raise FMUError(f"initialising {files.path}: {e}: {self.log.last()}") from e

    def close(self) -> None:
        self.fmu.freeInstance()


class PlantFMU:
    """The plant FMU (Co-Simulation) through fmpy, with fixed value-reference arrays.

    outputs() = the values of `outputs(n)`: [q (n), q̇ (n), x (2), joint points (2n)].
    """

    def __init__(self, files: FMUFiles, parameters: dict[str, float | bool],
                 q0: np.ndarray) -> None:
        n = files.n
        start = dict(zip(states(n), np.concatenate([q0, np.zeros(n)]), strict=True))
        self._opened = _Opened(files, "cs", "plant", parameters, start)
        o = self._opened
        self.fmu, self.version = o.fmu, o.version
        names_in, names_out = inputs(n), outputs(n)
        self.input_vr = (c_uint * len(names_in))(*[o.vr[name] for name in names_in])
        self.output_vr = (c_uint * len(names_out))(*[o.vr[name] for name in names_out])
        self.input_buffer = (c_double * len(names_in))()
        self.output_buffer = (c_double * len(names_out))()
        self._set_inputs = setter(o.fmu, o.version, self.input_vr, self.input_buffer)
        self._get_outputs = getter(o.fmu, o.version, self.output_vr, self.output_buffer)
        self._do_step = stepper(o.fmu, o.version)
        self._u = np.frombuffer(self.input_buffer)
        self._y = np.frombuffer(self.output_buffer)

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
        unknowns = (c_uint * self.nx)(*[o.vr[f"der({s})"] for s in states(n)])
        self._knowns = [o.vr[name] for name in (*states(n), *inputs(n))]
        self._x, self._u = (c_double * self.nx)(), (c_double * self.nu)()
        self._column = (c_double * self.nx)()
        self._set_states = state_setter(o.fmu, o.version)
        self._set_inputs = setter(o.fmu, o.version,
                                  (c_uint * self.nu)(*[o.vr[name] for name in inputs(n)]),
                                  self._u)
        self._derivative = directional(o.fmu, o.version, unknowns, self._column)

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise FMUError(f"{what} returned status {status}: {self._opened.log.last()}")

    def __call__(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (N×2n×2n) and B (N×2n×n) at the states X (N×2n) and torques U (N×n)."""
        nx, nu = self.nx, self.nu
        jac = np.empty((len(X), nx, nx + nu))
        column = np.frombuffer(self._column)
        x, u = np.frombuffer(self._x), np.frombuffer(self._u)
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
        """The law's call: an `Evaluator` for a compiled law (cosim/compiled_loop.py)."""

    def set_inputs(self, u: np.ndarray, t: float) -> None:
        """The plant's outputs sampled at time t (the first 2n: q, q̇)."""
        self.inputs[:] = u[:len(self.inputs)]
        self.time[0] = t

    def outputs(self) -> np.ndarray:
        self.evaluate()
        return self.torque


class _ControllerInstance:
    """One instance of a controller FMU (Co-Simulation), stepped to the time of each call:
    forward by a step, back (points in any order) by a reset."""

    def __init__(self, files: ControllerFiles, name: str) -> None:
        self.files = files
        self.log = FMILog()
        self.fmu = open_fmu(files.version, "cs", files.guid, files.unzipped, files.identifier,
                            name, self.log)
        version = files.version
        self._in = (c_double * len(files.input_vr))()
        self._out = (c_double * len(files.output_vr))()
        self._set_inputs = setter(self.fmu, version,
                                  (c_uint * len(self._in))(*files.input_vr), self._in)
        self._get_outputs = getter(self.fmu, version,
                                   (c_uint * len(self._out))(*files.output_vr), self._out)
        self._do_step = stepper(self.fmu, version)
        self._tau = (c_double * files.n)()
        self._derivative = directional(self.fmu, version,
                                       (c_uint * files.n)(*files.output_vr[:files.n]),
                                       self._tau)
        self.inputs, self.outputs = np.frombuffer(self._in), np.frombuffer(self._out)
        self.time = 0.0
        self._start(0.0, again=False)

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise FMUError(f"the controller FMU {self.files.path}: {what} returned status "
                           f"{status}: {self.log.last()}")

    def _start(self, t: float, again: bool = True) -> None:
        if again:
            self._check(reset(self.fmu, self.files.version), "the reset")
        initialize(self.fmu, self.files.version, t, lambda: None)
        self.time = t

    def restart(self) -> None:
        """Back to the start values at t = 0 (a reset)."""
        self._start(0.0)

    def at(self, t: float) -> None:
        """Brings the FMU to time t."""
        if t > self.time:
            status = self._do_step(self.time, t - self.time)
            if status > 1:
                self._check(status, f"the step at t = {self.time:.6g} s")
            self.time = t
        elif t < self.time:
            self._start(t)

    def evaluate(self) -> None:
        """The outputs of `inputs` at the FMU's time."""
        status = self._set_inputs()
        if status > 1:
            self._check(status, "setting the inputs")
        status = self._get_outputs()
        if status > 1:
            self._check(status, f"getting the outputs at t = {self.time:.6g} s")

    def derivative(self, known: int) -> np.ndarray:
        """∂τ/∂(known) at the inputs last evaluated."""
        self._check(self._derivative(known), "the directional derivative")
        return np.frombuffer(self._tau).copy()

    def close(self) -> None:
        self.fmu.freeInstance()


def _provides_directional_derivatives(model_description: Path) -> bool:
    """The CoSimulation element's providesDirectionalDerivative (FMI 2.0) or
    providesDirectionalDerivatives (FMI 3.0)."""
    cs = ElementTree.parse(model_description).getroot().find("CoSimulation")
    value = None if cs is None else (cs.get("providesDirectionalDerivatives") or
                                     cs.get("providesDirectionalDerivative"))
    return value == "true"


class ControllerFiles:
    """A controller FMU (FMI 2.0 or 3.0 Co-Simulation) extracted once: inputs q[i], qd[i],
    outputs tau[i] (i = 1..n) and, as its diagnostics, its other Real (Float64) outputs.
    ConfigError, naming `key`, when it is none."""

    def __init__(self, path: Path, key: str, n: int) -> None:
        self.path = path
        where = f"{key} = {str(path)!r}"
        version, md = _read_fmu(path, where, "a controller FMU")
        if md.coSimulation is None:
            raise ConfigError(f"{where}: not a Co-Simulation FMU")
        real = {v.name: v for v in md.modelVariables if v.type in ("Real", "Float64")}
        wanted = {name: causality for names, causality in
                  (([f"q[{i + 1}]" for i in range(n)], "input"),
                   ([f"qd[{i + 1}]" for i in range(n)], "input"),
                   ([f"tau[{i + 1}]" for i in range(n)], "output")) for name in names}
        wrong = [f"{name} ({causality})" for name, causality in wanted.items()
                 if name not in real or real[name].causality != causality]
        if wrong:
            raise ConfigError(f"{where}: not a controller FMU of an arm of {n} joints (the "
                              f"configured arm): it needs the Real variables "
                              f"{', '.join(wrong)}")
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        if len(inputs) != 2 * n:
            extra = sorted({v.name for v in inputs} - set(wanted))
            raise ConfigError(f"{where}: has inputs besides q and qd ({', '.join(extra)}); "
                              "the master feeds only those")
        self.input_vr = [real[name].valueReference for name in wanted if name[0] == "q"]
        self.diagnostic_names = tuple(v.name for v in md.modelVariables
                                      if v.causality == "output" and v.name in real
                                      and v.name not in wanted)
        self.output_vr = [real[f"tau[{i + 1}]"].valueReference for i in range(n)] + \
            [real[name].valueReference for name in self.diagnostic_names]
        self.n = n
        self.version = version
        self.constants = {v.name: float(v.start) for v in md.modelVariables
                          if v.variability == "constant" and v.name in real}
        """What it has compiled in (an exported FMU's kp, trajectory.*, zone.*)."""
        self.guid = md.guid
        self.identifier = md.coSimulation.modelIdentifier
        self.unzipped = _extracted(self, path)
        description = Path(self.unzipped) / "modelDescription.xml"
        self.directional = _provides_directional_derivatives(description)
        self.annotation = read_annotation(description)
        cwd = os.getcwd()
        try:
            _ControllerInstance(self, "check").close()
        except Exception as e:  # noqa: BLE001 - fmpy raises Exception
            raise ConfigError(f"{where}: does not load, instantiate and initialise: "
                              f"{e}") from None
        finally:
            os.chdir(cwd)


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
        self._main = _ControllerInstance(self.files, "controller")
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
            from selfmotion.cosim.stability import controller_gains

            return controller_gains(self.torques, t, X)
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
        """ConfigError unless the FMU's constants (if it lists any) are `expected`: the
        config's gains, half-circle and zones, against which the run is judged."""
        have = self.files.constants
        if not have:
            return
        where = f"controller.fmu = {str(self.files.path)!r}"
        zones = {c.name.split(".")[1] for c in expected if c.name.startswith("zone.")}
        theirs = {name.split(".")[1] for name in have if name.startswith("zone.")}
        if zones != theirs:
            raise ConfigError(f"{where}: exported with the zones {', '.join(sorted(theirs))}; "
                              f"the config has {', '.join(sorted(zones))}: what the FMU has "
                              "compiled in cannot change (export it again with this config)")
        for c in expected:
            value = have.get(c.name)
            if value is not None and not math.isclose(value, c.value, rel_tol=1e-12,
                                                      abs_tol=1e-15):
                raise ConfigError(f"{where}: exported with {c.name} = {value:.12g}; the config "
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
