"""slam2d on the first 600 scans of the real Freiburg building 079 log (laser only, defaults).

Skipped when ``../shared/data/carmen`` (the shared real logs) is absent. The full logs run in
tests/benchmarks/bench_slam2d_real.py.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from lasermap_cli.geometry.planar import PlanarErrors, planar_errors
from lasermap_cli.io.carmen import read_carmen
from lasermap_cli.io.logs import detect_topics, open_log
from lasermap_cli.slam2d import Slam2dResult, run_slam2d

LOG = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "carmen"
LOG = LOG / "freiburg-079-corrected.log.gz"
FIRST = 600

pytestmark = pytest.mark.skipif(
    not LOG.is_file(), reason=f"the shared real CARMEN logs are absent ({LOG} not found)"
)


@pytest.fixture(scope="module")
def freiburg() -> tuple[Slam2dResult, PlanarErrors, float]:
    with open_log(LOG) as log:
        topic = detect_topics(log, require_scanner=False).profiler
        assert topic is not None
        scans = list(log.scans(topic))[:FIRST]
    reference = read_carmen(LOG).lasers[topic].reference
    assert reference is not None
    started = time.perf_counter()
    res = run_slam2d(scans)
    wall = time.perf_counter() - started
    return res, planar_errors(res.poses, reference[:FIRST]), wall


def test_freiburg_first_600_scans_track_without_a_gap(
    freiburg: tuple[Slam2dResult, PlanarErrors, float],
) -> None:
    res, errors, wall = freiburg
    assert res.unmatched == 0 and res.verdict == ""
    assert errors.ate_rmse_m <= 0.10  # 7.5 cm on 2026-12-20 (was 7.7 before issue 20's search)
    assert wall < 60.0


@pytest.mark.xfail(
    strict=True, reason="issue 20 target; 7.5 cm today: the first corridor comes out ~0.4 % short"
)
def test_freiburg_first_600_scans_within_5_cm(
    freiburg: tuple[Slam2dResult, PlanarErrors, float],
) -> None:
    assert freiburg[1].ate_rmse_m <= 0.05
