"""A page loaded in a real browser: headless Chromium from the system's packages (.ci/run
installs it where it can; the tests that need it skip with a message where it is absent).

`render` loads a report, lets its scripts run (Plotly unpacked, every figure drawn), and
returns the DOM as the browser has it then, and a screenshot, kept in build/test-artifacts/
for a person to look at.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ARTIFACTS = Path(__file__).resolve().parents[1] / "build" / "test-artifacts"
BUDGET_MS = 30000
"""The browser's virtual time for the page's scripts (it ends as soon as they are idle)."""


def chromium() -> str | None:
    return next((found for name in ("chromium", "chromium-browser", "google-chrome")
                 if (found := shutil.which(name))), None)


needs_chromium = pytest.mark.skipif(chromium() is None, reason="no Chromium on this machine "
                                    "(apt-get install chromium): the browser tests skip")


@dataclass(frozen=True)
class Rendered:
    dom: str
    screenshot: Path

    def attribute(self, element_id: str, name: str) -> str | None:
        """`data-NAME` of the element with `element_id` (the body: "body")."""
        tag = r"<body" if element_id == "body" else rf'<[^>]*\bid="{element_id}"'
        match = re.search(tag + r'[^>]*\bdata-' + name + r'="([^"]*)"', self.dom)
        return None if match is None else match.group(1)

    def errors(self) -> str:
        """What the page's error handler caught (#errors)."""
        match = re.search(r'<pre id="errors">(.*?)</pre>', self.dom, re.S)
        assert match is not None, "no #errors element: not a report page"
        return match.group(1)

    def count(self, text: str) -> int:
        return self.dom.count(text)


def _run(*arguments: str) -> subprocess.CompletedProcess:
    binary = chromium()
    assert binary is not None
    return subprocess.run([binary, "--headless", "--no-sandbox", "--disable-gpu",
                           "--hide-scrollbars", f"--virtual-time-budget={BUDGET_MS}",
                           *arguments], capture_output=True, text=True, timeout=180)


def render(page: Path, name: str, size: tuple[int, int] = (1280, 2000)) -> Rendered:
    """`page` loaded headless: its DOM after its scripts, and a screenshot named `name`."""
    url = page.resolve().as_uri()
    done = _run("--dump-dom", url)
    assert done.returncode == 0, done.stderr[-2000:]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTIFACTS / f"{name}.png"
    taken = _run(f"--window-size={size[0]},{size[1]}", f"--screenshot={shot}", url)
    assert taken.returncode == 0 and shot.exists(), taken.stderr[-2000:]
    return Rendered(done.stdout, shot)


def not_blank(screenshot: Path) -> tuple[float, float]:
    """The shares of the screenshot's pixels that are not the page's white background, and
    that are in colour (the plots' lines and zones: the text and the tables are grey)."""
    from matplotlib.image import imread

    pixels = imread(screenshot)[..., :3]
    colour = pixels.max(axis=-1) - pixels.min(axis=-1)
    return float(np.mean(np.any(pixels < 0.9, axis=-1))), float(np.mean(colour > 0.25))
