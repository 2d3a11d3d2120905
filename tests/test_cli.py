"""The command-line boundary: help texts and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from lasermap_cli.cli import COMMANDS, main


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "lasermap_cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_help_lists_every_command() -> None:
    result = run_cli("--help")
    assert result.returncode == 0
    for name, _, _ in COMMANDS:
        assert name in result.stdout


@pytest.mark.parametrize("name", [name for name, _, _ in COMMANDS if name != "config"])
def test_every_command_help_has_an_example(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([name, "--help"])
    assert exit_info.value.code == 0
    assert "Example" in capsys.readouterr().out


def test_config_show_help_has_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["config", "show", "--help"])
    assert "Example" in capsys.readouterr().out


def test_errors_are_one_line_without_traceback() -> None:
    result = run_cli("run", "does-not-exist.bag", "-o", "out")
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    result = run_cli("config", "show", "--pipeline", "no-such-pipeline")
    assert result.returncode == 3
    assert result.stderr.strip().count("\n") == 0
    assert result.stderr.startswith("lasermap: error: pipeline not found: no-such-pipeline")
