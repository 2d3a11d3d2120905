"""`lasermap run` on a real (tiny simulated) survey: interrupted mid-stage, rerun, same outputs."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import laspy
import numpy as np
import pytest

from lasermap_cli.errors import Interrupted
from lasermap_cli.pipeline import load_pipeline, run_pipeline
from lasermap_cli.progress import ProgressCallback

pytestmark = pytest.mark.slow

PIPELINE = "stages:\n  slam2d: {}\n  unwind: {}\n  export: {}\n"


@contextmanager
def quiet(description: str, total: int | None, unit: str) -> Iterator[ProgressCallback]:
    yield lambda n=1: None


@contextmanager
def interrupt_unwind_halfway(
    description: str, total: int | None, unit: str
) -> Iterator[ProgressCallback]:
    """Like Ctrl-C in the middle of the unwind stage."""
    done = 0

    def advance(n: int = 1) -> None:
        nonlocal done
        done += n
        if description.startswith("unwind") and total and done > total // 2:
            raise KeyboardInterrupt

    yield advance


@pytest.fixture(scope="module")
def survey(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    return write_survey(
        simulate_survey(preset_config("tiny", seed=3)), tmp_path_factory.mktemp("log"), fmt="bag"
    )


def test_interrupted_run_resumes_to_the_same_outputs(survey: Path, tmp_path: Path) -> None:
    pipeline_file = tmp_path / "p.yaml"
    pipeline_file.write_text(PIPELINE)
    pipeline = load_pipeline(pipeline_file)

    interrupted = tmp_path / "interrupted"
    with pytest.raises(Interrupted, match="during stage unwind"):
        run_pipeline(survey, interrupted, pipeline, progress=interrupt_unwind_halfway)
    assert (interrupted / "trajectory_2d.tum").is_file()
    assert not (interrupted / "cloud_unwound.laz").exists()
    assert not [p.name for p in interrupted.iterdir() if ".tmp." in p.name]

    summary = run_pipeline(survey, interrupted, pipeline, progress=quiet)
    assert [s["status"] for s in summary.values()] == ["skipped", "done", "done"]

    reference = tmp_path / "reference"
    run_pipeline(survey, reference, pipeline, progress=quiet)
    for name in ("trajectory_2d.tum", "map_2d.pgm", "map_2d.yaml", "occupancy.pgm"):
        assert (interrupted / name).read_bytes() == (reference / name).read_bytes(), name
    a, b = (
        laspy.read(interrupted / "cloud_unwound.laz"),
        laspy.read(reference / "cloud_unwound.laz"),
    )
    assert len(a.points) == len(b.points) > 10_000
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.gps_time, b.gps_time)


def test_refined_and_unwound_clouds_hold_the_same_points(survey: Path, tmp_path: Path) -> None:
    """One gating for every stage: refine's cloud.laz is cloud_unwound.laz's points (the same
    times and slices), moved."""
    pipeline_file = tmp_path / "p.yaml"
    pipeline_file.write_text(
        "gating: {min_range: 0.8, blind_sectors_deg: [[150, -150]]}\n"
        "stages:\n  slam2d: {}\n  unwind: {}\n  refine: {}\n"
    )
    out = tmp_path / "out"
    run_pipeline(survey, out, load_pipeline(pipeline_file), progress=quiet)
    unwound, refined = laspy.read(out / "cloud_unwound.laz"), laspy.read(out / "cloud.laz")
    assert len(unwound.points) == len(refined.points) > 10_000

    def keys(cloud: laspy.LasData) -> np.ndarray:
        key = np.rec.fromarrays([np.asarray(cloud.gps_time), np.asarray(cloud.point_source_id)])
        return np.sort(key)

    np.testing.assert_array_equal(keys(unwound), keys(refined))
    ranges = np.linalg.norm(unwound.xyz - np.asarray(refined.xyz), axis=1)
    assert np.median(ranges) < 0.5  # moved by the refinement, not replaced


def test_an_export_option_s_files_are_outputs_a_resumed_run_checks(
    survey: Path, tmp_path: Path
) -> None:
    """export's floor/ceiling grids (asked for in the pipeline file) are the stage's outputs:
    one deleted, the resumed run writes the export again; all there, it is up to date."""
    pipeline_file = tmp_path / "p.yaml"
    pipeline_file.write_text(PIPELINE.replace("export: {}", "export: {floor_ceiling: true}"))
    pipeline = load_pipeline(pipeline_file)
    out = tmp_path / "out"
    run_pipeline(survey, out, pipeline, progress=quiet)
    assert (out / "floor.pgm").is_file() and (out / "ceiling.yaml").is_file()
    summary = run_pipeline(survey, out, pipeline, progress=quiet)
    assert [s["status"] for s in summary.values()] == ["skipped", "skipped", "skipped"]
    (out / "floor.pgm").unlink()
    summary = run_pipeline(survey, out, pipeline, progress=quiet)
    assert [s["status"] for s in summary.values()] == ["skipped", "skipped", "done"]
    assert (out / "floor.pgm").is_file()
