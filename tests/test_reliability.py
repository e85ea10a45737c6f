"""Nothing lost, nothing left behind: signals, a folder one run at a time, a failed write,
bad FMU files, sweeps that resume truthfully and stop whole, Dask clusters that die with
the sweep. Each through the real CLI, FMU and (where it matters) Dask."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from selfmotion.cosim.cli import main
from selfmotion.cosim.config import load_config
from selfmotion.cosim.run.master import run
from selfmotion.fmu.files import FMUFileError, FMUFiles

from conftest import HELD_RUN

ROOT = Path(__file__).parent.parent
FIG5 = ROOT / "examples" / "paper_fig5_extended_jacobian.toml"
STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_run_outlives_its_test() -> Iterator[None]:
    """A held run (HELD_RUN) that a failed test did not stop is killed with its group."""
    yield
    while STARTED:
        process = STARTED.pop()
        if process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def cli(*args: str, **kwargs) -> subprocess.Popen:  # noqa: ANN003
    """`selfmotion ARGS` in a new session, tagged so that its processes can be found."""
    tag = uuid.uuid4().hex
    process = subprocess.Popen([sys.executable, "-m", "selfmotion", *args], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "SELFMOTION_TEST_TAG": tag},
                               start_new_session=True, **kwargs)
    process.tag = tag
    STARTED.append(process)
    return process


def tagged(tag: str) -> list[int]:
    """Live processes started under this tag (found through /proc/PID/environ)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            if f"SELFMOTION_TEST_TAG={tag}".encode() in (entry / "environ").read_bytes():
                if (entry / "stat").read_text().split()[2] != "Z":
                    found.append(int(entry.name))
    return found


def wait_for(condition, timeout: float = 60.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def none_left(tag: str, timeout: float = 15.0) -> None:
    with contextlib.suppress(AssertionError):
        wait_for(lambda: not tagged(tag), timeout)
    assert tagged(tag) == []


def whole_rows(path: Path) -> int:
    lines = path.read_text().split("\n")
    assert lines[-1] == ""  # the file ends with a whole row
    width = lines[0].count(",")
    assert all(line.count(",") == width for line in lines[1:-1])
    return len(lines) - 2


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc")
def test_one_run_per_folder_and_sigterm_writes_the_summary(fmu_path: Path,
                                                           tmp_path: Path) -> None:
    first = cli("run", str(FIG5), "--out", str(tmp_path), "--quiet",
                "--set", f"fmu.path={fmu_path}", *HELD_RUN)
    results = tmp_path / "results.csv"
    wait_for(lambda: results.exists() and results.stat().st_size > 100_000)
    second = subprocess.run([sys.executable, "-m", "selfmotion", "run", str(FIG5), "--out",
                             str(tmp_path), "--set", f"fmu.path={fmu_path}"],
                            capture_output=True, text=True, timeout=60)
    assert second.returncode == 2
    assert f"in use by pid {first.pid}" in second.stderr
    first.send_signal(signal.SIGTERM)
    assert first.wait(timeout=60) == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "aborted" and summary["reason"] == "terminated (SIGTERM)"
    assert whole_rows(results) >= summary["steps"] > 1000
    none_left(first.tag)  # the writer ended with the run


def test_a_new_run_clears_the_old_one(fmu_path: Path, tmp_path: Path) -> None:
    assert main(["run", str(FIG5), "--out", str(tmp_path), "--quiet", "--set",
                 f"fmu.path={fmu_path}", "--set", "cosim.duration=0.2"]) == 0
    assert (tmp_path / "results.csv").exists() and (tmp_path / "trajectory.png").exists()
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["run", str(FIG5), "--out", str(tmp_path), "--quiet", "--set",
                 f"fmu.path={tmp_path / 'notes.txt'}"]) == 2  # not an FMU
    assert sorted(p.name for p in tmp_path.iterdir()) == [".selfmotion.lock", "notes.txt",
                                                         "report.html", "summary.json"]


