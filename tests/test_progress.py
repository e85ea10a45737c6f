"""What a command says of its long stages on stderr (cosim/run/progress.py)."""

from __future__ import annotations

import re
import time

import pytest

from selfmotion.cosim.run.progress import Progress, Stage


def test_a_long_stage_says_what_it_does_and_how_long_it_took(
        capsys: pytest.CaptureFixture[str]) -> None:
    with Stage("compiling the law", enabled=True, delay_s=0.05):
        time.sleep(0.7)
    err = capsys.readouterr().err
    assert "\rcompiling the law ... 0 s" in err or "\rcompiling the law ... 1 s" in err
    ended = re.search(r"compiling the law: (\d+\.\d) s", err)
    assert ended is not None and 0.7 <= float(ended.group(1)) < 5.0, err


def test_a_short_stage_a_quiet_one_and_a_stopped_one(capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    with Stage("quick", enabled=True, delay_s=1.0):
        pass
    with Stage("quiet", enabled=False, delay_s=0.0):
        time.sleep(0.1)
    assert capsys.readouterr().err == ""
    with pytest.raises(KeyboardInterrupt), Stage("stopped", enabled=True, delay_s=0.0):
        time.sleep(1.0)  # the ticker's first line is due at once
        raise KeyboardInterrupt
    assert re.search(r"stopped: \d+\.\d s \(stopped\)", capsys.readouterr().err)
    with pytest.raises(ValueError), Stage("failing", enabled=True, delay_s=0.0):
        time.sleep(1.0)
        raise ValueError
    assert "(failed)" in capsys.readouterr().err


def test_a_studys_bar_counts_runs_and_the_time_left(capsys: pytest.CaptureFixture[str]
                                                    ) -> None:
    bar = Progress(4, "suite", enabled=True, delay_s=0.0)
    time.sleep(0.05)
    bar.update(1, 0)
    time.sleep(0.25)
    bar.update(2, 1)
    bar.close()
    err = capsys.readouterr().err
    assert " 1/4 " in err and " 2/4 (1 not completed)" in err and "left" in err
    assert err.endswith("\n") and " 4/4 (1 not completed)" in err
