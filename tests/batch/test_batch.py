"""`lasermap batch`: many surveys at once, failures isolated, summary.json, exit codes."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import pytest

from lasermap_cli.batch import Survey, read_manifest, run_batch, surveys_from_paths
from lasermap_cli.errors import ConfigError, StageError

# ---------------------------------------------------------------------------------------------
# work functions (module level: the worker processes import them by name)


def fake_work(
    log: Path,
    out_dir: Path,
    *,
    pipeline: Path | None = None,
    rig: Path | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Succeeds on logs named ok*, fails cleanly on bad*, crashes on boom*, dies on die*."""
    name = Path(log).name
    if name.startswith("bad"):
        raise StageError("stage slam2d: lost track at 12.3 s")
    if name.startswith("boom"):
        raise ValueError("unexpected\nmultiline")
    if name.startswith("die"):
        os._exit(3)  # the worker process vanishes (like an out-of-memory kill)
    (out_dir / "trajectory.tum").write_text("# t x y z qx qy qz qw\n")
    return {
        "log": str(log),
        "pipeline": None if pipeline is None else str(pipeline),
        "rig": rig,
        "force": force,
    }


def _logs(tmp_path: Path, *names: str) -> list[Path]:
    folder = tmp_path / "logs"
    folder.mkdir(exist_ok=True)
    paths = []
    for name in names:
        path = folder / name
        path.write_bytes(b"log")
        paths.append(path)
    return paths


# ---------------------------------------------------------------------------------------------


def test_one_failure_does_not_stop_the_others(tmp_path: Path) -> None:
    logs = _logs(tmp_path, "ok_a.bag", "bad_b.bag", "boom_c.mcap", "ok_d.bag")
    root = tmp_path / "out"
    seen: list[str] = []
    results = run_batch(logs, root, jobs=2, work=fake_work, on_result=lambda r: seen.append(r.name))

    assert [r.name for r in results] == ["ok_a", "bad_b", "boom_c", "ok_d"]
    assert sorted(seen) == sorted(r.name for r in results)
    status = {r.name: r.status for r in results}
    assert status == {"ok_a": "ok", "bad_b": "failed", "boom_c": "failed", "ok_d": "ok"}
    by_name = {r.name: r for r in results}
    assert by_name["bad_b"].error == "stage slam2d: lost track at 12.3 s"
    assert by_name["boom_c"].error == "internal error: ValueError: unexpected multiline"
    assert by_name["ok_a"].outputs == ["trajectory.tum"]
    assert by_name["ok_a"].summary["log"] == str(logs[0])
    assert (root / "ok_a" / "trajectory.tum").is_file()
    assert "lost track" in (root / "bad_b" / "batch.log").read_text()

    summary = json.loads((root / "summary.json").read_text())
    assert (summary["surveys"], summary["ok"], summary["failed"], summary["pending"]) == (
        4,
        2,
        2,
        0,
    )
    assert summary["jobs"] == 2 and summary["executor"] == "local"
    rows = {row["name"]: row for row in summary["results"]}
    assert rows["bad_b"]["status"] == "failed"
    assert rows["bad_b"]["error"] == "stage slam2d: lost track at 12.3 s"
    assert rows["ok_d"]["wall_s"] >= 0.0
    assert rows["ok_d"]["outputs"] == ["trajectory.tum"]
    assert not list(root.glob(".*tmp*"))  # atomic writes leave nothing behind


def test_dead_worker_fails_only_its_survey(tmp_path: Path) -> None:
    logs = _logs(tmp_path, "ok_1.bag", "die_2.bag", "ok_3.bag")
    results = run_batch(logs, tmp_path / "out", jobs=2, work=fake_work)
    status = {r.name: r.status for r in results}
    assert status == {"ok_1": "ok", "die_2": "failed", "ok_3": "ok"}
    assert "worker process died" in (results[1].error or "")


def test_missing_log_is_a_failure_not_a_crash(tmp_path: Path) -> None:
    (log,) = _logs(tmp_path, "ok_x.bag")
    surveys = [Survey(log, "x"), Survey(tmp_path / "nowhere.bag", "y")]
    results = run_batch(surveys, tmp_path / "out", jobs=1, work=fake_work)
    assert [r.status for r in results] == ["ok", "failed"]
    assert results[1].error == f"log not found: {tmp_path / 'nowhere.bag'}"


def test_survey_names_are_unique(tmp_path: Path) -> None:
    names = [
        s.name
        for s in surveys_from_paths(
            [Path("day1/survey.bag"), Path("day2/survey.bag"), Path("x/a b.mcap")]
        )
    ]
    assert names == ["day1_survey", "day2_survey", "a_b"]
    names = [s.name for s in surveys_from_paths([Path("d/s.bag"), Path("d/s.mcap")])]
    assert names == ["d_s", "d_s-2"]


