"""The co-simulation loop in C, for a plant FMU and a compiled law (docs/performance.md).

`CompiledLoop` runs cosim/loop/c/loop.c over the very buffers of the Python loop
(cosim/run/master.py `loop`): the law's and the recorder's `Evaluator` arrays, the
recorder's block of rows and the plant's FMI value-reference and value arrays. It calls
the law's and the recorder's CasADi-generated C through their entry points in their shared
libraries and the plant's FMI functions resolved once from its binary: the same calls in
the same order on the same numbers, so the results are those of the Python loop to the
bit. Python is entered once per block of rows (or an event of the law, the watch, an FMI
error, the end), where Ctrl-C and SIGTERM take effect as in the Python loop.
"""

from __future__ import annotations

import ctypes
import functools
from ctypes import POINTER, c_double, c_int, c_longlong, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from selfmotion.cosim.loop.components import ControllerComponent, PlantFMU
from selfmotion.cosim.loop.recorder import Recorder
from selfmotion.fmu.files import FMUError
from selfmotion.robot.compiled import Evaluator, shared_library

SOURCE = Path(__file__).parent / "c" / "loop.c"
BLOCK_FULL, EVENT, WATCH, FMI_ERROR, COMPLETED = range(1, 6)
"""Why `loop_run` returned (loop.c)."""
CALLS = ("setting the inputs", "the step", "getting the outputs")
"""The FMI call that failed, by loop.c's number."""
STEP_START = 0
"""loop.c's phase at the start of a step."""


class _Call(ctypes.Structure):
    _fields_ = [("eval", c_void_p), ("arg", c_void_p), ("res", c_void_p), ("iw", c_void_p),
                ("w", c_void_p)]


class _Loop(ctypes.Structure):
    _fields_ = [
        ("fmi_version", c_int), ("component", c_void_p), ("set_inputs", c_void_p),
        ("do_step", c_void_p), ("get_outputs", c_void_p), ("input_vr", POINTER(c_uint)),
        ("output_vr", POINTER(c_uint)), ("n_inputs", c_size_t), ("n_outputs", c_size_t),
        ("u", c_void_p), ("y", c_void_p),
        ("law", _Call), ("law_time", c_void_p), ("law_inputs", c_void_p),
        ("n_law_inputs", c_size_t), ("tau", c_void_p), ("diagnostics", c_void_p),
        ("event_index", ctypes.c_long), ("in_event", c_int),
        ("recorder", _Call), ("now", c_void_p), ("row", c_void_p), ("check", c_void_p),
        ("columns", c_size_t), ("block", c_void_p), ("block_rows", ctypes.c_long),
        ("filled", ctypes.c_long), ("controller_time", c_void_p), ("h", c_double),
        ("steps", ctypes.c_long), ("jacobi", c_int),
        ("k", ctypes.c_long), ("phase", c_int), ("taken", ctypes.c_long), ("code", c_int),
        ("failed_call", c_int), ("fmi_status", c_int),
    ]


@functools.cache
def _library() -> ctypes.CDLL:
    library = ctypes.CDLL(str(shared_library(SOURCE)))
    library.loop_run.argtypes = [POINTER(_Loop)]
    library.loop_run.restype = c_int
    library.loop_size.restype = c_size_t
    if library.loop_size() != ctypes.sizeof(_Loop):
        raise RuntimeError(f"{SOURCE}: its Loop has {library.loop_size()} bytes, "
                           f"compiled_loop.py's {ctypes.sizeof(_Loop)}")
    return library


def _address(array: np.ndarray) -> int:
    if array.dtype != np.float64 or not array.flags.c_contiguous:
        raise ValueError("the compiled loop needs contiguous float64 arrays")
    return array.ctypes.data


