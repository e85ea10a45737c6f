"""What a run's report.html costs: its size, its time to render in headless Chromium, and
the time it adds to a run, measured side by side.

    python benchmarks/report.py [--rounds 5] [--smoke] [--fmu PATH] [--config TOML]

- **Added to a run**: the Fig. 5 run (examples/paper_fig5_extended_jacobian.toml; its
  stability check and figures off, so that the report is the difference) with
  `output.report = true` and `false`, in alternating rounds; the medians and their
  difference. The report is written after summary.json, in the figures' child process when
  the figures are on (then beside the PNGs, on the other core), here in the run's process.
- **Size** of the report.html written.
- **Render**: `chromium --headless --dump-dom` of the page, the time from navigation start
  until every figure is drawn as the page itself measures it (`data-drawn-ms` on its body:
  Plotly unpacked, parsed, both figures drawn and the frames added), median over rounds; and
  the wall time of the whole browser process.

`--smoke` (for the tests): one round, no browser. Writes only into a temporary folder.
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import selfmotion

ROOT = Path(__file__).resolve().parents[1]
FIG5 = ROOT / "examples" / "paper_fig5_extended_jacobian.toml"


def timed_run(config: Path, out: Path, fmu: Path, report: bool) -> float:
    cfg = selfmotion.load_config(config, {"fmu.path": str(fmu), "output.plots": False,
                                          "stability.check": False, "output.report": report})
    start = time.perf_counter()
    selfmotion.run(cfg, out, log=None, check=False)
    return time.perf_counter() - start


def render(page: Path) -> tuple[float, float]:
    """(ms until drawn, as the page measures it; s of the browser's wall time)."""
    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    if binary is None:
        raise SystemExit("no chromium on this machine (apt-get install chromium)")
    start = time.perf_counter()
    done = subprocess.run([binary, "--headless", "--no-sandbox", "--disable-gpu",
                           "--virtual-time-budget=30000", "--dump-dom", page.as_uri()],
                          capture_output=True, text=True, timeout=300, check=True)
    wall = time.perf_counter() - start
    found = re.search(r'data-drawn-ms="(\d+)"', done.stdout)
    if found is None:
        raise SystemExit(f"{page}: not drawn (no data-drawn-ms)")
    return float(found.group(1)), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument("--fmu", type=Path)
    parser.add_argument("--config", type=Path, default=FIG5)
    args = parser.parse_args()
    rounds = 1 if args.smoke else args.rounds
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        fmu = args.fmu or tmp / "plant.fmu"
        timed_run(args.config, tmp / "warm", fmu, True)  # builds the FMU, compiles the law
        times: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(rounds):
            for report in (False, True):
                times[report].append(timed_run(args.config, tmp / f"r{report}", fmu, report))
        with_report, without = (statistics.median(times[k]) for k in (True, False))
        page = tmp / "rTrue" / "report.html"
        print(f"run without report {without:.3f} s, with {with_report:.3f} s: "
              f"+{with_report - without:.3f} s (median of {rounds})")
        print(f"report.html {page.stat().st_size / 1e6:.2f} MB")
        if args.smoke:
            return
        drawn = [render(page) for _ in range(rounds)]
        print(f"rendered headless: drawn {statistics.median(d[0] for d in drawn) / 1e3:.2f} s "
              f"after navigation (median of {rounds}); the browser process "
              f"{statistics.median(d[1] for d in drawn):.2f} s whole")


if __name__ == "__main__":
    sys.exit(main())
