"""The ``lasermap`` command: typer subcommands, one error boundary, verbosity set once.

Each subcommand lives in ``lasermap_cli/commands/<name>.py`` as a thin function that parses
options, calls the stage and writes outputs; heavy imports happen inside the command body.
"""

from __future__ import annotations

import errno
import importlib
import logging
import os
import sys

import typer

from lasermap_cli.errors import LasermapError

__all__ = ["app", "main"]

# (command name, module in lasermap_cli.commands, function) in the order `--help` lists them.
COMMANDS: list[tuple[str, str, str]] = [
    ("run", "run", "run"),
    ("info", "info", "info"),
    ("simulate", "simulate", "simulate"),
    ("slam2d", "slam2d", "slam2d"),
    ("depth2scan", "depth2scan", "depth2scan"),
    ("colorize", "colorize", "colorize"),
    ("unwind", "unwind", "unwind"),
    ("calibrate", "calibrate", "calibrate"),
    ("refine", "refine", "refine"),
    ("export-map", "export_map", "export_map"),
    ("surfel-map", "surfel_map", "surfel_map"),
    ("localize", "localize", "localize"),
    ("compare-maps", "compare_maps", "compare_maps"),
    ("evaluate", "evaluate", "evaluate"),
    ("batch", "batch", "batch"),
    ("config", "config", "config_app"),
]

app = typer.Typer(
    name="lasermap",
    help=(
        "Offline mobile laser mapping from ROS bags and MCAP logs: a 2D SDF-SLAM trajectory, "
        "an unwound and entropy-calibrated 3D cloud, semi-rigid refinement, maps and exports.\n\n"
        "Start with `lasermap info LOG` on a new log. Example:\n\n"
        "    lasermap simulate -o survey --preset sample && lasermap info survey/survey.bag"
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)


@app.callback()
def _root(
    verbose: bool = typer.Option(
        False, "--verbose", "-v", help="Log progress details (and tracebacks of internal errors)."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only warnings and errors."),
) -> None:
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    logging.basicConfig(
        level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr, force=True
    )
    if verbose:
        os.environ["LASERMAP_DEBUG"] = "1"
    else:  # laspy logs a reader's failure before raising it: lasermap's own line says it once
        logging.getLogger("laspy").setLevel(logging.CRITICAL)


def _register() -> None:
    for name, module_name, function in COMMANDS:
        module = importlib.import_module(f"lasermap_cli.commands.{module_name}")
        target = getattr(module, function)
        if isinstance(target, typer.Typer):
            app.add_typer(target, name=name)
        else:
            app.command(name)(target)


_register()


INTERRUPTED = "interrupted; completed outputs are kept"
_DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG})


def _fail(message: str, code: int) -> int:
    sys.stderr.write(f"lasermap: error: {message}\n")
    return code


def _is_usage_error(err: Exception) -> bool:
    """A bad option or argument (typer's own exceptions, or click's in older typer versions)."""
    return hasattr(err, "format_message") and hasattr(err, "exit_code")


def main(argv: list[str] | None = None) -> None:
    """Console entry point: every known error becomes one line on stderr and a non-zero exit."""
    try:
        code = app(args=argv, standalone_mode=False)
    except LasermapError as err:
        sys.exit(_fail(str(err), err.exit_code))
    except KeyboardInterrupt:
        sys.exit(_fail(INTERRUPTED, 130))
    except typer.Exit as exit_:
        sys.exit(exit_.exit_code)
    except typer.Abort:
        sys.exit(_fail("aborted", 130))
    except OSError as err:
        from lasermap_cli.io.atomic import output_error

        # a full or read-only disk wherever it is met (EACCES/EIO could as well be a read's)
        if err.errno in _DISK_ERRNOS and not os.environ.get("LASERMAP_DEBUG"):
            failed = output_error(err.filename or "an output", err)
            sys.exit(_fail(str(failed), failed.exit_code))
        sys.exit(_internal(err))
    except Exception as err:  # the boundary: anything unexpected is still one line
        if _is_usage_error(err):
            sys.exit(_fail(err.format_message(), int(getattr(err, "exit_code", 2))))  # type: ignore[attr-defined]
        sys.exit(_internal(err))
    if code == 130:  # typer turns a Ctrl-C outside a stage into a silent exit code
        sys.exit(_fail(INTERRUPTED, 130))
    sys.exit(code if isinstance(code, int) else 0)


def _internal(err: Exception) -> int:
    if os.environ.get("LASERMAP_DEBUG"):
        raise err
    return _fail(
        f"internal error: {err.__class__.__name__}: {err} (rerun with --verbose for a traceback)",
        70,
    )
