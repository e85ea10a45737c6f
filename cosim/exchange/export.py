"""`selfmotion export`: a run's loop as FMUs and an SSP that any FMI tool can run.

`export(cfg, out)` writes into `out`:
- the plant FMU (`<arm>.fmu`, the one the run would use);
- the controller FMU (`<Controller><arm>.fmu`, fmu/controller.py): the configured law,
  trajectory and zones compiled in;
- `<name>.ssp` (cosim/exchange/ssp.py): both, connected, with the plant's parameters and start q0,
  the step and the stop time, and the resolved config, so that `selfmotion run
  <name>.ssp` (`ssp_config`) repeats the run with the controller FMU in the loop.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

from selfmotion.controllers.law import CompiledLaw
from selfmotion.controllers.qp import QPController
from selfmotion.controllers.qp_fmu import build_qp_controller_fmu
from selfmotion.controllers.registry import controller_type
from selfmotion.cosim.config import (
    FMU_PARAMETERS,
    ConfigError,
    RunConfig,
    apply_override,
    config_data,
    parse_config,
)
from selfmotion.cosim.exchange.ssp import Loop, SSPError, read_ssp, write_ssp
from selfmotion.cosim.run.master import prepare
from selfmotion.fmu.build import FMI_VERSIONS, build_fmu
from selfmotion.fmu.controller import ControllerSpec, build_controller_fmu, task_constants
from selfmotion.robot.compiled import cache_folder, key_digest


def loop_data(cfg: RunConfig) -> dict[str, Any]:
    """The resolved config as the SSP keeps it (`config_data`), the output folder left
    out: it is the machine's, not the loop's."""
    data = config_data(cfg)
    data["output"].pop("folder", None)
    return data


def export(cfg: RunConfig, out: Path, fmi: int = 2, log=print) -> dict[str, Path]:  # noqa: ANN001
    """Writes the plant FMU, the controller FMU and the SSP of the loop into `out`; returns
    their paths by kind. ConfigError when the loop cannot be exported."""
    if fmi not in FMI_VERSIONS:
        raise ConfigError(f"--fmi {fmi}: one of {', '.join(map(str, FMI_VERSIONS))}")
    if cfg.cosim.coupling != "gauss-seidel":
        raise ConfigError(f"cosim.coupling = {cfg.cosim.coupling!r}: an SSP's tools "
                          "(OMSimulator) couple by Gauss-Seidel (the controller sees the "
                          "plant's outputs of the same point); export with "
                          "cosim.coupling = \"gauss-seidel\"")
    setup = prepare(cfg, log)
    law = setup.controller
    kind = controller_type(cfg.controller.type)
    if not isinstance(law, CompiledLaw | QPController):
        raise ConfigError(f"controller.type = {kind.name!r}: not a law of this package; "
                          "an FMU already")
    if isinstance(law, QPController):
        wrong = [f"{key} = {value}" for key, value, ok in (
            ("qp.solver", repr(cfg.qp.solver), cfg.qp.solver == "osqp"),
            ("qp.persistent", "false", cfg.qp.persistent),
            ("qp.polishing", "true", not cfg.qp.polishing)) if not ok]
        if wrong:
            raise ConfigError(f"{', '.join(wrong)}: the QP's FMU carries OSQP's generated "
                              "code, set up once and warm-started, which does not polish; "
                              "export with qp.solver = \"osqp\", qp.persistent = true, "
                              "qp.polishing = false")
    params = setup.model.params
    data = loop_data(cfg)
    spec = ControllerSpec(None, params.n, kind.name, kind.summary, params.model_identifier,
                          law.diagnostic_names, law.controls_self_motion,
                          task_constants(cfg.controller.kp, cfg.controller.damping,
                                         cfg.trajectory.radius, cfg.trajectory.center,
                                         cfg.trajectory.duration, setup.circles),
                          json.dumps(data, indent=1) + "\n")
    out.mkdir(parents=True, exist_ok=True)
    plant = out / f"{params.model_identifier}.fmu"
    if fmi == 3:  # the same arm, built as FMI 3.0
        log(f"building the plant FMU {params.model_identifier} (FMI 3.0)")
        build_fmu(plant, params, fmi=3)
    elif plant.resolve() != setup.fmu_path.resolve():
        shutil.copyfile(setup.fmu_path, plant)
    path = out / f"{spec.model_identifier}.fmu"
    if isinstance(law, CompiledLaw):
        controller = law_fmu(law, spec, path, fmi, log)
    else:
        log(f"building the controller FMU {spec.model_identifier}")
        controller = build_qp_controller_fmu(spec, law, setup.q0, path, fmi)
    values: dict[str, float | bool] = dict(setup.fmu_parameters)
    values.update({f"q[{i + 1}]": float(q) for i, q in enumerate(setup.q0)})
    ssp = write_ssp(out / f"{cfg.name}.ssp", cfg.name, plant, controller, values,
                    cfg.cosim.step, cfg.duration, data)
    return {"plant": plant, "controller": controller, "ssp": ssp}


def law_fmu(law: CompiledLaw, spec: ControllerSpec, path: Path, fmi: int, log) -> Path:  # noqa: ANN001
    """The controller FMU of a compiled law at `path`: built once per law, spec and FMI
    version (kept in the cache folder by what it is made from: robot/compiled.py
    `key_digest`), then copied."""
    digest = key_digest([law.key, dataclasses.replace(spec, law=None), fmi])
    kept = cache_folder() / "fmus" / f"{spec.model_identifier}_{digest}.fmu"
    if not kept.exists():
        log(f"building the controller FMU {spec.model_identifier}")
        kept.parent.mkdir(exist_ok=True)
        partial = kept.with_name(f".{kept.name}.{os.getpid()}.partial")
        try:
            build_controller_fmu(dataclasses.replace(spec, law=law.timed), partial, fmi=fmi)
            os.replace(partial, kept)  # whole or not at all: processes may race
        finally:
            partial.unlink(missing_ok=True)
    shutil.copyfile(kept, path)
    return path


def ssp_config(loop: Loop, overrides: list[str]) -> RunConfig:
    """The run an exported SSP describes: its config, with its plant FMU, its controller
    FMU (controller.type = "fmu"), the parameters and start of its SSV, its step and stop
    time; then `overrides` (--set)."""
    data = loop.config
    tables = ("controller", "cosim", "output")
    if not isinstance(data, dict) or not all(isinstance(data.get(t, {}), dict)
                                             for t in tables):
        raise ConfigError("its resources/selfmotion.json is not a run's config (a table of "
                          "tables: controller, cosim, ...)")
    data["fmu"] = {"path": str(loop.plant)}
    data.setdefault("controller", {}).update(type="fmu", fmu=str(loop.controller))
    # The loop as exported: OMSimulator's coupling (Gauss-Seidel), its step and stop time.
    data.setdefault("cosim", {}).update(step=loop.step, duration=loop.stop,
                                        coupling="gauss-seidel")
    data.setdefault("output", {}).setdefault("folder", f"runs/{data.get('name', 'run')}")
    plant = data.setdefault("plant", {})
    key_of = {name: key for key, name in FMU_PARAMETERS.items()}
    q0 = {}
    for name, value in loop.plant_values.items():
        if name in key_of:
            plant[key_of[name]] = value
        elif name.startswith("q["):
            q0[int(name[2:-1])] = value
    if q0:
        plant["q0"] = [q0[i] for i in sorted(q0)]
    for assignment in overrides:
        apply_override(data, assignment)
    return parse_config(data)


def load_ssp(path: Path, folder: Path, overrides: list[str]) -> RunConfig:
    """`ssp_config` of the SSP at `path`, its FMUs extracted into `folder`."""
    try:
        return ssp_config(read_ssp(path, folder), overrides)
    except SSPError as e:
        raise ConfigError(str(e)) from None
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
