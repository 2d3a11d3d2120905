"""User-facing errors: one root, one subclass per domain.

Library code raises these (with ``from err`` when translating a lower error);
only the CLI turns them into a one-line message and a non-zero exit code.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "ExportError",
    "InputError",
    "Interrupted",
    "LasermapError",
    "LogError",
    "StageError",
]


class LasermapError(Exception):
    """Root of every error lasermap reports to a user."""

    exit_code = 1


class LogError(LasermapError):
    """A log cannot be opened, is truncated, lacks a topic or has the wrong message type."""

    exit_code = 2


class ConfigError(LasermapError):
    """A configuration, pipeline or rig file is missing, malformed or invalid."""

    exit_code = 3


class InputError(LasermapError):
    """An input file other than a log (trajectory, cloud, map) is missing or malformed."""

    exit_code = 4


class StageError(LasermapError):
    """A processing stage cannot produce a result from valid input (e.g. lost track)."""

    exit_code = 5


class ExportError(LasermapError):
    """An output cannot be written (unwritable path, unknown format, empty data)."""

    exit_code = 6


class Interrupted(LasermapError):
    """The user interrupted a stage (Ctrl-C): what was completed is kept, and a rerun resumes.

    A stage's KeyboardInterrupt becomes this error so that the message can say where it
    stopped (the command-line framework would swallow a bare KeyboardInterrupt)."""

    exit_code = 130
