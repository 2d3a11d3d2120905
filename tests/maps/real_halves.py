"""The two halves of a real CARMEN walk mapped apart and scored against each other.

A building does not change between the first and the second half of a walk (people aside), so
without a true map a profiler-map rule can still be judged on real data: one that keeps the
walls it saw and invents none makes the halves' maps agree more. Used by
tests/maps/test_occupancy_real.py and tests/benchmarks/bench_maps_real.py.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

CARMEN = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "carmen"


def half_maps(path: Path, surface_margins: Sequence[float | None]) -> list[dict[str, Any]]:
    """The two halves' maps of one log scored against each other, once per ``surface_margin``
    of `profiler_occupancy` (the log read once)."""
    from scipy.spatial.transform import Rotation

    from lasermap_cli.geometry.trajectory import Trajectory
    from lasermap_cli.io.carmen import read_carmen
    from lasermap_cli.io.logs import detect_topics, open_log

    with open_log(path) as log:
        topic = detect_topics(log, require_scanner=False).profiler
        assert topic is not None
        scans = list(log.scans(topic))
    reference = read_carmen(path).lasers[topic].reference
    assert reference is not None
    stamps = np.array([s.stamp for s in scans])
    order = np.argsort(stamps, kind="stable")
    keep = np.r_[True, np.diff(stamps[order]) > 1e-6]  # one pose per stamp
    order = order[keep]
    stamps, poses = stamps[order], reference[: len(scans)][order]
    # the reference is one pose per scan: every beam takes its scan's pose
    scans = [dataclasses.replace(scans[i], time_increment=0.0) for i in order]
    lo, hi = poses[:, :2].min(axis=0) - 30.0, poses[:, :2].max(axis=0) + 30.0
    bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    halves = []
    for part in np.array_split(np.arange(len(scans)), 2):
        trajectory = Trajectory(
            stamps[part],
            Rotation.from_euler("z", np.unwrap(poses[part, 2])[:, None]),
            np.column_stack([poses[part, :2], np.zeros(len(part))]),
        )
        halves.append(([scans[i] for i in part], trajectory))
    return [_scored(halves, margin, bounds) for margin in surface_margins]


def _scored(
    halves: list[tuple[list[Any], Any]], margin: float | None, bounds: Any
) -> dict[str, Any]:
    from lasermap_cli.io.grids import OccupancyGrid
    from lasermap_cli.maps.compare import compare_grids
    from lasermap_cli.maps.occupancy import profiler_occupancy

    grids = []
    for half_scans, trajectory in halves:
        states, counts = profiler_occupancy(
            half_scans,
            trajectory,
            np.eye(4),
            resolution=0.05,
            surface_margin=margin,
            max_range=25.0,
            bounds=bounds,
        )
        grids.append(OccupancyGrid(states, counts.resolution, (*counts.origin, 0.0)))
    ab = compare_grids(grids[0], grids[1], tolerance=0.1)
    ba = compare_grids(grids[1], grids[0], tolerance=0.1)
    return {
        "scans": sum(len(h[0]) for h in halves),
        "occupied_cells": [ab.occupied_a, ab.occupied_b],
        "precision_first_vs_second": round(ab.occupied_precision, 4),
        "recall_seen_first_vs_second": round(ab.occupied_recall_seen, 4),
        "precision_second_vs_first": round(ba.occupied_precision, 4),
        "recall_seen_second_vs_first": round(ba.occupied_recall_seen, 4),
        "iou_occupied_tolerant": round(ab.iou_occupied_tolerant, 4),
    }
