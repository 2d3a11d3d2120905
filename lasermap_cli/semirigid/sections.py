"""Points for the optimisation and the sections of the trajectory.

A *section* is represented by every N-th slice; it spans the ±N slices around that slice, and a
slice's correction is interpolated linearly between its two representatives (hat functions), so
that sections move rigidly near their centre and blend into their neighbours (Elseberg et al.
2013, §3: "each section … treated as a rigid scan" for the first, globally consistent step).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min

__all__ = [
    "nearest_section",
    "section_representatives",
    "section_representatives_by_time",
    "spread_section_twists",
    "voxel_subsample",
]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def voxel_subsample(points: F64, groups: I64, voxel: float, origin: F64 | None = None) -> I64:
    """Indices of one point per (group, voxel) cell — the one nearest the cell centre — sorted.

    Grouping (e.g. by section) keeps each pass's own sample of a surface, which the pairing
    between passes needs; taking the point nearest the centre (not the first scanned) keeps the
    samples of passes in opposite sweep directions from being offset against each other. The
    cells are aligned on ``origin`` (default: the points' minimum corner); a fixed origin lets
    a survey be sampled in pieces of whole groups with the same result as at once."""
    if len(points) == 0:
        return np.zeros(0, np.int64)
    scaled = (points - (column_min(points) if origin is None else origin)) / voxel
    cells = np.floor(scaled).astype(np.int64)
    offset = scaled - cells - 0.5
    del scaled
    cells -= column_min(cells)
    span = column_max(cells) + 1
    key = ((groups.astype(np.int64) * span[0] + cells[:, 0]) * span[1] + cells[:, 1]) * span[
        2
    ] + cells[:, 2]
    del cells
    d2 = np.einsum("ij,ij->i", offset, offset)  # in [0, 0.75]
    if int(key.max()) < np.iinfo(np.int64).max >> 11:
        # one sort of the cell key with the (quantised) distance to the centre below it
        order = np.argsort((key << 10) | np.minimum(d2 * 1365, 1023).astype(np.int64))
    else:
        order = np.lexsort((d2, key))
    first = np.ones(len(order), bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    return np.sort(order[first]).astype(np.int64)


def section_representatives(n_nodes: int, every: int) -> I64:
    """Node indices of the section representatives: every ``every``-th node, and the last."""
    reps = np.arange(0, n_nodes, max(every, 1), dtype=np.int64)
    if reps[-1] != n_nodes - 1:
        reps = np.append(reps, n_nodes - 1)
    return reps


def section_representatives_by_time(node_times: F64, length: float) -> I64:
    """Node indices of section representatives about ``length`` seconds apart: the first node,
    the node nearest each multiple of ``length`` after it, and the last (no duplicates)."""
    n = len(node_times)
    span = float(node_times[-1] - node_times[0])
    count = max(round(span / max(length, 1e-9)), 1)
    marks = node_times[0] + span * np.arange(count + 1) / count
    reps = np.clip(np.searchsorted(node_times, marks), 0, n - 1)
    left = np.clip(reps - 1, 0, n - 1)
    closer = np.abs(node_times[left] - marks) < np.abs(node_times[reps] - marks)
    reps = np.where(closer, left, reps)
    reps[0], reps[-1] = 0, n - 1
    return np.unique(reps).astype(np.int64)


def nearest_section(nodes: I64, reps: I64) -> I64:
    """Index (into ``reps``) of the representative nearest to each node."""
    i = np.clip(np.searchsorted(reps, nodes), 1, max(len(reps) - 1, 1))
    if len(reps) == 1:
        return np.zeros(len(nodes), np.int64)
    left = reps[i - 1]
    right = reps[i]
    return np.where(nodes - left <= right - nodes, i - 1, i).astype(np.int64)


def spread_section_twists(xi_sections: F64, reps: I64, n_nodes: int) -> F64:
    """Per-node twists (n_nodes, 6), linear between the representatives' twists."""
    nodes = np.arange(n_nodes, dtype=np.float64)
    if len(reps) == 1:
        return np.repeat(xi_sections[:1], n_nodes, axis=0)
    return np.stack([np.interp(nodes, reps, xi_sections[:, k]) for k in range(6)], axis=1)