def test_manifest_yaml_and_csv(tmp_path: Path) -> None:
    (tmp_path / "rigs").mkdir()
    yaml_manifest = tmp_path / "surveys.yaml"
    yaml_manifest.write_text(
        "surveys:\n  - log: logs/a.bag\n    name: site A\n    rig: rigs/r.yaml\n  - /abs/b.mcap\n"
    )
    surveys = read_manifest(yaml_manifest)
    assert surveys == [
        Survey(tmp_path / "logs/a.bag", "site_A", rig=tmp_path / "rigs/r.yaml"),
        Survey(Path("/abs/b.mcap"), "b"),
    ]
    csv_manifest = tmp_path / "surveys.csv"
    csv_manifest.write_text("log,name,pipeline\nlogs/a.bag,,p.yaml\nlogs/c.bag,cee,\n")
    surveys = read_manifest(csv_manifest)
    assert surveys == [
        Survey(tmp_path / "logs/a.bag", "a", pipeline=tmp_path / "p.yaml"),
        Survey(tmp_path / "logs/c.bag", "cee"),
    ]


@pytest.mark.parametrize(
    ("text", "suffix", "message"),
    [
        ("- name: x\n", ".yaml", "survey 1 needs a 'log'"),
        ("- {log: a.bag, colour: red}\n", ".yaml", "unknown key 'colour'"),
        ("- {log: a.bag, name: s}\n- {log: b.bag, name: s}\n", ".yaml", "name 's' is used twice"),
        ("just text\n", ".yaml", "a manifest is a list of surveys"),
        ("path,name\na.bag,x\n", ".csv", "needs a header row with a 'log' column"),
        ("[]\n", ".yaml", "lists no surveys"),
        ("log\n", ".txt", "unknown manifest format '.txt'"),
    ],
)
def test_manifest_errors(tmp_path: Path, text: str, suffix: str, message: str) -> None:
    path = tmp_path / f"m{suffix}"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        read_manifest(path)


def test_dask_threads_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    logs = _logs(tmp_path, "ok_a.bag", "bad_b.bag")
    with distributed.LocalCluster(n_workers=2, processes=False, dashboard_address=None) as cluster:
        results = run_batch(
            logs,
            tmp_path / "out",
            jobs=2,
            work=fake_work,
            executor="dask",
            scheduler=cluster.scheduler_address,
        )
    assert [r.status for r in results] == ["ok", "failed"]
    assert results[1].error == "stage slam2d: lost track at 12.3 s"
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["executor"] == "dask" and summary["failed"] == 1


def test_dask_process_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    logs = _logs(tmp_path, "ok_a.bag", "bad_b.bag", "ok_c.bag")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        results = run_batch(
            logs,
            tmp_path / "out",
            jobs=2,
            work=fake_work,
            executor="dask",
            scheduler=cluster.scheduler_address,
        )
    assert [r.status for r in results] == ["ok", "failed", "ok"]
    assert (tmp_path / "out" / "ok_c" / "trajectory.tum").is_file()


def test_dask_missing_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    logs = _logs(tmp_path, "ok_a.bag")
    with pytest.raises(
        ConfigError, match=r"needs Dask distributed: pip install 'lasermap\[dask\]'"
    ):
        run_batch(logs, tmp_path / "out", work=fake_work, executor="dask")


def test_dask_unreachable_scheduler(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr("lasermap_cli.batch.DASK_CONNECT_TIMEOUT_S", 1.0)
    logs = _logs(tmp_path, "ok_a.bag")
    with pytest.raises(ConfigError, match=r"cannot reach the Dask scheduler tcp://127\.0\.0\.1:9"):
        run_batch(
            logs, tmp_path / "out", work=fake_work, executor="dask", scheduler="tcp://127.0.0.1:9"
        )


# ---------------------------------------------------------------------------------------------
# the command


def _cli(argv: list[str]) -> int:
    from lasermap_cli.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    return int(exit_.value.code or 0)


def test_cli_exit_code_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = _logs(tmp_path, "ok_a.bag", "bad_b.bag")
    root = tmp_path / "out"
    work = f"{__name__}:fake_work"
    code = _cli(["batch", *map(str, logs), "-o", str(root), "--jobs", "2", "--work", work])
    captured = capsys.readouterr()
    assert code == StageError.exit_code
    assert (
        "1 of 2 surveys failed (first: bad_b: stage slam2d: lost track at 12.3 s)" in captured.err
    )
    assert "ok_a" in captured.out and "failed" in captured.out
    assert json.loads((root / "summary.json").read_text())["ok"] == 1

    code = _cli(["batch", str(logs[0]), "-o", str(root), "--work", work])
    assert code == 0


def test_cli_manifest_and_option_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = _logs(tmp_path, "ok_a.bag")
    manifest = tmp_path / "m.yaml"
    manifest.write_text(f"- {{log: {logs[0]}, name: first}}\n")
    work = f"{__name__}:fake_work"
    assert _cli(["batch", "-m", str(manifest), "-o", str(tmp_path / "o"), "--work", work]) == 0
    assert (tmp_path / "o" / "first" / "trajectory.tum").is_file()

    assert _cli(["batch", "-o", str(tmp_path / "o")]) == ConfigError.exit_code
    assert "no surveys given" in capsys.readouterr().err
    assert _cli(["batch", str(logs[0]), "-o", str(tmp_path / "o"), "--scheduler", "tcp://x:1"]) == 3
    assert "--scheduler needs --executor dask" in capsys.readouterr().err
    assert _cli(["batch", str(logs[0]), "-o", str(tmp_path / "o"), "--executor", "slurm"]) == 3
    assert "unknown --executor 'slurm'" in capsys.readouterr().err
