"""A full disk in the middle of each stage of `lasermap run` (when its last output is being
written): one line naming it, exit code 6, none of that stage's outputs under their final names
(the ones already written included), no temporary left, and the other stages' files untouched."""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path
from typing import Any

import pytest

from lasermap_cli.pipeline import STAGES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    from lasermap_cli.pipeline import load_pipeline, run_pipeline
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey
    from tests.test_run_resume import quiet

    root = tmp_path_factory.mktemp("fault")
    log = write_survey(simulate_survey(preset_config("tiny", seed=4)), root / "log", fmt="bag")
    out = root / "out"
    run_pipeline(log, out, load_pipeline("backpack"), progress=quiet)
    return log, out


@pytest.mark.parametrize("stage", list(STAGES))
def test_a_full_disk_during_a_stage(
    stage: str,
    finished: tuple[Path, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: Any,
) -> None:
    import lasermap_cli.io.atomic as atomic
    from lasermap_cli.cli import main

    log, done = finished
    out = tmp_path / "out"
    shutil.copytree(done, out)
    outputs = set(STAGES[stage].outputs)
    for name in outputs:
        (out / name).unlink()
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.suffix != ".json"}
    real_replace = os.replace
    written: list[str] = []

    def full(src: Any, dst: Any) -> None:  # the disk fills up at the stage's last output
        if Path(dst).name in outputs:
            written.append(Path(dst).name)
            if len(written) == len(outputs):
                raise OSError(errno.ENOSPC, "No space left on device", str(dst))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", full)
    with pytest.raises(SystemExit) as exit_:
        main(["run", str(log), "-o", str(out), "--from", stage, "--until", stage, "--force"])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("lasermap: error")]
    assert exit_.value.code == 6, err
    assert len(errors) == 1 and "no space left on the device" in errors[0], err
    assert "Traceback" not in err
    left = {p.name for p in out.rglob("*")}
    assert not outputs & left
    assert not [n for n in left if ".tmp." in n or n.startswith(".staging.")]
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.suffix != ".json"}
    assert {k: v for k, v in after.items() if k in before} == before
