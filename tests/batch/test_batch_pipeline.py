"""`lasermap batch` with the real pipeline: a simulated survey succeeds, a truncated log fails."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from lasermap_cli.errors import StageError

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("lasermap_cli.stages") is None,
        reason="the pipeline stages (lasermap_cli.stages) are not in place yet",
    ),
]


def test_real_survey_ok_broken_survey_failed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lasermap_cli.cli import main
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    good = write_survey(
        simulate_survey(preset_config("tiny", seed=2)), tmp_path / "good", fmt="bag"
    )
    broken = tmp_path / "broken" / "broken.bag"
    broken.parent.mkdir()
    data = good.read_bytes()
    broken.write_bytes(data[: len(data) // 3])  # cut mid-chunk

    root = tmp_path / "results"
    argv = ["batch", str(good), str(broken), "-o", str(root), "--jobs", "2"]
    argv += ["--pipeline", "profiler_only"]
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == StageError.exit_code
    err = capsys.readouterr().err
    assert "1 of 2 surveys failed (first: broken:" in err

    summary = json.loads((root / "summary.json").read_text())
    rows = {row["name"]: row for row in summary["results"]}
    assert rows["survey"]["status"] == "ok", rows["survey"]["error"]
    assert {"trajectory_2d.tum", "map_2d.yaml", "report.json"} <= set(rows["survey"]["outputs"])
    assert rows["survey"]["summary"]["stages"]["slam2d"]["status"] == "done"
    assert rows["broken"]["status"] == "failed"
    assert "internal error" not in rows["broken"]["error"]  # a clear LogError, not a crash
    assert "broken.bag" in rows["broken"]["error"]
