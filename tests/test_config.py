"""Configuration errors exit with status 2 and name the key."""

from __future__ import annotations

import dataclasses
import os
import re
import typing
from pathlib import Path

import pytest

from selfmotion.controllers.settings import bound_of
from selfmotion.cosim.cli import main
from selfmotion.cosim.config import (
    FMU_PARAMETERS,
    ConfigError,
    RunConfig,
    load_config,
)
from selfmotion.cosim.config.decode import bounds_table, inner, sections
from selfmotion.cosim.config.sections import ObstacleConfig, PlantConfig
from selfmotion.fmu.variables import fmu_variables
from selfmotion.robot.presets import PRESETS

EXAMPLE = Path(__file__).parent.parent / "examples" / "paper_fig2_pinv.toml"


def test_example_loads() -> None:
    cfg = load_config(EXAMPLE)
    assert cfg.name == "paper_fig2_pinv"
    assert cfg.controller.kp == 12500 and cfg.controller.damping == pytest.approx(12500**0.5)
    assert cfg.obstacles[0].rho == (0.02, 0.07, 0.001)


@pytest.mark.parametrize(("overrides", "message"), [
    (["cosim.step=0"], "cosim.step: must be > 0"),
    (["cosim.step=-0.001"], "cosim.step: must be > 0"),
    (["cosim.stepsize=0.001"], "cosim.stepsize: unknown key"),
    (["cosim.coupling=gauss"], "cosim.coupling: must be one of gauss-seidel, jacobi"),
    (["trajectory.radius='big'"], "trajectory.radius: expected a number"),
    (["trajectory.center=[2.0, 2.0]"], "trajectory: unreachable"),
    (["trajectory.center=[0.7]"], "trajectory.center: needs 2 entries, one per coordinate of "
                                  "puma560 "),
    (["trajectory.normal=[0, 0, 1]"], "trajectory.normal: puma560 is a planar arm"),
    (["robot.preset=panda"], "trajectory.center: needs 3 entries, one per coordinate of "
                             "panda "),
    (["robot.preset=panda", "trajectory.center=[0.5, 0, 0.5]", "obstacles.0.center=[1, 2]"],
     "obstacles[0].center: needs 3 entries"),
    (["robot.preset=panda", "trajectory.center=[0.5, 0, 0.5]", "trajectory.normal=[0, 0, 0]"],
     "trajectory.normal: must not be zero"),
    (["robot.preset=panda", "trajectory.center=[0.5, 0, 0.5]", "trajectory.start=[0, 0, 2]",
      "trajectory.normal=[0, 0, -1]"], "trajectory.start: [0.0, 0.0, 2.0] must not be "
                                       "zero or along the normal"),
    (["robot.preset=puma560-6", "trajectory.center=[0.5, 0, 0.7]", "obstacles=[]",
      "trajectory.orientation=[0, 0, 0]"], "trajectory.orientation: puma560-6 has 6 joints"),
    (["robot.preset=panda", "trajectory.center=[0.5, 0, 0.5]", "obstacles=[]",
      "virtual_obstacle.rho=[0.2, 0.1, 0.1, 0.1, 0.01]"],
     "virtual_obstacle.safety_distance: 0.03 m is not more than panda's hand capsule"),
    (["controller.type=magic"], "controller.type: unknown controller 'magic'"),
    (["controller.kp=nan"], "controller.kp: must be finite"),
    (["plant.rotor_inertia=1"], "plant.rotor_inertia: expected true or false"),
    (["obstacles.0.radius=-0.1"], "obstacles[0].radius: must be > 0"),
    (["obstacles.3.radius=0.1"], "obstacles.3 is not an index"),
    (["cosim.step"], "expected KEY=VALUE"),
    (["cosim.step=5"], "cosim.step: 5.0 s is longer than the run"),
])
def test_bad_values_name_the_key(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
        load_config(EXAMPLE, overrides)


def test_set_overrides_with_validation() -> None:
    cfg = load_config(EXAMPLE, ["cosim.step=0.002", "cosim.coupling=jacobi",
                                "controller.model.rotor_inertia=false"])
    assert cfg.cosim.step == 0.002 and cfg.cosim.coupling == "jacobi"
    assert cfg.controller_parameters.rotor_inertia is False
    assert cfg.plant_parameters.rotor_inertia is True


def test_bad_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[cosim]\nstep = 0.001\nunknown = 3\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "cosim.unknown: unknown key" in err
    assert not (tmp_path / "out").exists()
    bad.write_text("[cosim\n")
    assert main(["run", str(bad)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["stability", str(EXAMPLE), "--set", "cosim.step=0"]) == 2


def test_help_explains_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["--help"], ["run", "--help"], ["stability", "--help"], ["fmu", "build",
                                                                         "--help"]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 0
    out = capsys.readouterr().out
    assert "--force" in out and "--set" in out and "Exit status" in out


# ---------------------------------------------------------------- issue 13: every bad input


def _match(fragment: str) -> str:
    return re.escape(fragment)


@pytest.mark.parametrize(("overrides", "message"), [
    (["trajectory.radius=" + "9" * 400],
     "trajectory.radius: an integer of 400 digits is too large for a number"),
    (["plant.gravity=-" + "9" * 400],
     "plant.gravity: a negative integer of 400 digits is too large"),
    (["cosim.step=" + "9" * 5000],
     "--set cosim.step: not a value: an integer of more than 4300 digits"),
    (["qp.max_iter=9223372036854775807"],
     "qp.max_iter: 9223372036854775807 is more than the maximum 100000"),
    (["qp.max_iter=" + "9" * 400], "qp.max_iter: an integer of 400 digits is more than"),
    (["qp.check_termination=10000000"],
     "qp.check_termination: 10000000 is more than the maximum 100000"),
    (["qp.max_iter=0"], "qp.max_iter: must be > 0, got 0"),
    (["stability.points=1000000000"],
     "stability.points: 1000000000 is more than the maximum 2000"),
    (["stability.points=0"], "stability.points: 0 is less than the minimum 1"),
    (["cosim.step=1e-300"], "cosim.step: 1e-300 s gives 2e+300 communication steps over the "
                            "run's 2 s (trajectory.duration), more than the maximum 1000000"),
    (["cosim.duration=1e300"], "cosim.duration: 1e+300 s is more than the maximum 1e+06 s"),
    (["cosim.duration=100000"], "cosim.step: 0.001 s gives 1e+08 communication steps over the "
                                "run's 100000 s (cosim.duration), more than the maximum 1000000"),
    (["cosim.duration=1e-300"], "cosim.duration: 1e-300 s is less than the minimum 1e-06 s"),
    (["trajectory.duration=1e-300"],
     "trajectory.duration: 1e-300 s is less than the minimum 0.001 s"),
    (["trajectory.duration=0.0015"], "(trajectory.duration; 1.5 steps)"),
    (["cosim.duration=0.0005"], "cosim.step: 0.001 s is longer than the run (0.0005 s, "
                                "cosim.duration)"),
    (["plant.internal_step=1e-10"],
     "plant.internal_step: 1e-10 s is less than the FMU's minimum 1e-09 s"),
    (["plant.internal_step=1e-9"],
     "plant.internal_step: 1e-09 s needs 1000000 RK4 sub-steps per communication step of "
     "0.001 s (cosim.step), more than the FMU's 10000"),
    (["plant.internal_step=1e-7", "cosim.duration=20", "trajectory.duration=20"],
     "plant.internal_step: 1e-07 s gives 2e+08 RK4 sub-steps in the FMU over the run's "
     "20 s (cosim.duration), 10000 per communication step of 0.001 s (cosim.step), more "
     "than the maximum 100000000"),
    (["plant.internal_step=2"], "plant.internal_step: 2.0 s is more than the FMU's maximum 1 s"),
    (["plant.gravity=1e308"], "plant.gravity: 1e+308 m/s2 is more than the FMU's maximum 1000"),
    (["plant.gravity=-1e308"], "plant.gravity: -1e+308 m/s2 is less than the FMU's minimum "
                               "-1000"),
    (["plant.payload_mass=1e30"],
     "plant.payload_mass: 1e+30 kg is more than the FMU's maximum 1000 kg"),
    (["plant.payload_mass=-1"], "plant.payload_mass: must be >= 0 kg, got -1.0"),
    (["plant.tool_length=-0.1"], "plant.tool_length: must be >= 0 m, got -0.1"),
    (["plant.tool_length=5e-324"], "plant.tool_length: 5e-324 m leaves puma560's last link"),
    (["plant.tool_length=1e10"], "plant.tool_length: 10000000000.0 m is more than the FMU's "
                                 "maximum 10 m"),
    (["controller.model.gravity=1e308"],
     "controller.model.gravity: 1e+308 m/s2 is more than the FMU's maximum 1000"),
    (["controller.model.payload_mass=1e30"], "controller.model.payload_mass: 1e+30 kg is more"),
    (["controller.kp=1e100"], "controller.kp: 1e+100 1/s² is more than the maximum 1e+09 1/s²"),
    (["controller.kp=0"], "controller.kp: must be > 0 1/s², got 0.0"),
    (["controller.kv=1e308"], "controller.kv: 1e+308 1/s is more than the maximum 100000 1/s"),
    (["controller.kv=-1"], "controller.kv: must be >= 0 1/s, got -1.0"),
    (["gradient_projection.null_gain=1e308"],
     "gradient_projection.null_gain: 1e+308 1/s² is more than the maximum 1e+09"),
    (["extended_jacobian.null_damping=1e6"],
     "extended_jacobian.null_damping: 1000000.0 1/s is more than"),
    (["extended_jacobian.singularity_threshold=2"],
     "extended_jacobian.singularity_threshold: 2.0 is more than the maximum 1"),
    (["qp.k0=1e300"], "qp.k0: 1e+300 1/s² is more than the maximum 1e+09"),
    (["qp.k1=1e300"], "qp.k1: 1e+300 1/s is more than the maximum 100000"),
    (["qp.slack_linear=1e300"], "qp.slack_linear: 1e+300 is more than the maximum 1e+12"),
    (["qp.torque_limits=[1e300, 1, 1]"], "qp.torque_limits[0]: 1e+300 N·m is more than"),
    (["qp.torque_limits=[1, 0, 1]"], "qp.torque_limits[1]: must be > 0 N·m, got 0.0"),
    (["qp.torque_limits=[1, 1]"], "qp.torque_limits: needs 3 entries, one per joint of "
                                  "puma560 (robot.preset), got 2"),
    (["plant.q0=[0.1, 0.2, 0.3, 0.4]"], "plant.q0: needs 3 entries"),
    (["robot.preset=planar-4r"], "obstacles[0].rho: needs 4 entries, one per link of "
                                 "planar-4r"),
    (["robot.preset=puma"], "robot.preset: unknown robot 'puma'; one of puma560, planar-4r, "
                            "planar-7r"),
    (["plant.tool_length=0"], "plant.tool_length: 0.0 m leaves puma560's last link segment 0 mm "
                              "long; it must be at least 1 mm"),
    (["controller.model.tool_length=0.0005"], "controller.model.tool_length: 0.0005 m leaves"),
    (["watch.max_torque_Nm=1e6"],
     "watch.max_torque_Nm: 1000000.0 N·m is more than the maximum 100000 N·m"),
    (["watch.max_error_energy=1e300"], "watch.max_error_energy: 1e+300 m²/s² is more than"),
    (["watch.max_tracking_error_m=100"], "watch.max_tracking_error_m: 100.0 m is more than"),
    (["obstacles.0.center=[1e300, 0]"],
     "obstacles[0].center[0]: 1e+300 m is more than the maximum 10 m"),
    (["obstacles.0.center=[0, -11]"], "obstacles[0].center[1]: -11.0 m is less than the "
                                      "minimum -10 m"),
    (["obstacles.0.radius=1e30"], "obstacles[0].radius: 1e+30 m is more than the maximum 10 m"),
    (["obstacles.0.rho=[0, -1, 0]"], "obstacles[0].rho[1]: must be >= 0, got -1.0"),
    (["obstacles.0.rho=[0, 1e300, 0]"], "obstacles[0].rho[1]: 1e+300 is more than the maximum"),
    (["virtual_obstacle.rho=[1e300, 0, 0]"], "virtual_obstacle.rho[0]: 1e+300 is more than"),
    (["trajectory.radius=1e300"], "trajectory.radius: 1e+300 m is more than the maximum 10 m"),
    (["trajectory.center=[1e300, 0]"], "trajectory.center[0]: 1e+300 m is more than the "
                                       "maximum 10 m"),
    (["trajectory.center=[5, 5]"], "trajectory: unreachable"),
    (["trajectory.center=[5, 5]"], "(trajectory.center, trajectory.radius, plant.tool_length)"),
    (["plant.q0=[1e300, 0, 0]"], "plant.q0[0]: 1e+300 rad is more than the maximum 100 rad"),
    (["plant.q0=[0, 0, nan]"], "plant.q0[2]: must be finite"),
    (["output.arm_every_s=1e300"], "output.arm_every_s: 1e+300 s is more than the maximum"),
    (["requirements.min_clearance_m=-1e300"], "requirements.min_clearance_m: -1e+300 m is less"),
    (["requirements.max_abs_y=0"], "requirements.max_abs_y: must be > 0, got 0.0"),
    (["name=../x"], "name: must be 1 to 100 ASCII letters, digits, '-', '_' or '.' (a folder "
                    "name, not '.' or '..'), got '../x'"),
    (["name=/tmp/x"], "name: must be"),
    (["name='$x^$'"], "name: must be"),
    (["name=''"], "name: must be"),
    (["name=.."], "got '..'"),
    (["name=."], "got '.'"),
    (["name=" + "a" * 101], "name: must be"),
    (["name='run one'"], "name: must be"),
    (["name='é'"], "name: must be"),
    (["name=1"], "name: expected a string, got 1"),
    (["obstacles.0.name='a/b'"], "obstacles[0].name: must be 1 to 100 ASCII letters"),
    (["obstacles.0.name=''"], "obstacles[0].name: must be"),
    (["obstacles.1.radius=0.04"], "obstacles[1].name: 'obstacle' is also the name of "
                                  "obstacles[0]; names must be unique"),
    (["obstacles.1.name=virtual"], "obstacles[1].name: 'virtual' is the virtual obstacle's"),
    (["obstacles.2.name=x"], "--set obstacles.2.name: obstacles.2 is not an index of a list "
                             "of 1 (or 1, to add one)"),
    (["obstacles.x.name=x"], "--set obstacles.x.name: obstacles.x is not an index"),
    (["obstacles.0=1"], "--set obstacles.0: the last part must name a key, not a list index"),
    (["obstacles=1"], "obstacles: expected an array of tables ([[obstacles]])"),
    (["name.x=1"], "--set name.x: name is not a table"),
    (["cosim=1"], "cosim: expected a table, got 1"),
    (["cosim..step=1"], "--set cosim..step: a part of the dotted key is empty"),
    ([".=1"], "--set .: a part of the dotted key is empty"),
    (["=1"], "expected KEY=VALUE"),
    (["requirements.zones.0.name=virtual"],
     "requirements.zones[0].min_clearance_m: required (expected number)"),
    (["requirements.zones=[{name = 'virtual', min_clearance_m = 1e300}]"],
     "requirements.zones[0].min_clearance_m: 1e+300 m is more than the maximum 10 m"),
    (["requirements.zones.0.name=nowhere", "requirements.zones.0.min_clearance_m=0"],
     "requirements.zones[0].name: no protected zone 'nowhere'"),
    (["fmu.path=''"], "fmu.path: must not be empty"),
    (["fmu.path=\"a\\u0000b\""], "fmu.path: must not contain a NUL character"),
    (["fmu.path=" + "a" * 300], "fmu.path: has a part of 300 bytes, more than the maximum 255"),
    (["fmu.path='" + "a/" * 2100 + "'"], "fmu.path: 4200 bytes long, more than the maximum "
                                          "4095"),
    (["fmu.path=/"], "fmu.path: '/' is a folder, not an FMU file"),
    (["output.folder=''"], "output.folder: must not be empty"),
    (["output.folder=" + "b" * 256], "output.folder: has a part of 256 bytes"),
    (["cosim.step=1979-05-27"], "cosim.step: expected a number, got datetime.date(1979, 5, 27)"),
    (["cosim.step=" + "[" * 5000 + "]" * 5000], "--set cosim.step: not a value: nested too deeply"),
])
def test_every_bad_value_names_its_key(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=_match(message)):
        load_config(EXAMPLE, overrides)


@pytest.mark.parametrize("overrides", [
    ["name=pseudo-inverse"], ["name=a.b_c-1"], ["name=" + "a" * 100], ["name=.hidden"],
    ["plant.internal_step=1e-6"], ["plant.gravity=-9.81"], ["plant.payload_mass=1000"],
    ["controller.kp=1e9", "controller.kv=1e5"], ["qp.max_iter=100000"],
    ["stability.points=2000"], ["watch.max_torque_Nm=1e5"],
    ["cosim.step=2e-6"],  # 1e6 steps, the maximum
    ["obstacles.0.radius=0.04"],
    ["obstacles.1.name=pillar", "obstacles.1.center=[0.3, 0.5]", "obstacles.1.radius=0.02"],
    ["requirements.zones.0.name=virtual", "requirements.zones.0.min_clearance_m=-0.01"],
    ["requirements.zones.0.name=obstacle", "requirements.zones.0.min_clearance_m=0",
     "requirements.zones.1.name=virtual", "requirements.zones.1.min_clearance_m=0"],
])
def test_values_at_the_bounds_are_accepted(overrides: list[str]) -> None:
    assert isinstance(load_config(EXAMPLE, overrides), RunConfig)


def test_set_indexes_default_obstacles_of_a_file_without_them(tmp_path: Path) -> None:
    bare = tmp_path / "bare.toml"
    bare.write_text('name = "bare"\n')
    cfg = load_config(bare, ["obstacles.0.radius=0.04"])
    assert cfg.obstacles == (ObstacleConfig(radius=0.04),)
    cfg = load_config(bare, ["obstacles.1.name=pillar", "obstacles.1.center=[0.3, 0.5]"])
    assert [o.name for o in cfg.obstacles] == ["obstacle", "pillar"]
    assert cfg.obstacles[0] == ObstacleConfig()
    with pytest.raises(ConfigError, match=_match("obstacles[1].name: 'obstacle' is also")):
        load_config(bare, ["obstacles.1.radius=0.04"])


def test_a_byte_order_mark_is_read_past(tmp_path: Path) -> None:
    """A config saved with a UTF-8 byte-order mark (Windows editors write one) reads as the
    same file without it, as most TOML readers take it (it was "Invalid statement (at
    line 1, column 1)")."""
    text = '[trajectory]\nradius = 0.2\n'
    plain, marked = tmp_path / "plain.toml", tmp_path / "marked.toml"
    plain.write_text(text)
    marked.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_config(marked).trajectory == load_config(plain).trajectory
    assert load_config(marked).trajectory.radius == 0.2


def test_bad_config_files_are_config_errors(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    latin = tmp_path / "latin.toml"
    latin.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ConfigError, match=_match("latin.toml: not UTF-8 text (byte 11: invalid "
                                                 "continuation byte); TOML files are UTF-8")):
        load_config(latin)
    with pytest.raises(ConfigError, match=_match(f"{tmp_path}: is a folder, not a config file")):
        load_config(tmp_path)
    with pytest.raises(ConfigError, match=_match("/dev/zero: not a regular file")):
        load_config("/dev/zero")  # a file that never ends
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match=_match(f"{fifo}: not a regular file")):
        load_config(fifo)  # would block with no writer
    huge = tmp_path / "huge.toml"
    huge.write_text("[cosim]\nstep = " + "9" * 400 + "\n")
    with pytest.raises(ConfigError, match="cosim.step: an integer of 400 digits is too large"):
        load_config(huge)
    huge.write_text("[cosim]\nstep = " + "9" * 5000 + "\n")
    with pytest.raises(ConfigError,
                       match="huge.toml: not valid TOML: an integer of more than 4300 digits"):
        load_config(huge)
    huge.write_text("v = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match="huge.toml: not valid TOML: nested too deeply"):
        load_config(huge)
    zones = tmp_path / "zones.toml"
    zones.write_text('[[requirements.zones]]\nname = "virtual"\n')
    with pytest.raises(ConfigError, match=_match("requirements.zones[0].min_clearance_m: "
                                                 "required")):
        load_config(zones)
    with pytest.raises(ConfigError, match="a\x00b.toml: cannot be read: embedded null byte"):
        load_config(tmp_path / "a\0b.toml")
    locked = tmp_path / "locked.toml"
    locked.write_text("")

    def refuse(self: Path, mode: str = "r") -> bytes:
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "open", refuse)  # root reads a chmod-000 file anyway
    with pytest.raises(ConfigError, match=_match(f"{locked}: permission denied")):
        load_config(locked)


def test_cli_exits_2_on_unreadable_files(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"name = '\xff'\n")
    assert main(["run", str(latin)]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err
    assert main(["run", str(tmp_path)]) == 2
    assert "is a folder, not a config file" in capsys.readouterr().err
    assert main(["stability", str(EXAMPLE), "--set", "cosim.step=1e-300"]) == 2
    assert "more than the maximum 1000000" in capsys.readouterr().err


def test_default_name_is_the_stem_made_a_valid_name(tmp_path: Path) -> None:
    for stem, name in (("my run (2)", "my_run__2_"), ("Lauf-ü", "Lauf-_"), ("..", "run"),
                       ("a" * 120, "a" * 100)):
        path = tmp_path / f"{stem}.toml"
        path.write_text("")
        assert load_config(path).name == name
    assert load_config(path, ["name=given"]).name == "given"


def test_paths_in_a_file_are_relative_to_its_folder(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "configs").mkdir()
    path = tmp_path / "configs" / "run.toml"
    path.write_text('[fmu]\npath = "../fmus/P.fmu"\n[output]\nfolder = "out/run"\n')
    monkeypatch.chdir(tmp_path)
    cfg = load_config(path)
    assert cfg.fmu.path == str(tmp_path / "fmus" / "P.fmu")
    assert cfg.output.folder == str(tmp_path / "configs" / "out" / "run")
    cfg = load_config("configs/run.toml")  # a relative config path: relative results
    assert (cfg.fmu.path, cfg.output.folder) == ("fmus/P.fmu", "configs/out/run")
    # --set and the defaults stay relative to the working directory.
    cfg = load_config(path, ["fmu.path=here.fmu", "output.folder=there"])
    assert (cfg.fmu.path, cfg.output.folder) == ("here.fmu", "there")
    path.write_text('[fmu]\npath = "/abs/P.fmu"\n')
    cfg = load_config(path)
    assert (cfg.fmu.path, cfg.output.folder) == ("/abs/P.fmu", "runs/run")


def test_examples_use_the_repository_root(monkeypatch: pytest.MonkeyPatch) -> None:
    root = EXAMPLE.parent.parent
    monkeypatch.chdir(root)
    for example in sorted(Path("examples").glob("*.toml")):
        cfg = load_config(example)
        identifier = PRESETS[cfg.robot.preset].model_identifier
        assert cfg.fmu.path == f"build/{identifier}.fmu"
        assert cfg.output.folder == f"runs/{cfg.name}"
    monkeypatch.chdir(root / "tests")
    cfg = load_config(EXAMPLE)
    assert cfg.fmu.path == str(root / "build" / "Puma560Planar.fmu")



def test_the_fmu_path_defaults_to_the_arms_own(tmp_path: Path) -> None:
    path = tmp_path / "run.toml"
    path.write_text('[robot]\npreset = "planar-4r"\n[trajectory]\ncenter = [0.55, 0.1]\n'
                    'radius = 0.2\n[[obstacles]]\ncenter = [0.2, 0.25]\nradius = 0.04\n')
    cfg = load_config(path)
    assert cfg.fmu.path is None and cfg.fmu_path == Path("build/Planar4R.fmu")
    assert load_config(path, ["robot.preset=planar-7r"]).fmu_path == Path("build/Planar7R.fmu")


def test_every_numeric_key_is_bounded() -> None:
    for section, cls in sections(RunConfig, ""):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            tp = inner(hints[f.name])
            numeric = tp in (int, float) or (typing.get_origin(tp) is tuple and all(
                a in (int, float) for a in typing.get_args(tp)))
            if numeric:
                bound = bound_of(cls, f.name)
                assert bound is not None and bound.high is not None, f"{section}.{f.name}"


@pytest.mark.parametrize("name", list(PRESETS))
def test_bounds_come_from_the_fmu(name: str) -> None:
    fmu = {v.name: v for v in fmu_variables(PRESETS[name])}
    for key, fmu_name in FMU_PARAMETERS.items():
        bound = bound_of(PlantConfig, key)
        if fmu[fmu_name].type == "Boolean":
            assert bound is None
            continue
        assert bound is not None
        assert (bound.low, bound.fmu_low) == (fmu[fmu_name].min, True)
        assert (bound.high, bound.fmu_high) == (fmu[fmu_name].max, True)


def test_docs_list_every_bound() -> None:
    docs = (EXAMPLE.parent.parent / "docs" / "config.md").read_text()
    assert bounds_table(RunConfig) in docs, \
        "docs/config.md: paste cosim.config.decode.bounds_table(RunConfig) anew"