class _Generated:
    """A CasADi-generated function's entry point in its library, with its argument, result
    and work arrays (sized by its `<name>_work`) pointing at an Evaluator's arrays."""

    def __init__(self, evaluator: Evaluator) -> None:
        library = ctypes.CDLL(str(evaluator.library))
        name = evaluator.function.name()
        sizes = [c_longlong() for _ in range(4)]
        work = getattr(library, f"{name}_work")
        work.argtypes = [POINTER(c_longlong)] * 4
        if work(*[ctypes.byref(s) for s in sizes]):
            raise RuntimeError(f"{name}_work failed")
        n_arg, n_res, n_iw, n_w = (max(1, s.value) for s in sizes)
        self.arg = (c_void_p * n_arg)(*[_address(a) for a in evaluator.inputs])
        self.res = (c_void_p * n_res)(*[_address(r) for r in evaluator.outputs])
        self.iw = np.zeros(n_iw, dtype=np.int64)
        self.w = np.zeros(n_w)
        self.library = library  # kept loaded while the loop runs
        self.entry = ctypes.cast(getattr(library, name), c_void_p).value

    def call(self) -> _Call:
        return _Call(self.entry, ctypes.addressof(self.arg), ctypes.addressof(self.res),
                     self.iw.ctypes.data, self.w.ctypes.data)


def compilable(controller: ControllerComponent) -> bool:
    """Whether the law is compiled C that the compiled loop can call."""
    return isinstance(controller.evaluate, Evaluator)


class CompiledLoop:
    """The loop's steps in C from step 0, over the buffers of `plant`, `controller` and
    `recorder` (bound as the Python loop binds them, the inputs sampled at t = 0)."""

    def __init__(self, plant: PlantFMU, controller: ControllerComponent, recorder: Recorder,
                 h: float, steps: int, jacobi: bool, event_index: int,
                 controller_time: np.ndarray) -> None:
        assert isinstance(controller.evaluate, Evaluator), "a compiled law (`compilable`)"
        self._law = _Generated(controller.evaluate)
        self._recorder = _Generated(recorder.evaluate)
        self._plant = plant
        self._keep = (controller, recorder, controller_time)
        dll = plant.fmu.dll
        set_inputs, do_step, get_outputs = (ctypes.cast(getattr(dll, name), c_void_p).value
                                            for name in plant.binding.functions)
        time, law_inputs = controller.time, controller.inputs
        self.state = _Loop(
            fmi_version=plant.binding.major,
            component=ctypes.cast(plant.fmu.component, c_void_p).value,
            set_inputs=set_inputs, do_step=do_step, get_outputs=get_outputs,
            input_vr=plant.input_vr, output_vr=plant.output_vr,
            n_inputs=len(plant.input_vr), n_outputs=len(plant.output_vr),
            u=ctypes.addressof(plant.input_buffer), y=ctypes.addressof(plant.output_buffer),
            law=self._law.call(), law_time=_address(time), law_inputs=_address(law_inputs),
            n_law_inputs=law_inputs.size, tau=_address(controller.torque),
            diagnostics=_address(controller.diagnostics) if controller.diagnostics.size
            else None,
            event_index=event_index, in_event=0,
            recorder=self._recorder.call(), now=_address(recorder.evaluate.inputs[0]),
            row=_address(recorder.row), check=_address(recorder.check),
            columns=recorder.block.shape[1], block=_address(recorder.block),
            block_rows=recorder.block.shape[0], filled=recorder.filled,
            controller_time=_address(controller_time), h=h, steps=steps, jacobi=int(jacobi),
            k=0, phase=STEP_START, taken=0)
        if recorder.evaluate.inputs[1].ctypes.data != ctypes.addressof(plant.output_buffer):
            raise ValueError("the recorder must read the plant's output buffer")
        if recorder.row.size != recorder.block.shape[1]:
            raise ValueError(f"the recorder's row has {recorder.row.size} values, its block "
                             f"{recorder.block.shape[1]} columns")
        self._run = _library().loop_run

    def run(self) -> int:
        """Steps until something needs Python: BLOCK_FULL, EVENT, WATCH, FMI_ERROR or
        COMPLETED."""
        return self._run(ctypes.byref(self.state))

    @property
    def time(self) -> float:
        """The time of the current step."""
        return self.state.k * self.state.h

    def failure(self) -> FMUError:
        """The error of the FMI call that failed (FMI_ERROR), as the Python loop words it."""
        call = self.state.failed_call
        what = CALLS[call] if call != 1 else f"the step at t = {self.time:.6g} s"
        return self._plant.failure(what, self.state.fmi_status)
