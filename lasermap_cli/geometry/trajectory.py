"""A time-indexed 6-DoF trajectory, interpolated with Slerp (rotation) and linearly (translation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from lasermap_cli.errors import InputError
from lasermap_cli.geometry.se3 import from_rotation_translation

__all__ = ["Trajectory"]


@dataclass(frozen=True)
class Trajectory:
    """Poses ``T_map_base`` at strictly increasing times (log time, seconds, float64).

    ``rotations`` is a stacked `Rotation` of length N, ``translations`` an (N, 3) array in metres.
    """

    times: NDArray[np.float64]
    rotations: Rotation
    translations: NDArray[np.float64]

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64)
        translations = np.asarray(self.translations, dtype=np.float64).reshape(-1, 3)
        if self.rotations.single:
            object.__setattr__(
                self, "rotations", Rotation.from_quat(self.rotations.as_quat()[None, :])
            )
        if times.ndim != 1 or len(times) == 0:
            raise InputError("a trajectory needs at least one pose")
        if len(self.rotations) != len(times) or len(translations) != len(times):
            raise InputError(
                f"trajectory arrays disagree: {len(times)} times, {len(self.rotations)} rotations, "
                f"{len(translations)} translations"
            )
        if not np.all(np.isfinite(times)) or not np.all(np.isfinite(translations)):
            raise InputError("trajectory contains NaN or infinite values")
        if len(times) > 1 and np.any(np.diff(times) <= 0):
            raise InputError("trajectory times are not strictly increasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "translations", translations)

    def __len__(self) -> int:
        return len(self.times)

    @classmethod
    def from_matrices(cls, times: ArrayLike, T: NDArray[np.float64]) -> Trajectory:
        """Trajectory from (N, 4, 4) transforms."""
        T = np.asarray(T, dtype=np.float64)
        return cls(
            np.asarray(times, dtype=np.float64), Rotation.from_matrix(T[:, :3, :3]), T[:, :3, 3]
        )

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def matrices(self) -> NDArray[np.float64]:
        """(N, 4, 4) transforms ``T_map_base``."""
        return from_rotation_translation(self.rotations, self.translations)

    def interpolate(
        self, times: ArrayLike, *, extrapolate: bool = False
    ) -> tuple[Rotation, NDArray[np.float64]]:
        """Rotations and translations at ``times`` (Slerp + linear).

        Times outside the trajectory raise `InputError` unless ``extrapolate`` is set, in which
        case they are clamped to the first/last pose.
        """
        query = np.asarray(times, dtype=np.float64).reshape(-1)
        if len(self.times) == 1:
            quat = np.repeat(self.rotations.as_quat().reshape(1, 4), len(query), axis=0)
            return Rotation.from_quat(quat), np.repeat(self.translations, len(query), axis=0)
        outside = (query < self.times[0]) | (query > self.times[-1])
        if np.any(outside):
            if not extrapolate:
                bad = query[outside]
                raise InputError(
                    f"{int(outside.sum())} time(s) outside the trajectory [{self.start:.3f}, {self.end:.3f}] s "
                    f"(first: {bad[0]:.3f} s)"
                )
            query = np.clip(query, self.times[0], self.times[-1])
        rotations = Slerp(self.times, self.rotations)(query)
        translations = np.empty((len(query), 3))
        for axis in range(3):
            translations[:, axis] = np.interp(query, self.times, self.translations[:, axis])
        return rotations, translations

    def interpolate_matrices(
        self, times: ArrayLike, *, extrapolate: bool = False
    ) -> NDArray[np.float64]:
        """(M, 4, 4) transforms ``T_map_base`` at ``times``."""
        rotations, translations = self.interpolate(times, extrapolate=extrapolate)
        return from_rotation_translation(rotations, translations)

    def slice_time(self, start: float, end: float) -> Trajectory:
        """The poses with ``start <= t <= end``."""
        keep = (self.times >= start) & (self.times <= end)
        return Trajectory(
            self.times[keep], self.rotations[np.flatnonzero(keep)], self.translations[keep]
        )