def test_a_failed_write_ends_the_run_with_one_message(fmu_path: Path, tmp_path: Path) -> None:
    """A file-size limit stands in for a full disk: results.csv stops at whole rows, the
    summary says why, exit 1, one line on stderr."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_200_000, 1_200_000))  # 1-2 blocks

    done = subprocess.run([sys.executable, "-m", "selfmotion", "run", str(FIG5), "--out",
                           str(tmp_path), "--quiet", "--set", f"fmu.path={fmu_path}",
                           "--set", "stability.check=false", "--set", "cosim.duration=10"],
                          cwd=ROOT, preexec_fn=limit,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "aborted"
    rows = whole_rows(tmp_path / "results.csv")
    assert f"results.csv failed: File too large; its {rows} rows before are on disk" \
        in summary["reason"]
    assert 0 < rows <= summary["steps"]


def test_writers_end_with_their_run(fmu_path: Path, tmp_path: Path) -> None:
    """results.csv's writer thread ends when its run does; no process is left either."""
    cfg = load_config(FIG5, [f"fmu.path={fmu_path}", "cosim.duration=0.1",
                             "stability.check=false", "output.plots=false"])
    for k in range(3):
        assert run(cfg, tmp_path / f"r{k}", log=lambda m: None)["status"] == "completed"
        assert not [t for t in threading.enumerate() if t.name.startswith("writer of ")]
        assert multiprocessing.active_children() == []


