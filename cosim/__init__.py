"""The co-simulation master and the `selfmotion` command line."""

from __future__ import annotations

import sys


def main() -> int:
    """The `selfmotion` command (`selfmotion.cosim.cli.main`); Ctrl-C while it starts (its
    imports take about a second) ends it quietly too."""
    try:
        from selfmotion.cosim.cli import main as command

        return command()
    except KeyboardInterrupt:
        print("selfmotion: interrupted (Ctrl-C)", file=sys.stderr)
        return 1
