"""The stage machinery of `lasermap run`: validation, resuming, forcing, interruption."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from lasermap_cli import pipeline as pipeline_module
from lasermap_cli.config.base import StageConfig
from lasermap_cli.errors import ConfigError, Interrupted, StageError
from lasermap_cli.io.atomic import atomic_write_text
from lasermap_cli.pipeline import (
    StageContext,
    StageSpec,
    load_pipeline,
    parse_overrides,
    run_pipeline,
)

CALLS: list[str] = []


class FakeConfig(StageConfig):
    factor: int = 1
    fail: bool = False


def first_stage(ctx: StageContext) -> dict[str, Any]:
    CALLS.append("first")
    assert isinstance(ctx.config, FakeConfig)
    atomic_write_text(ctx.path("a.txt"), f"{ctx.log.read_text()}x{ctx.config.factor}\n")
    return {"lines": 1}


def second_stage(ctx: StageContext) -> dict[str, Any]:
    CALLS.append("second")
    assert isinstance(ctx.config, FakeConfig)
    if ctx.config.fail:
        raise KeyboardInterrupt
    atomic_write_text(ctx.path("b.txt"), ctx.path("a.txt").read_text() * 2)
    return {}


FAKE_STAGES = {
    "first": StageSpec(
        "first", f"{__name__}:first_stage", f"{__name__}:FakeConfig", outputs=("a.txt",)
    ),
    "second": StageSpec(
        "second",
        f"{__name__}:second_stage",
        f"{__name__}:FakeConfig",
        inputs=("a.txt",),
        outputs=("b.txt",),
    ),
}


@pytest.fixture
def fake_stages(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pipeline_module, "STAGES", FAKE_STAGES)
    CALLS.clear()


def write_pipeline(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "p.yaml"
    path.write_text(body)
    return path


@pytest.fixture
def log(tmp_path: Path) -> Path:
    path = tmp_path / "log.txt"
    path.write_text("data")
    return path


def test_stages_run_then_skip_then_rerun_when_parameters_change(
    fake_stages: None, tmp_path: Path, log: Path
) -> None:
    out = tmp_path / "out"
    spec = load_pipeline(write_pipeline(tmp_path, "stages:\n  first: {}\n  second: {}\n"))
    summary = run_pipeline(log, out, spec)
    assert [s["status"] for s in summary.values()] == ["done", "done"]
    assert (out / "b.txt").read_text() == "datax1\n" * 2
    assert run_pipeline(log, out, spec)["first"]["status"] == "skipped"
    assert CALLS == ["first", "second"]

    changed = load_pipeline(
        write_pipeline(tmp_path, "stages:\n  first: {factor: 2}\n  second: {}\n")
    )
    run_pipeline(log, out, changed)
    assert CALLS == ["first", "second", "first", "second"]  # second reruns: its input changed
    assert (out / "b.txt").read_text() == "datax2\n" * 2

    run_pipeline(log, out, changed, force=True, start="second")
    assert CALLS[-1] == "second" and len(CALLS) == 5
    (out / "b.txt").write_text("tampered")
    run_pipeline(log, out, changed)
    assert (out / "b.txt").read_text() == "datax2\n" * 2


def test_interrupted_run_resumes_from_first_incomplete_stage(
    fake_stages: None, tmp_path: Path, log: Path
) -> None:
    out = tmp_path / "out"
    failing = load_pipeline(
        write_pipeline(tmp_path, "stages:\n  first: {}\n  second: {fail: true}\n")
    )
    with pytest.raises(Interrupted, match="during stage second"):
        run_pipeline(log, out, failing)
    assert (out / "a.txt").is_file() and not (out / "b.txt").exists()
    fixed = load_pipeline(write_pipeline(tmp_path, "stages:\n  first: {}\n  second: {}\n"))
    summary = run_pipeline(log, out, fixed)
    assert summary["first"]["status"] == "skipped" and summary["second"]["status"] == "done"
    reference = tmp_path / "reference"
    run_pipeline(log, reference, fixed)
    assert (out / "b.txt").read_bytes() == (reference / "b.txt").read_bytes()


def test_missing_inputs_and_bad_ranges(fake_stages: None, tmp_path: Path, log: Path) -> None:
    spec = load_pipeline(write_pipeline(tmp_path, "stages:\n  first: {}\n  second: {}\n"))
    with pytest.raises(StageError, match=r"stage second needs a\.txt"):
        run_pipeline(log, tmp_path / "out", spec, start="second")
    with pytest.raises(ConfigError, match="'third' is not in pipeline"):
        run_pipeline(log, tmp_path / "out", spec, until="third")


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("stages:\n  first: {}\n  sekond: {}\n", r"p\.yaml:3: unknown stage 'sekond'"),
        (
            "stages:\n  first:\n    factr: 3\n",
            r"p\.yaml:3: unknown parameter 'stages\.first\.factr'",
        ),
        ("stages:\n  first:\n    factor: lots\n", r"p\.yaml:3: 'stages\.first\.factor'"),
        ("stage:\n  first: {}\n", r"p\.yaml:1: unknown key 'stage'"),
        ("stages: []\n", "'stages' must be a non-empty mapping"),
    ],
)
def test_pipeline_errors_name_the_line(
    fake_stages: None, tmp_path: Path, body: str, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        load_pipeline(write_pipeline(tmp_path, body))


def test_unknown_pipeline_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"known pipelines: .*backpack"):
        load_pipeline("no-such-pipeline")


def test_overrides_reach_the_stage_and_change_its_fingerprint(
    fake_stages: None, tmp_path: Path, log: Path
) -> None:
    body = "stages:\n  first: {}\n  second: {}\n"
    spec = load_pipeline(write_pipeline(tmp_path, body), parse_overrides(["first.factor=3"]))
    assert spec.configs["first"] == FakeConfig(factor=3) and spec.configs["second"] == FakeConfig()
    run_pipeline(log, tmp_path / "out", spec)
    assert (tmp_path / "out" / "a.txt").read_text() == "datax3\n"
    again = load_pipeline(write_pipeline(tmp_path, body), parse_overrides(["first.factor=4"]))
    summary = run_pipeline(log, tmp_path / "out", again)
    assert summary["first"]["status"] == "done"


def test_the_packaged_pipelines_take_the_single_stage_options() -> None:
    spec = load_pipeline(
        "backpack",
        parse_overrides(
            ["slam2d.odometry_topic=/wheel/odom", "gating.max_range=60", "unwind.rig=calibrated"]
        ),
    )
    assert spec.configs["slam2d"].model_dump()["odometry_topic"] == "/wheel/odom"
    assert spec.gating.max_range == 60.0
    assert spec.effective_config()["gating"]["max_range"] == 60.0


@pytest.mark.parametrize(
    ("assignments", "message"),
    [
        (["first.factor"], "expected SECTION.KEY=VALUE"),
        (["factor=3"], "expected SECTION.KEY=VALUE"),
        (["third.factor=3"], "no section 'third'"),
        (["first.factr=3"], r"unknown parameter 'stages\.first\.factr'"),
        (["first.factor=[1"], "not valid YAML"),
    ],
)
def test_bad_overrides_are_one_line(
    fake_stages: None, tmp_path: Path, assignments: list[str], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        load_pipeline(
            write_pipeline(tmp_path, "stages:\n  first: {}\n"), parse_overrides(assignments)
        )


def test_run_refuses_a_bad_set_before_any_stage(tmp_path: Path) -> None:
    import subprocess
    import sys

    log = tmp_path / "log.bag"
    log.write_bytes(b"")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "lasermap_cli",
            "run",
            str(log),
            "-o",
            str(tmp_path / "o"),
            "--set",
            "gating.max_rang=60",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 3 and "max_rang" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_an_unwind_of_the_calibrated_rig_reruns_when_the_rig_changes(tmp_path: Path) -> None:
    """rig.yaml is an input of unwind with ``rig: calibrated``: its contents are in the
    fingerprint, so a new calibration makes the unwind stale."""
    from lasermap_cli.config.unwind import UnwindConfig
    from lasermap_cli.pipeline import STAGES, fingerprint

    spec = STAGES["unwind"]
    log = tmp_path / "log.bag"
    log.write_bytes(b"x")
    (tmp_path / "trajectory_2d.tum").write_text("0 0 0 0 0 0 0 1\n")
    (tmp_path / "rig.yaml").write_text("base_frame: base_link\n")
    ctx = StageContext(log=log, out_dir=tmp_path, config=UnwindConfig(rig="calibrated"))
    assert spec.required_inputs(ctx.config) == ("trajectory_2d.tum", "rig.yaml")
    before = fingerprint(spec, ctx)
    (tmp_path / "rig.yaml").write_text("base_frame: base_link\nsensors: {}\n")
    assert fingerprint(spec, ctx) != before
    prior = StageContext(log=log, out_dir=tmp_path, config=UnwindConfig())
    assert spec.required_inputs(prior.config) == ("trajectory_2d.tum",)
