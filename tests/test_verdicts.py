"""The verdicts a user (and a CI job) relies on: refusals, infeasible tasks, requirements and
exit codes, each with its message; through the real FMU and the CLI."""

from __future__ import annotations

from pathlib import Path

import pytest

from selfmotion.cosim.checks.requirements import verdict
from selfmotion.cosim.cli import main
from selfmotion.cosim.config import load_config
from selfmotion.robot import PUMA560

from test_cosim import run

EXAMPLES = Path(__file__).parent.parent / "examples"
FIG5 = EXAMPLES / "paper_fig5_extended_jacobian.toml"
QUICK = ("output.plots=false",)


def test_undamped_law_no_step_is_stable(fmu_path: Path, tmp_path: Path) -> None:
    """Kv = 0: the sampled loop grows at every h > 0; the check says so in those words."""
    code, summary = run(fmu_path, tmp_path, "controller.kv=0", *QUICK, config=FIG5)
    stability = summary["stability"]
    assert stability["max_stable_step_s"] == 0.0 and stability["frozen_time_stable"] is False
    # The extended Jacobian's undamped modes: the task and the extended task (self-motion).
    assert any("frozen time has no stable step: at t = " in w and
               "|lambda| >= 1 for every h" in w for w in summary["warnings"])
    assert code == 3 and summary["status"] == "refused"
    assert "frozen time has no stable step" in summary["reason"]
    assert "the finite-horizon gain judges each step" in summary["reason"]


def test_an_accepted_loop_with_no_frozen_time_step_says_both_in_one(fmu_path: Path,
                                                                     tmp_path: Path) -> None:
    """Gradient projection with the obstacle at [0.215, 0.125]: frozen time has no stable
    step at t = 1.25 s (the self-motion grows at 4 1/s there), yet the finite-horizon gain
    bounds it and the run is accepted (and completes, entering the virtual zone: exit 5).
    One warning says both (it said "no step is stable", then that the loop was not refused,
    in two)."""
    code, summary = run(fmu_path, tmp_path, "controller.type=gradient-projection",
                        "obstacles.0.center=[0.215, 0.125]", *QUICK, config=FIG5)
    assert code == 5 and summary["status"] == "completed"
    stability = summary["stability"]
    assert stability["stable"] and stability["max_stable_step_s"] == 0.0
    frozen = [w for w in summary["warnings"] if "frozen" in w]
    assert len(frozen) == 1, frozen
    assert frozen[0].startswith("frozen time has no stable step: at t = ")
    assert "not refused: the finite-horizon gain" in frozen[0]
    assert not any("no step is stable" in w for w in summary["warnings"])


def test_refusal_names_the_test_and_forced_run_diverges(fmu_path: Path,
                                                        tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path / "refused", "cosim.step=0.02", "cosim.duration=2",
                        *QUICK, config=FIG5)
    assert code == 3 and summary["status"] == "refused"
    assert summary["stability"]["refused_by"][0] == "nominal"
    assert "the nominal loop diverges" in summary["reason"] and "--force" in summary["reason"]
    assert "above watch." in summary["reason"] and "at t = " in summary["reason"]
    assert not summary["verdict"]["pass"]
    code, forced = run(fmu_path, tmp_path / "forced", "cosim.step=0.02", *QUICK, config=FIG5,
                       force=True)
    assert code == 4 and forced["status"] == "diverged"
    # The watch's message gives the value and the limit.
    assert "above watch.max_" in forced["reason"] and " = 2000 N.m" in forced["reason"] \
        or "max_tracking_error_m = 0.05 m" in forced["reason"] \
        or "max_error_energy = 100" in forced["reason"]
    assert forced["stability"]["nominal"]["time_s"] == pytest.approx(forced["sim_time_s"])


def test_tracking_requirement_fails_with_exit_5(fmu_path: Path, tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path, "requirements.max_tracking_error_m=1e-7",
                        "cosim.duration=0.5", *QUICK, config=FIG5)
    assert code == 5 and summary["status"] == "completed"
    (failure,) = summary["verdict"]["failed"]
    assert failure["requirement"] == "max_tracking_error_m" and failure["limit"] == 1e-7
    assert failure["value"] == summary["max_tracking_error_m"] > 1e-7
    assert 0 <= failure["time_s"] <= 0.5


def test_zone_overrides_let_the_pseudo_inverse_pass(fmu_path: Path, tmp_path: Path) -> None:
    zones = ('requirements.zones=[{name = "obstacle", min_clearance_m = -0.01}, '
             '{name = "virtual", min_clearance_m = -0.05}]')
    code, summary = run(fmu_path, tmp_path, zones, *QUICK)
    assert code == 0 and summary["verdict"] == {"pass": True, "failed": []}
    assert main(["run", str(FIG5), "--set", 'requirements.zones=[{name = "nowhere", '
                 'min_clearance_m = 0}]']) == 2


