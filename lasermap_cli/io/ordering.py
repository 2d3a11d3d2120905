"""Messages into stamp order as they stream: logs record in arrival order, and drivers,
bridges and merged bags deliver some messages late or twice.

A bounded window holds the most recent messages; the oldest leaves when the window is full, so
anything delayed by fewer than ``window`` messages is put back in place, and memory stays
bounded. A message with the stamp of the one before it is a duplicate (a trajectory cannot have
two poses at one time) and is dropped; one later than the window allows is dropped too. Every
case is counted for the stage's warning and report.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

__all__ = ["StampOrder", "in_stamp_order"]

T = TypeVar("T")


@dataclass
class StampOrder:
    """What putting a stream into stamp order did."""

    messages: int = 0  # read
    reordered: int = 0  # arrived before a message with an earlier stamp, put back in place
    duplicates: int = 0  # the same stamp as the message before it: dropped
    too_late: int = 0  # later than the window could repair: dropped

    @property
    def dropped(self) -> int:
        return self.duplicates + self.too_late

    def describe(self, what: str) -> str | None:
        """One sentence for a warning, or None when the stream was in order."""
        parts = []
        if self.reordered:
            parts.append(f"{self.reordered} {what} arrived out of stamp order and were sorted")
        if self.duplicates:
            parts.append(f"{self.duplicates} with a repeated stamp were dropped")
        if self.too_late:
            parts.append(f"{self.too_late} too late to sort were dropped")
        return "; ".join(parts) if parts else None

    def as_dict(self) -> dict[str, int]:
        return {
            "reordered": self.reordered,
            "duplicates_dropped": self.duplicates,
            "late_dropped": self.too_late,
        }


@dataclass(order=True)
class _Held(Generic[T]):
    stamp: float
    seq: int
    item: T


def in_stamp_order(
    items: Iterable[T],
    stamp: Callable[[T], float],
    order: StampOrder,
    *,
    window: int = 256,
) -> Iterator[T]:
    """``items`` with strictly increasing ``stamp``, sorted within ``window`` messages."""
    if window < 1:
        raise ValueError("window must be at least 1")
    held: list[_Held[T]] = []
    newest = float("-inf")
    last: float | None = None

    def release() -> Iterator[T]:
        nonlocal last
        out = heapq.heappop(held)
        if last is not None and out.stamp <= last:
            if out.stamp == last:
                order.duplicates += 1
            else:
                order.too_late += 1
            return
        last = out.stamp
        yield out.item

    for seq, item in enumerate(items):
        t = float(stamp(item))
        order.messages += 1
        if t < newest:
            order.reordered += 1
        newest = max(newest, t)
        heapq.heappush(held, _Held(t, seq, item))
        if len(held) > window:
            yield from release()
    while held:
        yield from release()
