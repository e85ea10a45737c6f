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


def serve() -> None:
    """The child: imports what drawing needs, then draws the one job its stdin brings; it
    ends with its parent, and only its reply goes to its stdout."""
    from selfmotion.cosim.run.lifetime import die_with_parent

    die_with_parent()
    reply, sys.stdout = sys.stdout, sys.stderr  # what the libraries print is not a reply
    from selfmotion.cosim.figures.plots import plot_run

    try:
        out, scene = pickle.load(sys.stdin.buffer)
    except EOFError:  # the run ended without figures
        return
    try:
        plot_run(out, scene)
    except Exception as e:  # noqa: BLE001 - said to the parent, which warns
        reply.write(f"{type(e).__name__}: {e}")
        return
    reply.write(DRAWN)
