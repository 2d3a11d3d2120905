"""`lasermap simulate --profiler-tilt / --scanner-clock-offset`: the rig as built differs from
its /tf_static and clock the way the options say; bad values are one line, exit 3."""

from __future__ import annotations

from pathlib import Path

import pytest

from lasermap_cli.simulate import preset_config, simulate_survey
from tests.cli_runner import exit_code as run_lasermap


def test_tilt_and_clock_offset_are_in_the_true_rig_and_the_stamps() -> None:
    base = dict(duration=4.0, people=0, scanner_slice_rate=20.0, scanner_beams=20)
    plain = simulate_survey(preset_config("tiny", **base))
    built = simulate_survey(
        preset_config("tiny", **base, profiler_tilt_deg=(0.5, -0.3), scanner_clock_offset=0.02)
    )
    assert built.gt_rig.sensor("profiler").rotation_rpy_deg[:2] == pytest.approx((0.5, -0.3))
    assert built.guess_rig.sensor("profiler").rotation_rpy_deg[:2] == (0.0, 0.0)  # /tf_static
    assert built.gt_rig.sensor("scanner").time_offset == pytest.approx(-0.02)
    a, b = plain.scanner_slices[5], built.scanner_slices[5]
    assert b.stamp - a.stamp == pytest.approx(0.02)
    assert (b.time - a.time) == pytest.approx(0.02)
    assert plain.profiler_scans[5].stamp == built.profiler_scans[5].stamp  # the profiler's clock


@pytest.mark.parametrize(
    ("option", "value", "message", "exit_code"),
    [
        ("--profiler-tilt", "abc", "two numbers", 3),  # a configuration error
        ("--scanner-clock-offset", "2", "0.5", 2),  # outside the option's range: a usage error
    ],
)
def test_bad_rig_options_are_one_line(
    option: str,
    value: str,
    message: str,
    exit_code: int,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = run_lasermap(
        ["simulate", "-o", str(tmp_path / "out"), "--preset", "tiny", option, value]
    )
    err = capsys.readouterr().err.strip()
    assert code == exit_code and message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()
