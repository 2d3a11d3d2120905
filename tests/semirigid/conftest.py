"""Simulated surveys with a gait and the helpers the refinement tests share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from lasermap_cli.evaluate import alignment_matrix, trajectory_errors
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.semirigid.poses import interpolate_points
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey

F64 = NDArray[np.float64]


@dataclass
class Problem:
    """Arrays for `refine_trajectory` from a simulated survey and figures against ground truth."""

    survey: SimulatedSurvey
    points_base: F64
    times: F64
    node: NDArray[np.int64]
    node_times: F64
    truth: F64  # (N, 4, 4) gt T_world_base at the node times
    planar: F64  # (N, 4, 4) the start: gt x, y, yaw (+ slam2d-like noise), z const, roll=pitch=0
    scene: object

    def errors(self, poses: F64) -> dict[str, Any]:
        """`lasermap evaluate`'s trajectory errors of ``poses`` against gt at the node times."""

        def trajectory(T: F64) -> Trajectory:
            return Trajectory(self.node_times, Rotation.from_matrix(T[:, :3, :3]), T[:, :3, 3])

        return trajectory_errors(trajectory(poses), trajectory(self.truth))

    def in_world(self, poses: F64) -> F64:
        """``poses`` moved from the map into the gt frame by the SE(3) Umeyama alignment, as
        `lasermap evaluate` does: the map frame is the start's (its gauge, the first slice's
        x, y and yaw, carries the planar start's error there), not the world's."""
        return np.einsum("ij,njk->nik", alignment_matrix(self.errors(poses)), poses)

    def cloud(self, poses: F64, step: int = 5) -> F64:
        """Every ``step``-th point in the gt frame (``poses`` aligned by `in_world`)."""
        aligned = self.in_world(poses)
        R, t = aligned[:, :3, :3], aligned[:, :3, 3]
        return interpolate_points(
            self.node_times, R, t, self.times[::step], self.points_base[::step]
        )

    def surface_rms(self, poses: F64, cutoff: float = 0.3, step: int = 5) -> float:
        """RMS point-to-surface distance (m) of the static structure: points within ``cutoff``
        of the gt mesh (people and outliers farther away are left out)."""
        import open3d as o3d

        xyz = self.cloud(poses, step).astype(np.float32)
        d = self.scene.compute_distance(o3d.core.Tensor(xyz)).numpy()  # type: ignore[attr-defined]
        d = d[d < cutoff]
        return float(np.sqrt(np.mean(d**2)))

    def ate(self, poses: F64) -> tuple[float, float]:
        """Translation RMSE (m) and rotation RMSE (deg) against gt after the alignment of
        `in_world` (`lasermap evaluate`'s ``umeyama`` APE)."""
        ape = self.errors(poses)["umeyama"]["ape"]
        return float(ape["translation_m"]["rmse"]), float(ape["rotation_deg"]["rmse"])


def inject_drift(
    poses: F64,
    *,
    seed: int,
    along_m: float = 0.5,
    yaw_deg: float = 2.0,
    lateral_m: float = 0.05,
    model: str = "independent",
) -> F64:
    """``poses`` (N, 4, 4) with a smooth low-frequency error growing along the walk (issue 21).

    With ``u`` the fraction of the path walked, two errors grow from 0 to at most ``along_m`` and
    ``yaw_deg`` (reached near the end: a power ``u^p`` with a seeded ``p`` in [1, 2], a seeded
    slow wiggle and sign), and a wander (a seeded random walk smoothed over a tenth of the path)
    of at most ``lateral_m`` is added. ``model`` says how they enter:

    - ``"independent"``: a shift along the survey's main axis (the principal direction of its
      positions: a corridor's axis), each pose turned about itself by the heading error, the
      wander across that axis. Heading and direction of travel then disagree by up to
      ``yaw_deg``: the rig seems to crab, and a few seconds of slices placed by it are bent;
    - ``"integrated"``: as a scan matcher drifts, the error enters the relative motion: each
      step is turned by the heading error reached there and stretched along itself (the
      stretch adds up to ``along_m``), so the path bends with the heading and stays locally
      rigid; the wander is across the direction of travel.

    The error is a smooth function of the distance walked (no jump where the walk turns). The
    same ``seed`` gives the same error."""
    if model == "integrated":
        return _integrated_drift(poses, seed, along_m, yaw_deg, lateral_m)
    if model != "independent":
        raise ValueError(f"unknown drift model {model!r}")
    _, along, yaw, lateral = _drift_profiles(poses, seed, along_m, yaw_deg, lateral_m)
    xy = poses[:, :2, 3] - poses[:, :2, 3].mean(axis=0)
    axis = np.linalg.eigh(xy.T @ xy)[1][:, -1]
    across = np.array([-axis[1], axis[0]])
    out = poses.copy()
    out[:, :2, 3] += along[:, None] * axis + lateral[:, None] * across
    out[:, :3, :3] = np.einsum(
        "nij,njk->nik", Rotation.from_euler("z", yaw[:, None]).as_matrix(), poses[:, :3, :3]
    )
    return out


