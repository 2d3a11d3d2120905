"""`lasermap run` killed outright (SIGKILL: no handler runs) or interrupted (SIGINT) at random
moments, then rerun: the same outputs, byte for byte, as a run that was never stopped."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

OUTPUTS = (
    "trajectory_2d.tum",
    "map_2d.pgm",
    "map_2d.yaml",
    "cloud_unwound.laz",
    "rig.yaml",
    "trajectory.tum",
    "cloud.laz",
    "occupancy.pgm",
    "occupancy.yaml",
)


def _run(log: Path, out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "lasermap_cli", "run", str(log), "-o", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, float]:
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    root = tmp_path_factory.mktemp("kill")
    log = write_survey(simulate_survey(preset_config("tiny", seed=5)), root / "log", fmt="mcap")
    started = time.perf_counter()
    assert _run(log, root / "reference").wait(timeout=600) == 0
    return log, root / "reference", time.perf_counter() - started


@pytest.mark.parametrize(("how", "seed"), [(signal.SIGKILL, 0), (signal.SIGINT, 1)])
def test_a_stopped_run_resumes_to_the_same_outputs(
    how: signal.Signals, seed: int, reference: tuple[Path, Path, float], tmp_path: Path
) -> None:
    log, done, wall = reference
    out = tmp_path / "out"
    rng = np.random.default_rng(seed)
    stopped = 0
    for fraction in sorted(rng.uniform(0.15, 0.9, 2)):  # two stops, somewhere in the stages
        process = _run(log, out)
        try:
            process.wait(timeout=fraction * wall)
        except subprocess.TimeoutExpired:
            process.send_signal(how)
            stopped += process.wait(timeout=60) != 0
    assert stopped  # at least one run was stopped before it finished
    assert _run(log, out).wait(timeout=600) == 0
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (done / name).read_bytes(), name
    assert not [p.name for p in out.rglob("*") if ".tmp." in p.name or ".staging." in p.name]
