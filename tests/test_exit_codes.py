"""The README's exit-code table is the code's: every error type with its code, and the codes
the command line adds (usage 2, internal 70, interrupted 130)."""

from __future__ import annotations

import re
from pathlib import Path

import lasermap_cli.errors as errors

README = Path(__file__).resolve().parents[1] / "README.md"


def _table() -> dict[int, str]:
    text = README.read_text()
    section = text[text.index("## Exit codes and errors") :]
    section = section[: section.index("\n## ", 1)]
    rows = re.findall(r"^\| (\d+) \|\s*`?(\w*)`?\s*\|", section, flags=re.MULTILINE)
    return {int(code): name for code, name in rows}


def test_every_error_type_is_in_the_table_with_its_code() -> None:
    table = _table()
    types = {
        cls.__name__: cls.exit_code
        for cls in vars(errors).values()
        if isinstance(cls, type) and issubclass(cls, errors.LasermapError)
    }
    assert {name: code for code, name in table.items() if name} == types
    assert set(types) == set(errors.__all__)


def test_the_command_line_codes_are_documented() -> None:
    import lasermap_cli.cli as cli

    table = _table()
    assert {0, 70, 130} <= set(table)
    source = Path(cli.__file__).read_text()
    for code in (70, 130):
        assert re.search(rf"\b{code}\b", source), code