def test_joint_range_requirement(fmu_path: Path, tmp_path: Path) -> None:
    """A run that keeps within the ranges passes; the same figures past a range fail
    `joint_range.qi` at the time it was left, only when the requirement is on."""
    code, summary = run(fmu_path, tmp_path, "requirements.joint_range=true",
                        "cosim.duration=0.5", *QUICK, config=FIG5)
    assert code == 0 and all(len(r) == 2 for r in summary["q_range_rad"])
    (lo, hi), = PUMA560.free_joint_limits[2:]
    past = {**summary, "q_range_rad": [*summary["q_range_rad"][:2], [lo, hi + 0.1]],
            "times_s": {**summary["times_s"], "q_max": [0.1, 0.2, 0.3]}}
    on = load_config(FIG5, ["requirements.joint_range=true"])
    failed = verdict(on, past)["failed"]
    assert [(f["requirement"], f["value"], f["limit"], f["time_s"]) for f in failed] == \
        [("joint_range.q3", hi + 0.1, hi, 0.3)]
    assert verdict(load_config(FIG5), past) == {"pass": True, "failed": []}


@pytest.mark.parametrize(("overrides", "kind", "words"), [
    (("obstacles.0.center=[0.49,0.14]", "obstacles.0.radius=0.02"), "path-in-zone",
     ["zone 'obstacle'", "[0.929, 1.071] s", "50 mm inside"]),
    (("obstacles.0.center=[0.02,0.0]",), "shoulder-in-zone", ["shoulder", "'obstacle'"]),
    (("plant.q0=[0.5,-1.2,0.8]",), "start-off-path", ["584.8 mm from x_d(0)"]),
    (("controller.type=qp", "qp.joint_position_limits=true", "plant.q0=[-0.86566, 0.91338, 1.9]"),
     "joint-range",
     ["q3 = 1.9 rad", "[-1.745, 1.745] rad"]),
], ids=["path", "shoulder", "off-path", "joint-range"])
def test_infeasible_task_is_named_exit_2(fmu_path: Path, tmp_path: Path, overrides: tuple,
                                         kind: str, words: list[str],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    code, summary = run(fmu_path, tmp_path, *overrides, *QUICK, config=FIG5)
    assert code == 2 and summary["status"] == "infeasible"
    assert kind in [p["kind"] for p in summary["problems"]]
    err = capsys.readouterr().err
    for w in words:
        assert w in err and w in summary["reason"]


def test_no_start_configuration_names_the_zones(fmu_path: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A zone between the shoulder and the start, over neither the path of the run (0.3 s)
    nor the shoulder: no q0 exists."""
    assert main(["run", str(FIG5), "--out", str(tmp_path), "--quiet", "--set",
                 f"fmu.path={fmu_path}", "--set", "obstacles.0.center=[0.36,0.185]", "--set",
                 "obstacles.0.radius=0.3", "--set", "obstacles.0.safety_distance=0.0",
                 "--set", "cosim.duration=0.3"]) == 2
    err = capsys.readouterr().err
    assert "no start with the tool point at x_d(0) = [0.72, 0.37] m" in err
    assert "(obstacle, virtual)" in err


def test_step_must_divide_the_duration(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(FIG5), "--set", "cosim.step=0.0015"]) == 2
    err = capsys.readouterr().err
    assert "cosim.step: 0.0015 s does not divide the run's duration 2 s" in err


def test_set_adds_an_obstacle(fmu_path: Path, tmp_path: Path) -> None:
    code, summary = run(fmu_path, tmp_path, "obstacles.1.name=pillar",
                        "obstacles.1.center=[0.3,0.5]", "obstacles.1.radius=0.02",
                        "cosim.duration=0.2", *QUICK, config=FIG5)
    assert code == 0 and set(summary["min_clearance_m"]) == {"obstacle", "pillar", "virtual"}
    assert main(["run", str(FIG5), "--set", "obstacles.3.name=x"]) == 2


def test_jacobi_error_is_second_order_in_h(fmu_path: Path, tmp_path: Path) -> None:
    """The controller sees the sample of t_{k−1} with x_d(t_{k−1}): no |ẋ_d|·h lead."""
    errors = {}
    for h in (0.002, 0.004):
        code, summary = run(fmu_path, tmp_path / str(h), f"cosim.step={h}",
                            "cosim.coupling=jacobi", *QUICK, config=FIG5)
        errors[h] = summary["max_tracking_error_m"]
    lead = 0.23 * 3.1416 * 0.004  # |ẋ_d|max · h at 4 ms: 2.9 mm
    assert errors[0.004] < 0.05 * lead
    # Faster than first order (the lead's ratio would be 2); first order is left only at
    # the jump of ẍ_d at T/2, which the law sees one step late (docs/stability.md).
    assert 2.3 < errors[0.004] / errors[0.002] < 6
