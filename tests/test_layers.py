"""The layers hold: nothing below the command line imports it (or typer), so a script can run
the pipeline, a stage or an algorithm without the CLI."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lasermap_cli"
#: the command-line layer: the only modules that may import typer or lasermap_cli.commands
CLI = {"cli.py", "__main__.py", "commands"}
#: the domain and io/geometry layers: they import neither the stages nor the pipeline
DOMAIN = [
    "calibration",
    "geometry",
    "io",
    "maps",
    "semirigid",
    "slam2d",
    "surfels",
    "localize",
    "unwind.py",
    "cloud.py",
    "depth2scan.py",
    "colour.py",
]


def _modules(*names: str) -> list[Path]:
    paths: list[Path] = []
    for name in names:
        path = PACKAGE / name
        paths += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return paths


def _imports(path: Path) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _below_cli() -> list[Path]:
    return [
        p
        for p in PACKAGE.rglob("*.py")
        if p.relative_to(PACKAGE).parts[0] not in CLI and "data" not in p.relative_to(PACKAGE).parts
    ]


@pytest.mark.parametrize("path", _below_cli(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_nothing_below_the_cli_imports_it(path: Path) -> None:
    bad = sorted(
        name
        for name in _imports(path)
        if name == "typer"
        or name.startswith(("typer.", "lasermap_cli.commands", "lasermap_cli.cli"))
    )
    assert not bad, f"{path.relative_to(PACKAGE)} imports {', '.join(bad)}"


@pytest.mark.parametrize("path", _modules(*DOMAIN), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_the_domain_does_not_import_the_stages(path: Path) -> None:
    above = ("stages", "pipeline", "batch", "tools")  # the command work of tools/ too
    bad = sorted(
        name
        for name in _imports(path)
        if name.startswith(tuple(f"lasermap_cli.{layer}" for layer in above))
    )
    assert not bad, f"{path.relative_to(PACKAGE)} imports {', '.join(bad)}"


def test_pipeline_and_stages_import_without_typer() -> None:
    code = (
        "import sys; sys.modules['typer'] = None\n"
        "import lasermap_cli.pipeline as p, lasermap_cli.batch\n"
        "for spec in p.STAGES.values():\n"
        "    spec.load_function(); spec.load_config_model()\n"
        "assert 'typer' not in [m for m in sys.modules if sys.modules[m] is not None]\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
