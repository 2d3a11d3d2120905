"""`lasermap` run in-process, as a test calls it: its exit status (and what it printed)."""

from __future__ import annotations

import pytest

from lasermap_cli.cli import main


def exit_code(argv: list[str]) -> int:
    """Run ``lasermap ARGV`` and return its exit status (0 when it returns normally)."""
    try:
        main(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0


def run_captured(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``lasermap ARGV``: its exit status, stdout and stderr (``capsys`` read and reset)."""
    code = exit_code(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err
