"""report.html (cosim/figures/report.py, study_report.py): a run's, a comparison's and a
suite's, loaded in headless Chromium (tests/browser.py); `selfmotion report DIR`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from browser import Rendered, needs_chromium, not_blank, render

import selfmotion
from selfmotion.cosim.cli import main
from selfmotion.cosim.config import ConfigError
from selfmotion.cosim.figures.report import FRAMES

EXAMPLES = Path(__file__).parent.parent / "examples"
FIG5 = EXAMPLES / "paper_fig5_extended_jacobian.toml"
MAX_BYTES = 5_000_000
"""The issue's bound on a run's report."""


def _quick(fmu_path: Path) -> dict[str, object]:
    return {"output.plots": False, "stability.check": False, "fmu.path": str(fmu_path)}


def _drawn(page: Path, name: str, figures: int) -> Rendered:
    """The page rendered: no script error, every figure drawn by Plotly, a screenshot that
    is not blank."""
    rendered = render(page, name)
    assert rendered.errors() == "", rendered.errors()
    assert rendered.attribute("body", "drawn") == str(figures)
    assert rendered.count('class="main-svg"') >= figures  # Plotly's own elements, drawn
    ink, colour = not_blank(rendered.screenshot)
    assert ink > 0.01 and colour > 0.002, (ink, colour)
    return rendered


@needs_chromium
def test_a_runs_report_animates_the_arm_and_plots_every_series(fmu_path: Path,
                                                               tmp_path: Path) -> None:
    run = selfmotion.run(FIG5, tmp_path / "fig5", overrides=_quick(fmu_path), log=None)
    page = run.report_path
    assert page is not None and page.stat().st_size <= MAX_BYTES
    rendered = _drawn(page, "run-fig5", 2)
    dom = rendered.dom
    frames = rendered.attribute("arm", "frames")  # the frames Plotly holds
    assert frames is not None and 0.9 * FRAMES <= int(frames) <= FRAMES + 3  # + jumps
    assert dom.count("slider-container") == 1 and "worst clearance" in dom
    for series in ("obstacle.upper_arm", "virtual.hand", "tau3", "singularity_margin", "|e|"):
        assert series in dom, series
    for table in ("Verdict", "Stability check", "What ran", "compiled"):
        assert table in dom


def test_a_report_is_written_unless_asked_not_and_can_be_written_again(
        fmu_path: Path, tmp_path: Path) -> None:
    """output.report = false leaves it out; `selfmotion report DIR` writes it from the run
    folder (a refused run's: its tables alone); any other folder is refused (exit 2)."""
    quiet = selfmotion.run(FIG5, tmp_path / "off", overrides={**_quick(fmu_path),
                                                               "output.report": False},
                           log=None)
    assert quiet.report_path is None
    assert main(["report", str(tmp_path / "off")]) == 0
    assert (tmp_path / "off" / "report.html").stat().st_size > 1_000_000
    refused = selfmotion.run(FIG5, tmp_path / "refused", overrides={
        "fmu.path": str(fmu_path), "output.plots": False, "cosim.step": 0.05},
        check=False, log=None)
    assert refused.summary.status == "refused" and refused.report_path is not None
    text = refused.report_path.read_text()
    assert "No rows" in text and "UNSTABLE" in text
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert main(["report", str(tmp_path / "missing")]) == 2


@needs_chromium
def test_a_comparisons_report_overlays_its_variants_and_links_their_reports(
        fmu_path: Path, tmp_path: Path) -> None:
    study = selfmotion.compare(FIG5, variants=["pseudo-inverse", "extended-jacobian"],
                               overrides=_quick(fmu_path), out=tmp_path / "cmp", log=None)
    dom = _drawn(study.folder / "report.html", "comparison-fig5", 2).dom
    for variant in ("pseudo-inverse", "extended-jacobian"):
        assert f'href="{variant}/report.html"' in dom
        assert (study.folder / variant / "report.html").exists()
    assert "Success by controller" in dom and "sortable" in dom


@needs_chromium
def test_a_suites_report_has_success_by_controller_and_every_run(fmu_path: Path,
                                                                 tmp_path: Path) -> None:
    study = selfmotion.suite(2, 3, "pseudo-inverse,qp", overrides=_quick(fmu_path),
                             out=tmp_path / "suite", workers=0, log=None)
    dom = _drawn(study.folder / "report.html", "suite", 1).dom
    assert "Success by controller" in dom and "Errors and clearances" in dom
    assert dom.count("<tr>") >= len(study.rows) + 2
    for row in study.rows:  # each run listed, with a link (its summary: suites write no
        assert f'href="{row["task"]}-{row["controller"]}/summary.json"' in dom  # reports)


def test_an_animation_is_the_arm_along_the_run_in_real_time(fmu_path: Path,
                                                            tmp_path: Path) -> None:
    """output.animation = "gif": one frame per 1/25 s of the 2 s run (and the first), the
    arm drawn on each; an unknown format is a config error; "mp4" without ffmpeg is a
    warning that names it, the run stands."""
    import shutil

    from PIL import Image

    from selfmotion.cosim.figures.animation import FPS

    run = selfmotion.run(FIG5, tmp_path / "gif", overrides={
        **_quick(fmu_path), "output.animation": "gif", "output.report": False}, log=None)
    with Image.open(run.folder / "animation.gif") as gif:
        assert gif.n_frames == int(2.0 * FPS) + 1
        first = np.asarray(gif.convert("RGB"), dtype=float)
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"), dtype=float)
    assert np.abs(first - last).mean() > 0.5  # the arm moved
    with pytest.raises(ConfigError, match="animation"):
        selfmotion.load_config(FIG5, {"output.animation": "avi"})
    if shutil.which("ffmpeg") is None:
        mp4 = selfmotion.run(FIG5, tmp_path / "mp4", overrides={
            **_quick(fmu_path), "output.animation": "mp4"}, log=None)
        assert any("ffmpeg" in w for w in mp4.summary.warnings), mp4.summary.warnings


def test_a_name_in_a_figure_cannot_end_the_pages_script() -> None:
    """The figures' JSON sits in a <script>: a "</script>" in any of its strings is written
    as \\u003c/script> (which JSON reads back the same), so the page has its own two
    closing tags and no more; HTML text is escaped."""
    from selfmotion.cosim.figures.report import page, table

    hostile = "</script><img src=x onerror=alert(1)>"
    text = page(hostile, table(["a"], [[hostile]]), {"f": {"data": [{"name": hostile}],
                                                           "layout": {}}})
    assert text.count("</script>") == 2 and "<img" not in text


def test_a_failed_runs_report_names_each_failure_and_survives_bad_rows(
        fmu_path: Path, tmp_path: Path) -> None:
    """Fig. 2 fails both clearances (a limit of 0, which is not "off"): the verdict table
    names each; its animation stops at the last finite row of a run whose rows end in
    NaN (as a diverged one's may); a results.csv cut short is refused (exit 2), named."""
    from selfmotion.cosim.figures.animation import animate_run
    from selfmotion.cosim.run.task import protected_circles
    from selfmotion.cosim.studies.report import _config, scene_of

    fig2 = selfmotion.run(EXAMPLES / "paper_fig2_pinv.toml", tmp_path / "fig2",
                          overrides=_quick(fmu_path), check=False, log=None)
    text = (fig2.folder / "report.html").read_text(encoding="utf-8")
    verdict = text.split("<h2>The run</h2>")[0]
    for failed in ("min_clearance_m.obstacle", "min_clearance_m.virtual"):
        assert f"<td>{failed}</td>" in verdict
    assert verdict.count("FAIL") == 3  # the heading's and the two rows'
    rows = (fig2.folder / "results.csv").read_text().splitlines()
    nan_row = ",".join([rows[-1].split(",")[0]] + ["nan"] * (len(rows[0].split(",")) - 1))
    (fig2.folder / "results.csv").write_text("\n".join([*rows[:500], nan_row]) + "\n")
    cfg = _config(fig2.folder)
    scene = scene_of(cfg, protected_circles(cfg), (), False, "gif")
    assert animate_run(fig2.folder, scene).stat().st_size > 10_000
    (fig2.folder / "results.csv").write_text("\n".join(rows[:3]) + "\n0.003,1.2,")
    assert main(["report", str(fig2.folder)]) == 2


def test_the_api_compares_variants_of_a_loaded_config(fmu_path: Path, tmp_path: Path) -> None:
    cfg = selfmotion.load_config(FIG5, _quick(fmu_path))
    study = selfmotion.compare(cfg, variants=["pseudo-inverse", "qp"], out=tmp_path / "cmp",
                               log=None)
    assert [r["controller"] for r in study.rows] == ["pseudo-inverse", "qp"]
    with pytest.raises(ConfigError, match="not the string"):
        selfmotion.compare(cfg, variants="qp", out=tmp_path / "x", log=None)
