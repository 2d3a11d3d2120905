"""Weakly observed stretches: where the scans hardly see one direction, the report says so."""

from __future__ import annotations

import math

import numpy as np

from lasermap_cli.slam2d import run_slam2d
from lasermap_cli.slam2d.status import weak_stretches
from tests.slam2d.walls import make_scans, room_walls


def _walk(
    x0: float, y0: float, length: float, seconds: float = 4.0
) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, seconds, 1 / 25)
    x = x0 + length * t / seconds
    y = y0 + 0.05 * np.sin(2 * math.pi * t / 2.0)
    yaw = np.arctan2(np.gradient(y, t), np.gradient(x, t))
    return t, np.column_stack([x, y, yaw])


def test_a_featureless_corridor_is_reported_and_a_room_is_not() -> None:
    t, truth = _walk(5.0, 1.2, 4.0)
    corridor = np.array([[-50.0, 0.0, 110.0, 0.0], [-50.0, 2.4, 110.0, 2.4]])
    in_corridor = run_slam2d(make_scans(corridor, t, truth, max_range=20.0), initial_pose=truth[0])
    t, truth = _walk(3.0, 5.0, 4.0)
    in_room = run_slam2d(make_scans(room_walls(), t, truth, max_range=20.0), initial_pose=truth[0])

    weakest = np.array([s.weakest_returns for s in in_corridor.status[1:]])
    # nothing but the two walls: along the axis only the normals' noise (a few returns' worth)
    assert np.all(weakest < 5.0)
    assert np.nanmin([s.weakest_returns for s in in_room.status[1:]]) > 10.0

    runs = weak_stretches(in_corridor.status, 10.0, 1.0)
    assert len(runs) == 1 and runs[0].scans == len(in_corridor.status)
    assert runs[0].end - runs[0].start > 3.5
    assert weak_stretches(in_room.status, 10.0, 1.0) == []
    # shorter than the reporting duration: not listed
    assert weak_stretches(in_corridor.status[:20], 10.0, 1.0) == []


def test_failed_runs_are_grouped_with_their_first_reason() -> None:
    from lasermap_cli.slam2d.slam import ScanStatus
    from lasermap_cli.slam2d.status import failed_stretches

    def scan(t: float, matched: bool, reason: str = "") -> ScanStatus:
        return ScanStatus(t, matched, reason, 1.0, 0.01, 0, 0)

    status = [
        scan(0.0, True),
        scan(0.1, False, "no valid returns"),
        scan(0.2, False, "empty model"),
        scan(0.3, True),
        scan(0.4, False, "match failed"),
    ]
    assert [f.failed_dict() for f in failed_stretches(status)] == [
        {"start": 0.1, "end": 0.2, "scans": 2, "reason": "no valid returns"},
        {"start": 0.4, "end": 0.4, "scans": 1, "reason": "match failed"},
    ]
