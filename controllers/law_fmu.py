"""A compiled law as a controller FMU (`ControllerType.export` of the paper's laws).

The law's CasADi function, timed by the trajectory's x_d(t), becomes the outputs of a
stateless FMI model (fmu/controller.py), its p computed from the FMU's parameters (the
task's numbers by their config keys). Built once per law, spec and FMI version: kept in
the cache folder by what it is made from (robot/compiled.py `key_digest`), then copied.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

from selfmotion.controllers.law import CompiledLaw
from selfmotion.controllers.registry import Export
from selfmotion.fmu.controller import build_controller_fmu, with_parameters
from selfmotion.robot.compiled import (
    PRIVATE_FOLDER,
    cache_folder,
    in_cache,
    intact,
    key_digest,
    sealed,
)


def export_law(e: Export) -> Path:
    """The controller FMU of the compiled law `e.controller` at `e.path`."""
    law = e.controller
    assert isinstance(law, CompiledLaw), "the export of a compiled law"
    parameters, p_of = e.task.of(law.tunables.names, law.tunables.values)
    spec = dataclasses.replace(e.spec, parameters=parameters)
    digest = key_digest([law.key, dataclasses.replace(spec, law=None), e.fmi])
    name = Path("fmus") / f"{spec.model_identifier}_{digest}.fmu"
    kept = in_cache(name, lambda path: intact(path, digest))
    if kept is None:  # none, or not the one made for this key (damaged, swapped): build it
        kept = cache_folder() / name
        e.log(f"building the controller FMU {spec.model_identifier}")
        kept.parent.mkdir(mode=PRIVATE_FOLDER, exist_ok=True)
        partial = kept.with_name(f".{kept.name}.{os.getpid()}.partial")
        try:
            build_controller_fmu(dataclasses.replace(
                spec, law=with_parameters(law.timed, p_of)), partial, fmi=e.fmi)
            sealed(partial, kept, digest)  # whole or not at all: processes may race
        finally:
            partial.unlink(missing_ok=True)
    shutil.copyfile(kept, e.path)
    return e.path
