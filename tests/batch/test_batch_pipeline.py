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


def test_batch_on_a_dask_cluster_by_address(tmp_path: Path) -> None:
    """`lasermap batch --executor dask --scheduler tcp://…` sends two real surveys to a
    running cluster (started here, one worker thread) and gathers their outputs."""
    distributed = pytest.importorskip("distributed")
    from lasermap_cli.cli import main
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    logs = [
        write_survey(simulate_survey(preset_config("tiny", seed=s)), tmp_path / f"s{s}", fmt="bag")
        for s in (2, 3)
    ]
    renamed = []
    for log in logs:  # both simulated logs are survey.bag: one output folder each by name
        target = log.with_name(f"{log.parent.name}.bag")
        log.rename(target)
        renamed.append(target)
    root = tmp_path / "results"
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        argv = ["batch", *map(str, renamed), "-o", str(root), "--pipeline", "profiler_only"]
        argv += ["--executor", "dask", "--scheduler", cluster.scheduler_address]
        with pytest.raises(SystemExit) as exit_:
            main(argv)
    assert exit_.value.code == 0
    summary = json.loads((root / "summary.json").read_text())
    assert summary["executor"] == "dask"
    assert summary["scheduler"] == cluster.scheduler_address
    rows = {row["name"]: row for row in summary["results"]}
    assert set(rows) == {"s2", "s3"}
    for name, row in rows.items():
        assert row["status"] == "ok", row["error"]
        assert (root / name / "trajectory_2d.tum").is_file()
        assert row["summary"]["stages"]["slam2d"]["status"] == "done"
