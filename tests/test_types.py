"""The package type-checks: mypy on its four parts and its Python interface, as CI runs it.

mypy resolves `selfmotion.X` through a link named `selfmotion` to the repository's top
folder, the mapping pyproject.toml gives setuptools (docs/design.md); its settings are
pyproject.toml's `[tool.mypy]`.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parent.parent
PARTS = ("robot", "fmu", "controllers", "cosim")


def test_mypy_finds_no_error(tmp_path: Path) -> None:
    (tmp_path / "selfmotion").symlink_to(ROOT, target_is_directory=True)
    packages = [arg for part in PARTS for arg in ("-p", f"selfmotion.{part}")]
    packages += ["-m", "selfmotion", "-m", "selfmotion.api"]
    done = subprocess.run([sys.executable, "-m", "mypy", "--config-file",
                           str(ROOT / "pyproject.toml"), "--cache-dir", str(tmp_path / "cache"),
                           *packages], cwd=tmp_path, capture_output=True, text=True,
                          env={**os.environ, "MYPYPATH": str(tmp_path)}, timeout=900)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
    assert "Success: no issues found" in done.stdout
