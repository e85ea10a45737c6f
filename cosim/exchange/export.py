"""`selfmotion export`: a run's loop as FMUs and an SSP that any FMI tool can run.

`export(cfg, out)` writes into `out`:
- the plant FMU (`<arm>.fmu`, the one the run would use);
- the controller FMU (`<Controller><arm>.fmu`, written by the controller's own `export`:
  controllers/registry.py): the configured law, its task (gains, trajectory, zones, the
  law's settings) as its parameters (cosim/run/parameters.py);
- `<name>.ssp` (cosim/exchange/ssp.py): both, connected, with the plant's parameters and
  start q0 and the controller's parameters as parameter sets, the step and the stop time,
  and the resolved config, so that `selfmotion run <name>.ssp` (`ssp_config`) runs the
  loop the SSP describes with the controller FMU in it.
"""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path
from typing import Any

from selfmotion.controllers.registry import Export, ExportError, controller_type
from selfmotion.cosim.config import (
    FMU_PARAMETERS,
    ConfigError,
    RunConfig,
    apply_override,
    config_data,
    parse_config,
)
from selfmotion.cosim.exchange.ssp import Loop, SSPError, connectors, read_ssp, write_ssp
from selfmotion.cosim.run.master import prepare
from selfmotion.cosim.run.parameters import config_assignments, task_parameters
from selfmotion.fmu import contract
from selfmotion.fmu.build import FMI_VERSIONS, build_fmu
from selfmotion.fmu.controller import ControllerSpec
from selfmotion.fmu.fmi import binding


def loop_data(cfg: RunConfig) -> dict[str, Any]:
    """The resolved config as the SSP keeps it (`config_data`), without what is the
    exporting machine's, not the loop's: the output folder and the FMUs' paths (the SSP
    carries the FMUs)."""
    data = config_data(cfg)
    data["output"].pop("folder", None)
    for section in ("fmu", "controller_fmu"):
        data.get(section, {}).pop("path", None)
    return data


def export(cfg: RunConfig, out: Path, fmi: int = 2, log=print) -> dict[str, Path]:  # noqa: ANN001
    """Writes the plant FMU, the controller FMU and the SSP of the loop into `out`; returns
    their paths by kind. ConfigError when the loop cannot be exported."""
    if fmi not in FMI_VERSIONS:
        raise ConfigError(f"--fmi {fmi}: one of {', '.join(map(str, FMI_VERSIONS))}")
    version = binding(fmi)
    if cfg.cosim.coupling != "gauss-seidel":
        raise ConfigError(f"cosim.coupling = {cfg.cosim.coupling!r}: an SSP's tools "
                          "(OMSimulator) couple by Gauss-Seidel (the controller sees the "
                          "plant's outputs of the same point); export with "
                          "cosim.coupling = \"gauss-seidel\"")
    setup = prepare(cfg, log)
    task = task_parameters(cfg)
    law = setup.controller
    kind = controller_type(cfg.controller.type)
    if kind.export is None:
        raise ConfigError(f"controller.type = {kind.name!r}: not a law of this package; "
                          "an FMU already")
    params = setup.model.params
    data = loop_data(cfg)
    spec = ControllerSpec(None, params.n, kind.name, kind.summary, params.model_identifier,
                          law.diagnostic_names, law.controls_self_motion,
                          (), json.dumps(data, indent=1) + "\n",
                          tuple(map(float, setup.q0)))
    out.mkdir(parents=True, exist_ok=True)
    try:  # the law's own export (controllers/registry.py), first: it may refuse
        controller = kind.export(Export(law, spec, task,
                                        out / f"{spec.model_identifier}.fmu", fmi,
                                        setup.q0, log))
    except ExportError as e:
        raise ConfigError(str(e)) from None
    plant = out / f"{params.model_identifier}.fmu"
    if version.name != setup.fmu_files.version:  # the same arm, built as FMI `fmi`
        log(f"building the plant FMU {params.model_identifier} (FMI {version.name})")
        build_fmu(plant, params, fmi=fmi)
    elif plant.resolve() != setup.fmu_path.resolve():
        shutil.copyfile(setup.fmu_path, plant)
    values: dict[str, float | bool] = dict(setup.fmu_parameters)
    n = len(setup.q0)
    values.update(zip(contract.starts(n), [*map(float, setup.q0), *[0.0] * n], strict=True))
    with zipfile.ZipFile(controller) as z:
        its = {c.name for c in connectors(z.read("modelDescription.xml"))
               if c.kind == "parameter"}
    ssp = write_ssp(out / f"{cfg.name}.ssp", cfg.name, plant, controller, values,
                    {p.name: p.value for p in task.parameters if p.name in its},
                    cfg.cosim.step, cfg.duration, data)
    return {"plant": plant, "controller": controller, "ssp": ssp}


START = re.compile(r"(?P<state>q0|qd0)\[(?P<index>[1-9][0-9]{0,2})\]")
"""The plant's start parameters (fmu/contract.py `starts`)."""


def ssp_config(loop: Loop, overrides: list[str]) -> RunConfig:
    """The run an exported SSP describes: its config, with its plant FMU, its controller
    FMU (controller.type = "fmu"), the values of its parameter sets (the controller's: the
    task, cosim/run/parameters.py; the plant's: its parameters and start), its step and
    stop time; then `overrides` (--set)."""
    data = loop.config
    tables = ("controller", "cosim", "output", "plant")
    if not isinstance(data, dict) or not all(isinstance(data.get(t, {}), dict)
                                             for t in tables):
        raise ConfigError("its resources/selfmotion.json is not a run's config (a table of "
                          "tables: controller, cosim, output, plant, ...)")
    data["fmu"] = {"path": str(loop.plant)}
    data.setdefault("controller", {})["type"] = "fmu"
    data["controller_fmu"] = {"path": str(loop.controller)}
    # The loop as exported: OMSimulator's coupling (Gauss-Seidel), its step and stop time.
    data.setdefault("cosim", {}).update(step=loop.step, duration=loop.stop,
                                        coupling="gauss-seidel")
    # Results go where the user says (--out) or to runs/<name>: never where a file that
    # someone sent says (an absolute path, another user's folder).
    data.setdefault("output", {})["folder"] = f"runs/{data.get('name', 'run')}"
    try:
        assignments = config_assignments({name: float(value) for name, value in
                                          loop.controller_values.items()})
    except ValueError as e:
        raise ConfigError(f"resources/controller.ssv: {e}") from None
    for key, value in assignments.items():
        apply_override(data, f"{key}={json.dumps(value)}")
    plant = data.setdefault("plant", {})
    key_of = {name: key for key, name in FMU_PARAMETERS.items()}
    q0: dict[int, float | bool] = {}
    for name, value in loop.plant_values.items():
        start = START.fullmatch(name)
        if name in key_of:
            plant[key_of[name]] = value
        elif start is not None and start["state"] == "q0":
            q0[int(start["index"])] = value
        elif start is None or value != 0.0:  # the master starts the arm at rest
            raise ConfigError(f"resources/plant.ssv: {name} = {value!r}: not a parameter the "
                              "loop sets (the plant's runtime parameters, q0[i], qd0[i] = 0)")
    if q0:
        if sorted(q0) != list(range(1, len(q0) + 1)):
            raise ConfigError(f"resources/plant.ssv: q0 entries {sorted(q0)}, not 1 to "
                              f"{len(q0)}")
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
