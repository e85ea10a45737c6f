"""A run's figures drawn by a child process that starts with the run (docs/performance.md).

matplotlib takes about as long to import as a warm run takes whole. The child imports it
(and the figures' module, and the arm's model) while the run runs, on the other core; when
the run has written its results and summary, it gets the figures' `Scene` and draws them
from the results on disk. `run` waits for it, so the figures are there when it returns; a
figure that fails is a warning, and the run stands. The child starts in its own process
group (the terminal's Ctrl-C is the parent's to handle), ends when its parent's pipe closes
and is killed when its parent dies (cosim/run/lifetime.py `die_with_parent`).
"""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

SERVE = "from selfmotion.cosim.figures.plotter import serve; serve()"
DRAWN = "drawn"
"""The child's reply when every figure is drawn (anything else: why not)."""


class Plotter:
    """The child, started now."""

    def __init__(self) -> None:
        self._process: subprocess.Popen | None = subprocess.Popen(
            [sys.executable, "-P", "-c", SERVE], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, process_group=0)

    def draw(self, out: Path, scene: Any) -> str | None:  # noqa: ANN401 - plots.Scene
        """Draws the figures of the run in `out` (cosim/figures/plots.py `plot_run`); None when they
        are drawn, else why not."""
        if self._process is None:
            raise RuntimeError("the figures were drawn already")
        process, self._process = self._process, None
        try:
            reply, errors = process.communicate(pickle.dumps((out, scene)))
        finally:
            process.kill()
            process.wait()
        if process.returncode == 0 and reply.decode(errors="replace") == DRAWN:
            return None
        return reply.decode(errors="replace").strip() or \
            f"the figure process ended ({process.returncode}): " \
            f"{errors.decode(errors='replace').strip()[-500:]}"

    def close(self) -> None:
        """Ends the child if it has not drawn."""
        if self._process is not None:
            self._process.kill()
            self._process.wait()
            self._process = None


_early: list[Plotter] = []
"""The child `start_early` started, until `early` hands it on."""


def start_early() -> None:
    """Starts the child before the command's own imports (`selfmotion run`: those take
    longer than a warm run), so that it has imported matplotlib when the run ends; `early`
    hands it to the run. Nothing when no process can be started (the run then tries)."""
    try:
        _early.append(Plotter())
    except OSError:
        pass


def early() -> Plotter | None:
    """The child `start_early` started, once (None: none)."""
    return _early.pop() if _early else None


def serve() -> None:
    """The child: imports what drawing needs, then draws the one job its stdin brings; it
    ends with its parent, and only its reply goes to its stdout."""
    from selfmotion.cosim.run.lifetime import die_with_parent

    die_with_parent()
    reply, sys.stdout = sys.stdout, sys.stderr  # what the libraries print is not a reply
    import selfmotion.cosim.figures.plots  # noqa: F401 - imported while the run runs

    try:
        out, scene = pickle.load(sys.stdin.buffer)
    except EOFError:  # the run ended without figures
        return
    try:
        drawn_in_halves(out, scene)
    except Exception as e:  # noqa: BLE001 - said to the parent, which warns
        reply.write(f"{type(e).__name__}: {e}")
        return
    reply.write(DRAWN)


def drawn_in_halves(out: Path, scene: Any) -> None:  # noqa: ANN401 - plots.Scene
    """The figures drawn by this process and a fork of it, half each, on the run's two
    cores (the run waits for them), the report and the animation after this half's; here
    alone where there is no fork. A failure in either raises."""
    import os

    from selfmotion.cosim.figures.plots import plot_run
    from selfmotion.cosim.figures.report import run_report

    # The trajectory (the arm drawn along it) costs about as much as the other three.
    first = tuple(f for f in scene.figures if f == "trajectory")
    second = tuple(f for f in scene.figures if f not in first)
    if not hasattr(os, "fork") or not first:
        draw_here(out, scene)
        return
    child = os.fork()
    if child == 0:  # the fork: its half, then out without Python's exit handlers
        code = 1
        try:
            plot_run(out, scene, first)
            code = 0
        finally:
            os._exit(code)
    try:
        plot_run(out, scene, second)
        if scene.report:
            run_report(out, scene)
        if scene.animation:  # here, so that its failure says what it is
            from selfmotion.cosim.figures.animation import animate_run

            animate_run(out, scene)
    finally:
        _, status = os.waitpid(child, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"the figure {', '.join(first)} was not drawn (its process ended "
                           f"{os.waitstatus_to_exitcode(status)})")


def draw_here(out: Path, scene: Any) -> None:  # noqa: ANN401 - plots.Scene
    """The scene's figures and report drawn in this process (matplotlib imported only for
    figures)."""
    if scene.figures:
        from selfmotion.cosim.figures.plots import plot_run

        plot_run(out, scene)
    if scene.animation:
        from selfmotion.cosim.figures.animation import animate_run

        animate_run(out, scene)
    if scene.report:
        from selfmotion.cosim.figures.report import run_report

        run_report(out, scene)
