"""Dynamic-object candidates in a 2D scan: small foreground segments (people walking by).

A person seen by a horizontal profiler is a short run of neighbouring returns standing in front
of the background on both sides (range jumps up, or no return, at both ends). In a corridor such
a blob can be the only feature along the axis, and point-to-line ICP then follows the person
(cf. the segmentation of moving objects in 2D scans, Wang & Thorpe 2002; Schulz et al. 2001).
`foreground_blobs` finds these runs; the tracker keeps them out of the registration unless the
map confirms them as static (a pillar: its cells have gathered weight over many scans).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["foreground_blobs"]

F64 = NDArray[np.float64]


def foreground_blobs(
    ranges: F64,
    valid: NDArray[np.bool_],
    angle_increment: float,
    *,
    max_width: float = 0.7,
    min_beams: int = 3,
    min_jump: float = 0.25,
    break_distance: float = 0.15,
) -> NDArray[np.intp]:
    """Label (0, 1, …) of the small foreground segment each beam belongs to, −1 for none.

    Neighbouring valid returns whose ranges differ by at most ``break_distance`` (m, plus the
    beam spacing at that range) form a segment; a segment is a blob when its end points are at
    most ``max_width`` (m) apart, it has at least ``min_beams`` returns (single far returns are
    edges, not people) and the beam beyond each end is invalid or at least ``min_jump``
    (m) farther than the segment's nearer end. Segments touching the field of view's edge are
    not blobs (what lies beyond is unknown).
    """
    n = len(ranges)
    out = np.full(n, -1, np.intp)
    if n < 3 or not np.any(valid):
        return out
    r = np.where(valid, ranges, np.inf)
    dr = np.abs(np.diff(np.where(valid, ranges, 0.0)))
    link = valid[:-1] & valid[1:] & (dr <= break_distance + 2.0 * angle_increment * r[:-1])
    # segment starts: a valid beam not linked to its predecessor
    start = np.flatnonzero(valid & ~np.concatenate([[False], link]))
    end = np.flatnonzero(valid & ~np.concatenate([link, [False]]))
    if len(start) == 0:
        return out
    a0 = start * angle_increment
    a1 = end * angle_increment
    width = np.hypot(
        r[end] * np.cos(a1) - r[start] * np.cos(a0), r[end] * np.sin(a1) - r[start] * np.sin(a0)
    )
    inner = (start > 0) & (end < n - 1)
    left = np.where(inner, r[np.maximum(start - 1, 0)], -np.inf)  # inf where no return
    right = np.where(inner, r[np.minimum(end + 1, n - 1)], -np.inf)
    blob = (
        inner
        & (end - start + 1 >= min_beams)
        & (width <= max_width)
        & (left >= r[start] + min_jump)
        & (right >= r[end] + min_jump)
    )
    if np.any(blob):
        lengths = end[blob] - start[blob] + 1
        idx = np.repeat(start[blob], lengths) + (
            np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        )
        out[idx] = np.repeat(np.arange(len(lengths)), lengths)
    return out