def _rewritten(fmu_path: Path, path: Path, xml=None, binary=None) -> None:  # noqa: ANN001
    """A copy of the FMU with its modelDescription.xml or its binary rewritten."""
    with zipfile.ZipFile(fmu_path) as source, zipfile.ZipFile(path, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if xml and item.filename == "modelDescription.xml":
                data = xml(data.decode()).encode()
            elif binary and item.filename.endswith(".so"):
                data = binary(data)
            target.writestr(item, data)


@pytest.mark.parametrize("kind", ["folder", "text", "zip", "fmi1", "fmi3", "guid", "binary"])
def test_what_is_not_an_fmu_is_named(fmu_path: Path, tmp_path: Path, kind: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "plant.fmu"
    if kind == "folder":
        path.mkdir()
    elif kind == "text":
        path.write_text("not an FMU")
    elif kind == "zip":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("readme.txt", "an unrelated zip")
    elif kind in ("fmi1", "fmi3"):  # a version the master does not run; 2.0 labelled 3.0
        _rewritten(fmu_path, path, xml=lambda x: x.replace(
            'fmiVersion="2.0"', f'fmiVersion="{kind[-1]}.0"'))
    elif kind == "guid":
        _rewritten(fmu_path, path, xml=lambda x: x.replace('guid="{', 'guid="{0'))
    else:
        _rewritten(fmu_path, path, binary=lambda x: x[:100])
    out = tmp_path / "out"
    assert main(["run", str(FIG5), "--out", str(out), "--set", f"fmu.path={path}"]) == 2
    err = capsys.readouterr().err
    assert "fmu.path" in err and str(path) in err
    if kind != "folder":  # (a folder is refused with the config, before the run starts)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "invalid"
        assert summary["reason"].startswith(f"fmu.path = '{path}'")
        assert summary["reason"] in err
        assert {"fmi1": "an FMI 1.0 FMU; the plant must be FMI 2.0 or 3.0",
                "fmi3": "not a valid FMI 3.0 model description", "guid": "does not match",
                "binary": "Failed to load shared library"}.get(kind, "") in err


def test_fmu_parameters_outside_the_model_descriptions_range(fmu_path: Path) -> None:
    files = FMUFiles(fmu_path, "fmu.path", 3, 2)
    keys = {"internal_step": "plant.internal_step", "L": "plant.tool_length"}
    files.check_parameters({"internal_step": 1e-3, "L": 0.2}, keys)
    with pytest.raises(FMUFileError, match=r"plant.internal_step: 1e-10 is outside .*1e-09"):
        files.check_parameters({"internal_step": 1e-10}, keys)


@pytest.mark.parametrize("out", ["/dev/null", "/proc/selfmotion/out", "FILE", "/", "LONG"])
def test_unusable_output_folders(fmu_path: Path, tmp_path: Path, out: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    if out == "FILE":
        out = str(tmp_path / "a-file")
        Path(out).write_text("")
    if out == "LONG":
        out = str(tmp_path / ("n" * 300))
    for command in ("run", "stability", "compare"):
        assert main([command, str(FIG5), "--out", out, "--set", f"fmu.path={fmu_path}"]) == 2
        assert f"folder {out}: " in capsys.readouterr().err


def test_an_empty_out_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["run", str(FIG5), "--out", ""])
    assert stop.value.code == 2 and "--out: an empty path" in capsys.readouterr().err


def test_sweep_resumes_only_what_ended_with_the_same_config(fmu_path: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    argv = ["sweep", str(FIG5), "--grid", "controller.kp=10000,12500", "--workers", "0",
            "--out", str(tmp_path), "--set", f"fmu.path={fmu_path}", "--set",
            "cosim.duration=0.2", "--set", "output.plots=false"]
    assert main(argv) == 0
    assert main(argv) == 0
    assert "resuming: 2 of 2 points already done" in capsys.readouterr().err
    summary = tmp_path / "p001" / "summary.json"
    aborted = {**json.loads(summary.read_text()), "status": "aborted"}
    summary.write_text(json.dumps(aborted))
    assert main(argv) == 0
    assert "resuming: 1 of 2 points" in capsys.readouterr().err
    assert json.loads(summary.read_text())["status"] == "completed"
    (tmp_path / "p000" / "point.json").write_bytes(b"\xff\xfe")  # garbled: run again
    assert main(argv) == 0
    assert "resuming: 1 of 2 points" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0  # a refused point would run now: all run again
    assert "resuming" not in capsys.readouterr().err
    assert main([*argv, "--set", "trajectory.radius=0.22"]) == 0  # another task: both again
    assert "resuming" not in capsys.readouterr().err
    assert json.loads(summary.read_text())["config"]["trajectory"]["radius"] == 0.22


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc")
def test_ctrl_c_stops_the_whole_sweep(fmu_path: Path, tmp_path: Path) -> None:
    sweep = cli("sweep", str(FIG5), "--grid", "controller.kp=10000,12500,15000",
                "--workers", "0", "--out", str(tmp_path), "--set", f"fmu.path={fmu_path}",
                *HELD_RUN)
    wait_for(lambda: (tmp_path / "p000" / "results.csv").exists()
             and (tmp_path / "p000" / "results.csv").stat().st_size > 100_000)
    os.killpg(sweep.pid, signal.SIGINT)
    assert sweep.wait(timeout=60) == 1
    err = sweep.stderr.read()
    assert "sweep stopped: interrupted (Ctrl-C)" in err and "Traceback" not in err
    assert json.loads((tmp_path / "p000" / "summary.json").read_text())["status"] == "aborted"
    assert not (tmp_path / "p001").exists()
    none_left(sweep.tag)


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc")
def test_a_killed_dask_sweep_leaves_no_process(fmu_path: Path, tmp_path: Path) -> None:
    sweep = cli("sweep", str(FIG5), "--grid", "controller.kp=10000,12500,15000",
                "--workers", "2", "--out", str(tmp_path), "--set", f"fmu.path={fmu_path}",
                *HELD_RUN)
    wait_for(lambda: any((tmp_path / p / "results.csv").exists() for p in ("p000", "p001")),
             timeout=120)
    assert len(tagged(sweep.tag)) >= 3  # the sweep, its workers and their writers
    os.kill(sweep.pid, signal.SIGKILL)
    sweep.wait()
    none_left(sweep.tag, timeout=30)


@pytest.mark.parametrize("address, message", [
    ("", "expected SCHEME://HOST:PORT"),
    ("file:///etc/passwd", "expected SCHEME://HOST:PORT"),
    ("tcp://10.0.0.5", "needs a host and a port"),
    ("tcp://10.0.0.5:99999", "Port out of range"),
    ("tcp://127.0.0.1:9", "cannot connect"),
])
def test_bad_schedulers(tmp_path: Path, address: str, message: str,
                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(FIG5), "--grid", "controller.kp=1e4", "--scheduler", address,
                 "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_negative_workers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(FIG5), "--grid", "controller.kp=1e4", "--workers", "-1",
                 "--out", str(tmp_path)]) == 2
    assert "--workers: must be 0 to" in capsys.readouterr().err


def test_compare_gives_each_variant_its_own_folder(fmu_path: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    twin = tmp_path / "twin" / FIG5.name  # another file, the same name
    twin.parent.mkdir()
    twin.write_text(FIG5.read_text())
    out = tmp_path / "out"
    common = ["--out", str(out), "--set", f"fmu.path={fmu_path}", "--set",
              "cosim.duration=0.1", "--set", "output.plots=false"]
    assert main(["compare", str(FIG5), str(twin), *common]) == 0
    assert (out / FIG5.stem / "summary.json").exists()
    assert (out / f"{FIG5.stem}-2" / "summary.json").exists()
    main(["compare", str(FIG5), "--variants", "pseudo-inverse", *common])
    assert not (out / f"{FIG5.stem}-2").exists()  # the earlier comparison's
    for variants in ("pseudo-inverse,pseudo-inverse", "", ","):
        assert main(["compare", str(FIG5), "--variants", variants, *common]) == 2
        assert "controller types, each once" in capsys.readouterr().err
    assert main(["compare", str(FIG5), str(FIG5), *common]) == 2
    assert "a CONFIG given twice" in capsys.readouterr().err


def test_an_unwritable_cache_falls_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                        ) -> None:
    from selfmotion.robot.compiled import CacheWarning, cache_folder

    monkeypatch.setenv("SELFMOTION_CACHE", "/proc/selfmotion-cache")
    with pytest.warns(CacheWarning, match="/proc/selfmotion-cache cannot be made"):
        folder = cache_folder()
    assert folder != Path("/proc/selfmotion-cache") and os.access(folder, os.W_OK)


def test_a_cache_folder_others_can_write_is_not_used(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Code is loaded from the cache: a folder that its group or others can write, or a
    link, is never used, the configured one or the fallback in the temporary folder (one
    made in advance there by someone else: then a new private folder of this process's,
    not an error); a new fallback is made private; each refusal is said, naming why."""
    import tempfile

    from selfmotion.robot.compiled import LEFTOVER_FOLDER, CacheWarning, cache_folder

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    fallback = tmp_path / f"selfmotion-cache-{os.getuid()}"
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("SELFMOTION_CACHE", str(shared))
    with pytest.warns(CacheWarning, match=f"{shared} is writable by its group or others "
                      f"\\(mode 777\\): using {fallback}"):
        assert cache_folder() == fallback and (fallback.stat().st_mode & 0o777) == 0o700
    fallback.chmod(0o777)  # as a planted one
    with pytest.warns(CacheWarning, match=f"{fallback} is writable by its group"):
        own = cache_folder()
    assert own.parent == tmp_path and own.name.startswith(f"selfmotion-cache-{os.getpid()}-")
    assert (own.stat().st_mode & 0o777) == 0o700 and LEFTOVER_FOLDER.fullmatch(own.name)
    assert cache_folder() == own  # the same for the rest of the process
    shutil.rmtree(own)


def test_the_caches_own_folders_are_checked(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Each folder of the cache is as private as the cache: one of this user's that its
    group or others can write (an earlier layout under a umask of 002) is removed with
    what is in it (a group member swapped a controller FMU and its digest in a
    group-writable fmus/: the export shipped it; made 0700, the files they had hard-linked
    there stayed theirs to write); one of another user's, or a link, means the cache is not
    used."""
    from selfmotion.robot.compiled import CacheWarning, cache_folder

    cache = tmp_path / "cache"
    (cache / "fmus").mkdir(parents=True, mode=0o700)
    (cache / "fmus" / "planted.fmu").write_text("planted")
    (cache / "fmus").chmod(0o777)
    monkeypatch.setenv("SELFMOTION_CACHE", str(cache))
    assert cache_folder() == cache and not (cache / "fmus").exists()
    (cache / "runs").symlink_to(tmp_path)
    with pytest.warns(CacheWarning, match=f"{cache} has runs/, which is a link"):
        assert cache_folder() != cache
    (cache / "runs").unlink()
    if os.getuid() != 0:
        pytest.skip("a folder of another user's needs root (chown)")
    (cache / "fmus").mkdir(mode=0o700)
    os.chown(cache / "fmus", 65534, 65534)
    with pytest.warns(CacheWarning, match="has fmus/, which is owned by another user"):
        assert cache_folder() != cache


def test_a_cache_file_of_another_user_is_a_miss(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A library, its digest or an index entry that is not this user's alone (left from when
    a folder was not private: another user's, a hard link to a file others can write, a
    FIFO) is not loaded: the function is compiled again."""
    import casadi as ca

    from selfmotion.robot.compiled import cached, intact

    if os.getuid() != 0:
        pytest.skip("a file of another user's needs root (chown)")
    monkeypatch.setenv("SELFMOTION_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x")
    builds = []

    def build() -> ca.Function:
        builds.append(1)
        return ca.Function("twice", [x], [2 * x])

    first = cached("twice", ["twice"], build)
    for path in (next((tmp_path / "cache" / "keys").iterdir()), first.path):
        os.chown(path, 65534, 65534)
        again = cached("twice", ["twice"], build)
        assert float(again.function(3.0)) == 6.0
        os.chown(path, 0, 0)
    assert len(builds) == 3
    # A hard link to a file others can write (theirs to change), and a FIFO (it blocked
    # every reader): each a miss, at once.
    index = next((tmp_path / "cache" / "keys").iterdir())
    notes = tmp_path / "notes.txt"
    notes.write_bytes(index.read_bytes())
    notes.chmod(0o664)
    index.unlink()
    os.link(notes, index)
    assert float(cached("twice", ["twice"], build).function(3.0)) == 6.0 and len(builds) == 4
    index.unlink()
    os.mkfifo(index)
    assert float(cached("twice", ["twice"], build).function(3.0)) == 6.0 and len(builds) == 5
    digest = first.path.with_suffix(".sha256")
    made_from = digest.read_text().split()[1]
    assert intact(first.path, made_from)
    os.chown(digest, 65534, 65534)
    assert not intact(first.path, made_from)


def test_a_damaged_kept_run_does_not_hide_a_good_one(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A kept start or report that its reader refuses in the first cache folder (a
    read-only one) is looked for in the next: it hid the good one for good."""
    from selfmotion.cosim.run import run_cache

    damaged, good = tmp_path / "read-only", tmp_path / "writable"
    for folder, data in ((damaged, {"damaged": True}), (good, {"q0": [1.0]})):
        (folder / "runs").mkdir(parents=True)
        (folder / "runs" / run_cache._name("start", "k")).write_text(json.dumps(data))
    monkeypatch.setattr(run_cache, "cache_folders", lambda: [damaged, good])
    assert run_cache.load("start", "k", lambda d: d.get("q0")) == [1.0]
    assert run_cache.load("start", "k", lambda d: None) is None


def _unprivileged() -> list[str]:
    """A command prefix that runs as a user without root's power to write anything (none
    when this is not root); skips where root cannot drop it (no setpriv)."""
    if os.getuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("a read-only cache needs a non-root user (root writes anyway): no setpriv")
    return ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]


def test_a_read_only_cache_serves_what_it_holds(fmu_path: Path, tmp_path: Path) -> None:
    """A warm cache the user can read but not write (mode 0500, files 0400) serves its
    libraries, objects and kept runs: a second run compiles nothing into the fallback in
    the temporary folder and gives the same rows (it recompiled everything, 11.5 s)."""
    import tempfile

    user = _unprivileged()
    # Where that user can reach (pytest's folders are root's alone).
    base = Path(tempfile.mkdtemp(prefix="selfmotion-read-only-")) if user else tmp_path
    home, cache, temporary = base / "home", base / "home" / "cache", base / "tmp"
    for folder in (home, temporary):
        folder.mkdir()
    plant = home / fmu_path.name
    plant.write_bytes(fmu_path.read_bytes())
    if user:
        for path in (base, home, temporary, plant):
            os.chown(path, 65534, 65534)
    env = {**os.environ, "SELFMOTION_CACHE": str(cache), "TMPDIR": str(temporary),
           "HOME": str(home)}

    def run_once(out: str) -> str:
        done = subprocess.run([*user, sys.executable, "-m", "selfmotion", "run", str(FIG5),
                               "--out", str(home / out), "--quiet", "--set",
                               f"fmu.path={plant}", "--set", "cosim.duration=0.3", "--set",
                               "output.plots=false"], cwd=home, env=env, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return (home / out / "results.csv").read_text()

    first = run_once("a")
    assert list(cache.glob("*.so"))
    for path in [cache, *cache.rglob("*")]:
        path.chmod(0o500 if path.is_dir() else 0o400)
    try:
        assert run_once("b") == first
        fallback = temporary / f"selfmotion-cache-{65534 if user else os.getuid()}"
        assert not list(fallback.rglob("*.so")) and not list(fallback.rglob("*.o"))
        assert not list(fallback.rglob("*.json"))  # its start and report were kept too
    finally:
        for path in [cache, *cache.rglob("*")]:
            path.chmod(0o700)
        if user:
            shutil.rmtree(base)


def test_what_a_killed_process_left_is_removed_at_the_next_start(tmp_path: Path) -> None:
    """kill -9 while compiling leaves a `.….<pid>.partial` in the cache and the generated C
    in the temporary folder (an SSP run its extracted FMUs): a dead process's go at the next
    start; a live one's stay, and so does a folder of the user's that merely starts with
    selfmotion- (one named like a run's results was removed)."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    cache, temporary = tmp_path / "cache", tmp_path / "tmp"
    (cache / "objects").mkdir(parents=True)
    temporary.mkdir()
    left = [cache / f".law_t_0123.so.{dead.pid}.partial",
            cache / "objects" / f".equations_ab.o.{dead.pid}.partial",
            temporary / f"selfmotion-cg-{dead.pid}-x1y2z3w4",
            temporary / f"selfmotion-ssp-{dead.pid}-q_8r7s6t",
            temporary / f"selfmotion-unzip-{dead.pid}-abcdefgh"]
    alive = [cache / f".law_t_0123.so.{os.getpid()}.partial",
             temporary / f"selfmotion-cg-{os.getpid()}-z9y8x7w6", temporary / "selfmotion-other",
             temporary / f"selfmotion-results-{dead.pid}-2024-12-24",
             temporary / f"selfmotion-cg-{dead.pid}-shared00"]
    for path in [*left, *alive]:
        if path.name.startswith("."):
            path.write_text("partial")
        else:
            (path / "generated").mkdir(parents=True)
            path.chmod(0o700 if "shared" not in path.name else 0o755)
    env = {**os.environ, "SELFMOTION_CACHE": str(cache), "TMPDIR": str(temporary)}
    done = subprocess.run([sys.executable, "-c", "from selfmotion.robot.compiled import "
                           "cache_folder; cache_folder()"], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert not any(path.exists() for path in left)
    assert all(path.exists() for path in alive)


def test_the_cache_is_private_whatever_the_umask(tmp_path: Path) -> None:
    """With a umask of 002 (group-writable files by default) every folder of the cache is
    0700 and every file in it has no group or other permission."""
    cache = tmp_path / "cache"
    script = ("import os; os.umask(0o002)\n"
              "import casadi as ca\n"
              "from selfmotion.robot.compiled import cached\n"
              "x = ca.SX.sym('x')\n"
              "cached('probe', ['probe'], lambda: ca.Function('probe', [x], [2 * x]))\n"
              "from selfmotion.cosim.run import run_cache\n"
              "run_cache.store('probe', 1, {'a': 1})\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env={**os.environ, "SELFMOTION_CACHE": str(cache)})
    assert done.returncode == 0, done.stderr
    paths = [cache, *cache.rglob("*")]
    assert len(paths) >= 6  # the library, its hash, the index, the run file, their folders
    for path in paths:
        mode = path.stat().st_mode & 0o777
        assert mode == 0o700 if path.is_dir() else not mode & 0o077, (path, oct(mode))


def test_swapped_libraries_are_not_loaded(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Two functions' libraries swapped in the cache together with their .sha256 files:
    each key's entry holds the hash its library had, so each is compiled again, and each
    function computes what it should."""
    import casadi as ca

    from selfmotion.robot.compiled import cached

    monkeypatch.setenv("SELFMOTION_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x")
    first = cached("swap_a", ["a"], lambda: ca.Function("swap_a", [x], [2 * x])).path
    second = cached("swap_b", ["b"], lambda: ca.Function("swap_b", [x], [3 * x])).path
    for suffix in (first.suffix, ".sha256"):
        a, b = first.with_suffix(suffix), second.with_suffix(suffix)
        data = a.read_bytes()
        a.write_bytes(b.read_bytes())
        b.write_bytes(data)
    built = []

    def again(factor: float, name: str):  # noqa: ANN202
        built.append(name)
        return ca.Function(name, [x], [factor * x])

    a = cached("swap_a", ["a"], lambda: again(2.0, "swap_a")).function
    assert built == ["swap_a"] and float(a(1.0)) == 2.0


@pytest.mark.parametrize("grid, message", [
    (["controller.kp=10000,"], "an empty value"),
    (["controller.kp=1e4", "controller.kp=2e4"], "--grid controller.kp: given twice"),
    (["controller.kp=10000,1e4"], "are the same run"),
    (["output.folder=a,b"], "a sweep names and places each point itself"),
])
def test_grids_that_make_no_sense(fmu_path: Path, tmp_path: Path, grid: list[str],
                                  message: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["sweep", str(FIG5), "--workers", "0", "--out", str(tmp_path / "s"), "--set",
            f"fmu.path={fmu_path}"]
    for g in grid:
        argv += ["--grid", g]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_huge_worker_counts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(FIG5), "--grid", "controller.kp=1e4", "--workers", "1" * 400,
                 "--out", str(tmp_path)]) == 2
    assert "--workers: must be 0 to" in capsys.readouterr().err


def test_folders_keep_their_kind_and_lose_stale_points(fmu_path: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    argv = ["sweep", str(FIG5), "--workers", "0", "--out", str(tmp_path), "--set",
            f"fmu.path={fmu_path}", "--set", "cosim.duration=0.1", "--set",
            "output.plots=false", "--set", "stability.check=false"]
    assert main([*argv, "--grid", "controller.kp=1e4,2e4,3e4"]) == 0
    assert main([*argv, "--grid", "controller.kp=1e4,2e4"]) == 0
    assert sorted(p.name for p in tmp_path.glob("p*")) == ["p000", "p001"]
    assert main(["run", str(FIG5), "--out", str(tmp_path), "--set",
                 f"fmu.path={fmu_path}"]) == 2
    assert "holds a sweep, which this run would mix with" in capsys.readouterr().err


def test_a_folder_whose_holder_was_killed_is_free(fmu_path: Path, tmp_path: Path) -> None:
    """A holder killed with SIGKILL leaves its line in the lock file, not the lock."""
    (tmp_path / ".selfmotion.lock").write_text("run\npid 999999 (selfmotion run x)\n")
    assert main(["run", str(FIG5), "--out", str(tmp_path), "--quiet", "--set",
                 f"fmu.path={fmu_path}", "--set", "cosim.duration=0.1",
                 "--set", "output.plots=false"]) == 0


def test_fmu_build_replaces_only_a_file(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fmu", "build", "--out", str(tmp_path)]) == 1
    assert "exists and is not a regular file" in capsys.readouterr().err
    assert tmp_path.is_dir()


def test_sweeps_and_comparisons_remove_only_their_own_folders(fmu_path: Path,
                                                              tmp_path: Path) -> None:
    """A user's runs inside a comparison or sweep folder (even one named like a point) are
    never removed as stale."""
    short = ["--set", f"fmu.path={fmu_path}", "--set", "cosim.duration=0.1",
             "--set", "output.plots=false", "--set", "stability.check=false"]
    for name in ("important_run", "p999"):
        assert main(["run", str(FIG5), "--out", str(tmp_path / name), "--quiet", *short]) == 0
        (tmp_path / name / "notes.txt").write_text("mine")
    assert main(["compare", str(FIG5), "--variants", "pseudo-inverse", "--out",
                 str(tmp_path), *short]) == 0
    assert main(["sweep", str(FIG5), "--grid", "controller.kp=1e4,2e4", "--workers", "0",
                 "--out", str(tmp_path / "sweep"), *short]) == 0
    assert main(["sweep", str(FIG5), "--grid", "controller.kp=1e4", "--workers", "0",
                 "--out", str(tmp_path / "sweep"), *short]) == 0
    assert not (tmp_path / "sweep" / "p001").exists()  # the sweep's own stale point
    for name in ("important_run", "p999"):
        assert (tmp_path / name / "notes.txt").read_text() == "mine"
        assert (tmp_path / name / "results.csv").exists()


def test_the_working_folder_is_a_run_folder(fmu_path: Path, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(FIG5), "--out", ".", "--quiet", "--set", f"fmu.path={fmu_path}",
                 "--set", "cosim.duration=0.1", "--set", "output.plots=false"]) == 0
    assert (tmp_path / "summary.json").exists()
