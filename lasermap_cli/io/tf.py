"""`TransformBuffer`: the tf tree of a log (``/tf_static`` and ``/tf``), looked up by frames.

Each (parent, child) edge is either static (one transform) or dynamic (samples over time,
interpolated with Slerp for rotation and linearly for translation, as `Trajectory`). Lookups
walk the tree through the frames' common ancestor, so chains of several edges work.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import LogError
from lasermap_cli.geometry.se3 import from_rotation_translation, invert
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.records import TransformSample

__all__ = ["TransformBuffer"]

logger = logging.getLogger(__name__)
F64 = NDArray[np.float64]


@dataclass
class _Dynamic:
    stamps: list[float]
    translations: list[F64]
    quats: list[F64]
    trajectory: Trajectory | None = None

    def freeze(self) -> Trajectory:
        if self.trajectory is None:
            t = np.asarray(self.stamps, dtype=np.float64)
            order = np.argsort(t, kind="stable")
            t = t[order]
            keep = np.ones(len(t), dtype=bool)
            keep[1:] = np.diff(t) > 0  # duplicated stamps: the first sample wins
            idx = order[keep]
            self.trajectory = Trajectory(
                t[keep],
                Rotation.from_quat(np.asarray(self.quats)[idx]),
                np.asarray(self.translations)[idx],
            )
        return self.trajectory


def _check_sample(sample: TransformSample) -> None:
    """`LogError` unless the transform is a finite translation and a rotation (a quaternion of
    finite, non-zero norm)."""
    q = np.asarray(sample.rotation_xyzw, dtype=np.float64)
    t = np.asarray(sample.translation, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        norm = float(np.linalg.norm(q))
    if not (np.isfinite(t).all() and np.isfinite(q).all() and math.isfinite(norm) and norm > 1e-9):
        raise LogError(
            f"tf: the transform {sample.parent!r} → {sample.child!r} at {sample.stamp:.3f} s is "
            f"not a rigid motion (translation {t.tolist()}, quaternion xyzw {q.tolist()})"
        )


class TransformBuffer:
    """Static and dynamic transforms ``T_parent_child`` of a tf tree."""

    def __init__(self, samples: Iterable[TransformSample] = ()) -> None:
        self._static: dict[tuple[str, str], F64] = {}
        self._static_samples: dict[tuple[str, str], TransformSample] = {}
        self._dynamic: dict[tuple[str, str], _Dynamic] = {}
        self._parent: dict[str, str] = {}
        self.add_many(samples)

    # ------------------------------------------------------------------ filling
    def add(self, sample: TransformSample) -> None:
        """Add one transform; a child re-parented to a different frame is ignored with a warning."""
        parent, child = sample.parent, sample.child
        _check_sample(sample)
        known = self._parent.get(child)
        if known is not None and known != parent:
            logger.warning(
                "tf: frame %r already has parent %r; ignoring transform from %r",
                child,
                known,
                parent,
            )
            return
        self._parent[child] = parent
        key = (parent, child)
        if sample.static:
            self._static[key] = from_rotation_translation(
                Rotation.from_quat(sample.rotation_xyzw), sample.translation
            )
            self._static_samples[key] = sample
            return
        dyn = self._dynamic.setdefault(key, _Dynamic([], [], []))
        dyn.stamps.append(sample.stamp)
        dyn.translations.append(np.asarray(sample.translation, dtype=np.float64))
        dyn.quats.append(np.asarray(sample.rotation_xyzw, dtype=np.float64))
        dyn.trajectory = None

    def add_many(self, samples: Iterable[TransformSample]) -> None:
        for s in samples:
            self.add(s)

    # ------------------------------------------------------------------ queries
    @property
    def frames(self) -> set[str]:
        """Every frame named by a transform."""
        return set(self._parent) | set(self._parent.values())

    def static_transforms(self) -> list[TransformSample]:
        """The static transforms, sorted by (parent, child)."""
        return [self._static_samples[k] for k in sorted(self._static_samples)]

    def dynamic_edges(self) -> dict[tuple[str, str], tuple[int, float, float]]:
        """(parent, child) → (sample count, first stamp, last stamp) of the dynamic edges."""
        out = {}
        for key, dyn in sorted(self._dynamic.items()):
            traj = dyn.freeze()
            out[key] = (len(dyn.stamps), traj.start, traj.end)
        return out

    def parent(self, frame: str) -> str | None:
        """The frame's parent in the tree (None for a root or an unknown frame)."""
        return self._parent.get(frame)

    def children(self, frame: str) -> list[str]:
        """The frames whose parent is ``frame``, sorted."""
        return sorted(c for c, p in self._parent.items() if p == frame)

    def root(self, frame: str) -> str:
        """The root of the tree that holds ``frame`` (the frame itself when unknown)."""
        return self._ancestors(frame)[-1]

    def edges_down(self, ancestor: str, descendant: str) -> list[tuple[str, str]]:
        """(parent, child) edges from ``ancestor`` down to ``descendant``, in that order;
        `LogError` when ``ancestor`` is not an ancestor of ``descendant``."""
        chain = self._ancestors(descendant)
        if ancestor not in chain:
            raise LogError(f"tf: {ancestor!r} is not an ancestor of {descendant!r}")
        chain = chain[: chain.index(ancestor) + 1]
        return [(chain[i + 1], chain[i]) for i in reversed(range(len(chain) - 1))]

    def is_dynamic_edge(self, parent: str, child: str) -> bool:
        """True when (parent, child) is an edge with samples on /tf."""
        return (parent, child) in self._dynamic

    def is_static(self, target: str, source: str) -> bool:
        """True when every edge between ``target`` and ``source`` is static."""
        up, down = self._path(target, source)
        return all(e in self._static for e in up + down)

    def is_static_frame(self, frame: str, relative_to: str | None = None) -> bool:
        """True when ``frame`` is in the tree and every edge from it up to ``relative_to`` is
        static (False when ``relative_to`` is not above it: a broken chain is not static), or,
        without ``relative_to``, every edge up to the root."""
        if frame not in self.frames:
            return False
        chain = self._ancestors(frame)
        if relative_to is not None:
            if relative_to not in chain:
                return False
            chain = chain[: chain.index(relative_to) + 1]
        return all((chain[i + 1], chain[i]) in self._static for i in range(len(chain) - 1))

    def can_transform(self, target: str, source: str) -> bool:
        try:
            self._path(target, source)
        except LogError:
            return False
        return True

    def lookup(self, target: str, source: str, time: float | None = None) -> F64:
        """4×4 ``T_target_source`` (maps points in ``source`` to ``target``) at ``time`` (s).

        ``time`` may be None only when the chain is static. Raises `LogError` for unknown
        frames, unconnected trees and times outside a dynamic edge's samples.
        """
        if time is None:
            return self._chain(target, source, None)[0]
        return self._chain(target, source, np.array([time], dtype=np.float64))[0]

    def lookup_many(self, target: str, source: str, times: ArrayLike) -> F64:
        """(M, 4, 4) ``T_target_source`` at each of ``times`` (vectorised interpolation)."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        T = self._chain(target, source, t)
        return T if len(T) == len(t) else np.repeat(T, len(t), axis=0)

    # ------------------------------------------------------------------ internals
    def _ancestors(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._parent:
            nxt = self._parent[chain[-1]]
            if nxt in chain:
                raise LogError(f"tf: frames form a cycle through {nxt!r}")
            chain.append(nxt)
        return chain

    def _path(
        self, target: str, source: str
    ) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
        """Edges (parent, child) from target up to the common ancestor and from there down to source."""
        frames = self.frames
        for f in (target, source):
            if f not in frames:
                known = ", ".join(sorted(frames)) or "none"
                raise LogError(f"tf: unknown frame {f!r} (known frames: {known})")
        up_t = self._ancestors(target)
        up_s = self._ancestors(source)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            raise LogError(
                f"tf: frames {target!r} and {source!r} are not connected "
                f"(roots {up_t[-1]!r} and {up_s[-1]!r})"
            )
        t_edges = [(up_t[i + 1], up_t[i]) for i in range(up_t.index(common))]
        s_edges = [(up_s[i + 1], up_s[i]) for i in range(up_s.index(common))]
        return t_edges, s_edges

    def _edge(self, key: tuple[str, str], times: F64 | None) -> F64:
        """(1 or M, 4, 4) ``T_parent_child`` of one edge."""
        static = self._static.get(key)
        if static is not None:
            return static[None]
        traj = self._dynamic[key].freeze()
        if times is None:
            raise LogError(f"tf: {key[0]!r} → {key[1]!r} is dynamic; a lookup time is needed")
        lo, hi = traj.start, traj.end
        outside = (times < lo - 1e-9) | (times > hi + 1e-9)
        if np.any(outside):
            bad = float(times[outside][0])
            raise LogError(
                f"tf: no transform {key[0]!r} → {key[1]!r} at {bad:.6f} s "
                f"(samples span [{lo:.6f}, {hi:.6f}] s)"
            )
        return traj.interpolate_matrices(np.clip(times, lo, hi))

    def _chain(self, target: str, source: str, times: F64 | None) -> F64:
        t_edges, s_edges = self._path(target, source)
        # T_common_target = product over the target's chain from common down to target.
        T_common_target: F64 = np.eye(4)[None]
        for key in reversed(t_edges):
            T_common_target = T_common_target @ self._edge(key, times)
        T_common_source: F64 = np.eye(4)[None]
        for key in reversed(s_edges):
            T_common_source = T_common_source @ self._edge(key, times)
        return np.asarray(invert(T_common_target) @ T_common_source, dtype=np.float64)
