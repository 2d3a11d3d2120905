"""What `run_slam2d` returns: per-scan poses and status, the submaps and the loop closures."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "LoopClosure",
    "ScanStatus",
    "Slam2dResult",
    "Slam2dTrackingError",
    "UnmatchedStretch",
    "check_tracking",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ScanStatus:
    """What happened to one scan."""

    time: float  # mid time of the scan (log time, s)
    matched: bool
    reason: str  # "" when matched; else why not (no returns, low inlier ratio, …)
    inlier_ratio: float
    rms: float
    degenerate: int
    submap: int
    # smallest eigenvalue of the registration's translational JᵀJ: about how many returns
    # constrain the least observed direction (a corridor's axis); NaN when not registered
    weakest_returns: float = float("nan")


@dataclass(frozen=True)
class LoopClosure:
    """An accepted loop edge: ``relative`` = T_old_new (x, y, yaw) between submaps ``old`` and
    ``new``, with the inlier vote that accepted it."""

    old: int
    new: int
    relative: F64
    inlier_ratio: float
    inliers: int


@dataclass(frozen=True)
class UnmatchedStretch:
    """Consecutive scans ``first``…``last`` (indices) that stayed unmatched: their times, where
    the pose was held (map frame, after loop closure) and whether a later scan matched again."""

    first: int
    last: int
    start: float  # s, log time of the first
    end: float  # s, log time of the last
    x: float
    y: float
    recovered: bool

    @property
    def scans(self) -> int:
        return self.last - self.first + 1

    def to_dict(self) -> dict[str, float | int | bool]:
        """Plain values for report.json."""
        return {
            "first": self.first,
            "last": self.last,
            "scans": self.scans,
            "start": round(self.start, 3),
            "end": round(self.end, 3),
            "x": round(self.x, 3),
            "y": round(self.y, 3),
            "recovered": self.recovered,
        }


class Slam2dTrackingError(RuntimeError):
    """The SLAM lost track (see `check_tracking`); the message is one line for the user."""

    def __init__(self, message: str, result: Slam2dResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass
class Slam2dResult:
    """Per-scan sensor poses (x, y, yaw) of the profiler in the map frame, and what happened."""

    times: F64
    poses: F64  # after loop closure
    poses_odometry: F64  # as tracked, before loop closure
    status: list[ScanStatus]
    loops: list[LoopClosure]
    submap_poses: F64
    submap_poses_odometry: F64
    loop_candidates: int = 0
    ransac_runs: int = 0
    stationary_scans: int = 0
    odometry_scans: int = 0  # scans predicted with the odometry prior
    correlative_searches: int = 0  # scans matched after a correlative scan-to-map search
    restarts: int = 0  # fresh submaps begun after the track was lost (`Tracker.track`)
    # the run failed when more than this share of scans stayed unmatched (`verdict`)
    max_unmatched_share: float = 0.05
    # an unmatched stretch at the end of the log this long (scans) is a lost track
    lost_min_scans: int = 5
    _stretches: list[UnmatchedStretch] | None = field(default=None, repr=False)

    @property
    def unmatched(self) -> int:
        """Scans that stayed unmatched (the first scan, which starts the map, counts as matched)."""
        return sum(not s.matched for s in self.status)

    @property
    def unmatched_share(self) -> float:
        """``unmatched`` / scans (0 for no scans)."""
        return self.unmatched / len(self.status) if self.status else 0.0

    @property
    def unmatched_stretches(self) -> list[UnmatchedStretch]:
        """Every run of consecutive unmatched scans, in order."""
        if self._stretches is None:
            out: list[UnmatchedStretch] = []
            n = len(self.status)
            k = 0
            while k < n:
                if self.status[k].matched:
                    k += 1
                    continue
                j = k
                while j + 1 < n and not self.status[j + 1].matched:
                    j += 1
                out.append(
                    UnmatchedStretch(
                        first=k,
                        last=j,
                        start=self.status[k].time,
                        end=self.status[j].time,
                        x=float(self.poses[k, 0]),
                        y=float(self.poses[k, 1]),
                        recovered=j + 1 < n,
                    )
                )
                k = j + 1
            self._stretches = out
        return self._stretches

    @property
    def lost_track(self) -> bool:
        """Whether the track was lost and never recovered: the log ends in an unmatched stretch
        of at least ``lost_min_scans`` scans."""
        runs = self.unmatched_stretches
        return bool(runs) and not runs[-1].recovered and runs[-1].scans >= self.lost_min_scans

    @property
    def verdict(self) -> str:
        """ "" when the run is usable; else one line that says how much stayed unmatched and
        where: more than ``max_unmatched_share`` of the scans, or a track lost for good."""
        share = self.unmatched_share
        too_many = share > self.max_unmatched_share
        if not (too_many or self.lost_track):
            return ""
        runs = self.unmatched_stretches
        longest = max(runs, key=lambda r: (r.scans, -r.first))
        where = (
            f"longest unmatched stretch: scans {longest.first}–{longest.last} "
            f"({longest.start:.1f}–{longest.end:.1f} s, held at x {longest.x:.2f} m, "
            f"y {longest.y:.2f} m)"
        )
        head = f"slam2d lost track: {self.unmatched} of {len(self.status)} scans unmatched "
        head += f"({share:.1%}"
        head += f", more than {self.max_unmatched_share:.0%})" if too_many else ")"
        if self.lost_track:
            last = runs[-1]
            head += f", never recovered after scan {last.first} ({last.start:.1f} s)"
        return f"{head}; {where}"


def check_tracking(result: Slam2dResult) -> Slam2dResult:
    """``result`` when its `Slam2dResult.verdict` is empty; else raise `Slam2dTrackingError`
    with that one line (the stage turns it into a non-zero exit unless ``--allow-partial``)."""
    if result.verdict:
        raise Slam2dTrackingError(result.verdict, result)
    return result
