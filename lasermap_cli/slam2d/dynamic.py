"""Dynamic-object candidates in a 2D scan: small foreground segments (people walking by).

A person seen by a horizontal profiler is a short run of neighbouring returns standing in front
of the background on both sides (range jumps up, or no return, at both ends). In a corridor such
a blob can be the only feature along the axis, and point-to-line ICP then follows the person
(cf. the segmentation of moving objects in 2D scans, Wang & Thorpe 2002; Schulz et al. 2001).
`foreground_blobs` finds these runs; the tracker keeps them out of the registration unless the
map confirms them as static (a pillar: its cells have gathered weight over many scans).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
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
    out = np.full(len(ranges), -1, np.intp)
    if len(ranges) >= 3:
        _label_blobs(
            np.ascontiguousarray(ranges, np.float64),
            np.ascontiguousarray(valid, np.bool_),
            angle_increment,
            max_width,
            min_beams,
            min_jump,
            break_distance,
            out,
        )
    return out


@njit(cache=True, nogil=True)
def _label_blobs(
    ranges: F64,
    valid: NDArray[np.bool_],
    angle_increment: float,
    max_width: float,
    min_beams: int,
    min_jump: float,
    break_distance: float,
    out: NDArray[np.intp],
) -> None:
    """`foreground_blobs` in one pass over the segments."""
    n = len(ranges)
    label = 0
    b = 0
    while b < n:
        if not valid[b]:
            b += 1
            continue
        start = b
        while (
            b + 1 < n
            and valid[b + 1]
            and abs(ranges[b + 1] - ranges[b]) <= break_distance + 2.0 * angle_increment * ranges[b]
        ):
            b += 1
        end = b
        b += 1
        if start == 0 or end == n - 1 or end - start + 1 < min_beams:
            continue
        a0 = start * angle_increment
        a1 = end * angle_increment
        r0, r1 = ranges[start], ranges[end]
        width = math.hypot(
            r1 * math.cos(a1) - r0 * math.cos(a0), r1 * math.sin(a1) - r0 * math.sin(a0)
        )
        # beyond each end: no return (infinitely far), or one at least min_jump farther
        left = ranges[start - 1] if valid[start - 1] else math.inf
        right = ranges[end + 1] if valid[end + 1] else math.inf
        if width <= max_width and left >= r0 + min_jump and right >= r1 + min_jump:
            out[start : end + 1] = label
            label += 1
