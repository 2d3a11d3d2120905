"""The point cloud record every stage passes around: xyz plus per-point attributes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Cloud"]


@dataclass(frozen=True)
class Cloud:
    """N points in one frame (usually ``map``).

    xyz: (N, 3) float64 metres; time: (N,) float64 log time in seconds (absolute, never float32);
    intensity: (N,) float32; slice_index: (N,) int64 scanner slice (line) number;
    beam_index: (N,) int32 index of the point within its slice.
    """

    xyz: NDArray[np.float64]
    time: NDArray[np.float64]
    intensity: NDArray[np.float32]
    slice_index: NDArray[np.int64]
    beam_index: NDArray[np.int32]

    def __len__(self) -> int:
        return len(self.xyz)

    @classmethod
    def empty(cls) -> Cloud:
        return cls(
            np.zeros((0, 3)),
            np.zeros(0),
            np.zeros(0, np.float32),
            np.zeros(0, np.int64),
            np.zeros(0, np.int32),
        )

    @classmethod
    def from_xyz(cls, xyz: NDArray[np.float64]) -> Cloud:
        """A cloud of bare points (zero time, intensity and indices)."""
        n = len(xyz)
        return cls(
            np.asarray(xyz, np.float64).reshape(-1, 3),
            np.zeros(n),
            np.zeros(n, np.float32),
            np.zeros(n, np.int64),
            np.zeros(n, np.int32),
        )

    def select(self, mask_or_index: NDArray[np.bool_] | NDArray[np.intp]) -> Cloud:
        """The points picked by a boolean mask or an index array."""
        return Cloud(
            self.xyz[mask_or_index],
            self.time[mask_or_index],
            self.intensity[mask_or_index],
            self.slice_index[mask_or_index],
            self.beam_index[mask_or_index],
        )

    @classmethod
    def concatenate(cls, clouds: list[Cloud]) -> Cloud:
        if not clouds:
            return cls.empty()
        return cls(
            np.concatenate([c.xyz for c in clouds]),
            np.concatenate([c.time for c in clouds]),
            np.concatenate([c.intensity for c in clouds]),
            np.concatenate([c.slice_index for c in clouds]),
            np.concatenate([c.beam_index for c in clouds]),
        )