def _drift_profiles(
    poses: F64, seed: int, along_m: float, yaw_deg: float, lateral_m: float
) -> tuple[F64, F64, F64, F64]:
    """The path fraction ``u`` walked at each pose, and the along, heading and lateral errors
    of `inject_drift` there (seeded)."""
    rng = np.random.default_rng(seed)
    step = np.linalg.norm(np.diff(poses[:, :2, 3], axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(step)]) / max(float(step.sum()), 1e-9)

    def growth() -> F64:
        wiggle = 0.25 * np.sin(2.0 * np.pi * rng.uniform(0.5, 1.5) * u + rng.uniform(0, 2 * np.pi))
        g = u ** rng.uniform(1.0, 2.0) * (1.0 + wiggle)
        return rng.choice([-1.0, 1.0]) * g / np.abs(g).max()

    along, yaw = along_m * growth(), np.radians(yaw_deg) * growth()
    walk = gaussian_filter1d(np.cumsum(rng.normal(size=len(u))), 0.1 * len(u), mode="nearest")
    walk -= walk[0]
    lateral = lateral_m * walk / max(float(np.abs(walk).max()), 1e-12)
    return u, along, yaw, lateral


def _integrated_drift(
    poses: F64, seed: int, along_m: float, yaw_deg: float, lateral_m: float
) -> F64:
    """`inject_drift`'s ``"integrated"`` model."""
    _, along, yaw, lateral = _drift_profiles(poses, seed, along_m, yaw_deg, lateral_m)
    steps = np.diff(poses[:, :2, 3], axis=0)
    length = np.linalg.norm(steps, axis=1)
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    turned = np.column_stack([c * steps[:, 0] - s * steps[:, 1], s * steps[:, 0] + c * steps[:, 1]])
    stretch = 1.0 + np.diff(along) / np.maximum(length, 1e-9)
    xy = poses[0, :2, 3] + np.vstack([np.zeros(2), np.cumsum(turned * stretch[:, None], axis=0)])
    # across the direction of travel (smoothed over a second of poses, so standing still and
    # the gait's sway do not swing it)
    tangent = gaussian_filter1d(np.gradient(xy, axis=0), 25, axis=0, mode="nearest")
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1), 1e-12)[:, None]
    out = poses.copy()
    out[:, :2, 3] = xy + lateral[:, None] * np.column_stack([-tangent[:, 1], tangent[:, 0]])
    out[:, :3, :3] = np.einsum(
        "nij,njk->nik", Rotation.from_euler("z", yaw[:, None]).as_matrix(), poses[:, :3, :3]
    )
    return out


def make_problem(survey: SimulatedSurvey, *, seed: int = 1) -> Problem:
    import open3d as o3d

    slices = [s for s in survey.scanner_slices if len(s)]
    T_bs = survey.gt_rig.sensor("scanner").T_base_sensor
    points = np.concatenate([s.xyz for s in slices]) @ T_bs[:3, :3].T + T_bs[:3, 3]
    times = np.concatenate([s.time for s in slices])
    node = np.concatenate([np.full(len(s), i, np.int64) for i, s in enumerate(slices)])
    node_times = np.array([0.5 * (s.time.min() + s.time.max()) for s in slices])
    truth = survey.gt_trajectory.interpolate_matrices(node_times)
    yaw = Rotation.from_matrix(truth[:, :3, :3]).as_euler("ZYX")[:, 0]
    # slam2d-like error: a smooth random walk, 1.5 cm and 0.2° at most
    rng = np.random.default_rng(seed)
    walk = gaussian_filter1d(np.cumsum(rng.normal(size=(len(node_times), 3)), axis=0), 50, axis=0)
    walk /= np.abs(walk).max(axis=0)
    planar = np.zeros_like(truth)
    planar[:, 3, 3] = 1.0
    planar[:, :3, :3] = Rotation.from_euler(
        "z", (yaw + np.radians(0.2) * walk[:, 2])[:, None]
    ).as_matrix()
    planar[:, :2, 3] = truth[:, :2, 3] + 0.015 * walk[:, :2]
    planar[:, 2, 3] = truth[:, 2, 3].mean()
    vertices, triangles = survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32))
    )
    return Problem(survey, points, times, node, node_times, truth, planar, scene)


@pytest.fixture(scope="package")
def sample_problem() -> Problem:
    """The 40 s "sample" survey (50 lines/s × 152 points, 5 mm noise, 2 people walking by)."""
    return make_problem(simulate_survey(preset_config("sample", seed=3)))
