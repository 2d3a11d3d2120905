"""What the tracker's per-scan status says about a survey: unmatched and weakly observed
stretches, as report.json lists them and the stage warns about them."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from lasermap_cli.slam2d.slam import ScanStatus

__all__ = ["Stretch", "failed_stretches", "runs", "weak_stretches"]


@dataclass(frozen=True)
class Stretch:
    """Consecutive scans sharing a condition: first and last mid time (s), their count, the
    first scan's reason (unmatched) or the smallest weakest-direction figure (weak)."""

    start: float
    end: float
    scans: int
    reason: str = ""
    weakest_returns: float | None = None

    @property
    def duration(self) -> float:
        return self.end - self.start

    def failed_dict(self) -> dict[str, float | int | str]:
        return {"start": self.start, "end": self.end, "scans": self.scans, "reason": self.reason}

    def weak_dict(self) -> dict[str, float | int | None]:
        return {
            "start": self.start,
            "end": self.end,
            "scans": self.scans,
            "weakest_returns": self.weakest_returns,
        }


def runs(
    status: Sequence[ScanStatus], member: Callable[[ScanStatus], bool]
) -> list[list[ScanStatus]]:
    """Maximal runs of consecutive scans for which ``member(scan)`` holds."""
    out: list[list[ScanStatus]] = []
    previous = False
    for s in status:
        inside = bool(member(s))
        if inside and previous:
            out[-1].append(s)
        elif inside:
            out.append([s])
        previous = inside
    return out


def weak_stretches(
    status: Sequence[ScanStatus], min_returns: float, min_duration: float
) -> list[Stretch]:
    """Runs of consecutive scans, at least ``min_duration`` s long, whose registration held the
    least observed direction with fewer than ``min_returns`` (unregistered scans count as weak)."""
    out: list[Stretch] = []
    for run in runs(status, lambda s: not (s.weakest_returns >= min_returns)):  # NaN: weak
        if run[-1].time - run[0].time < min_duration:
            continue
        finite = [s.weakest_returns for s in run if math.isfinite(s.weakest_returns)]
        out.append(
            Stretch(
                round(run[0].time, 6),
                round(run[-1].time, 6),
                len(run),
                weakest_returns=round(min(finite), 1) if finite else None,
            )
        )
    return out


def failed_stretches(status: Sequence[ScanStatus]) -> list[Stretch]:
    """Runs of consecutive unmatched scans, with the first scan's reason."""
    return [
        Stretch(round(run[0].time, 6), round(run[-1].time, 6), len(run), reason=run[0].reason)
        for run in runs(status, lambda s: not s.matched)
    ]
