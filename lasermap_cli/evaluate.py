"""Accuracy of a survey's outputs against ground truth: every accuracy figure lasermap states.

Four independent parts, each optional (`evaluate_survey` evaluates what exists in OUT):

* trajectory: absolute (APE/ATE) and relative (RPE) pose errors with evo
  (Grupp, *evo: Python package for the evaluation of odometry and SLAM*, 2017). Poses are
  associated by time (the sparser trajectory's stamps, the denser one interpolated with Slerp +
  linear), then aligned two ways: **SE(3) Umeyama without scale** (Umeyama, IEEE PAMI 13(4),
  1991, eqs. 34–42: least-squares rotation and translation of the positions) and **first pose**
  (the estimate's first pose put on the reference's, i.e. the map frame's definition). RPE does not
  depend on the alignment. The planar trajectory (``trajectory_2d.tum``) is compared in x, y and
  yaw only (z, roll and pitch dropped on both sides; the Umeyama fit is then 2D).
* cloud: unsigned point-to-mesh distance of a seeded subsample of the cloud to the scene's
  triangles (open3d `RaycastingScene.compute_distance`), after moving the cloud from the map into
  the world frame with the SE(3) Umeyama alignment of the trajectory that made it.
* calibration: per sensor, translation (mm) and rotation angle (deg) of ``T_gt⁻¹ · T_est``.
* occupancy: agreement (Δ %, occupied IoU) of occupancy grids with the ground-truth grid
  (`lasermap_cli.maps.compare`), the grid origin moved by the planar part of the same alignment.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import InputError, LasermapError
from lasermap_cli.geometry.se3 import invert, transform_points
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import atomic_write_text

if TYPE_CHECKING:
    from lasermap_cli.io.rig import Rig

__all__ = [
    "EVALUATION_NAME",
    "GT_NAVIGATION",
    "GT_OCCUPANCY",
    "GT_RIG",
    "GT_SCENE",
    "GT_TRAJECTORY",
    "TrajectoryAlignment",
    "alignment_matrix",
    "calibration_errors",
    "cloud_distances",
    "evaluate_survey",
    "move_grid",
    "occupancy_agreement",
    "read_cloud_sample",
    "read_scene_mesh",
    "trajectory_errors",
    "write_evaluation",
]

logger = logging.getLogger(__name__)

EVALUATION_NAME = "evaluation.json"
GT_TRAJECTORY = "gt_trajectory.tum"
GT_RIG = "gt_rig.yaml"
GT_SCENE = "gt_scene.ply"
GT_OCCUPANCY = "gt_occupancy.yaml"  # the profiler's plane
GT_NAVIGATION = "gt_navigation.yaml"  # the robot's height band

# estimate in OUT -> (part, how it is compared)
TRAJECTORIES: dict[str, bool] = {"trajectory.tum": False, "trajectory_2d.tum": True}  # planar?
CLOUDS: dict[str, str] = {"cloud.laz": "trajectory.tum", "cloud_unwound.laz": "trajectory_2d.tum"}
GRIDS: dict[str, str] = {"occupancy.yaml": "trajectory.tum", "map_2d.yaml": "trajectory_2d.tum"}
# estimate grid -> its reference: the navigation map shows the robot's band, the profiler map
# its own plane (a folder from before gt_navigation falls back to gt_occupancy)
GRID_REFERENCES: dict[str, str] = {"occupancy.yaml": GT_NAVIGATION, "map_2d.yaml": GT_OCCUPANCY}

F64 = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# trajectories


@dataclass(frozen=True)
class TrajectoryAlignment:
    """``T_ref_est``: the transform that moves the estimate's frame onto the reference's."""

    method: str  # "umeyama_se3" | "umeyama_se2" | "first_pose" | "none"
    T_ref_est: F64

    def to_dict(self) -> dict[str, Any]:
        rotvec = Rotation.from_matrix(self.T_ref_est[:3, :3]).as_rotvec()
        return {
            "method": self.method,
            "translation_m": [round(float(v), 6) for v in self.T_ref_est[:3, 3]],
            "rotation_deg": round(math.degrees(float(np.linalg.norm(rotvec))), 6),
            "T_ref_est": [[round(float(v), 9) for v in row] for row in self.T_ref_est],
        }


def _stats(values: NDArray[np.float64]) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    return {
        "rmse": float(np.sqrt(np.mean(v**2))),
        "mean": float(np.mean(v)),
        "median": float(np.median(v)),
        "std": float(np.std(v)),
        "max": float(np.max(v)),
    }


def _planar(trajectory: Trajectory) -> Trajectory:
    """x, y and yaw only: z = 0 and the rotation reduced to its heading about z."""
    R = trajectory.rotations.as_matrix()
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    xyz = trajectory.translations.copy()
    xyz[:, 2] = 0.0
    return Trajectory(trajectory.times, Rotation.from_euler("z", yaw[:, None]), xyz)


def _to_evo(trajectory: Trajectory, name: str) -> Any:
    from evo.core.trajectory import PoseTrajectory3D

    quat_xyzw = trajectory.rotations.as_quat()
    return PoseTrajectory3D(
        positions_xyz=trajectory.translations.copy(),
        orientations_quat_wxyz=np.roll(quat_xyzw, 1, axis=1),
        timestamps=trajectory.times.copy(),
        name=name,
    )


def _se3(R: F64, t: F64) -> F64:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _ape(ref: Any, est: Any) -> dict[str, dict[str, float]]:
    """APE translation (evo) and rotation angle; the angle of ``R_estᵀ R_ref`` is computed
    vectorised, the same figure as evo's ``PoseRelation.rotation_angle_deg`` (which takes
    ~0.5 ms per pose)."""
    from evo.core.metrics import APE, PoseRelation

    metric = APE(PoseRelation.translation_part)
    metric.process_data((ref, est))
    R_ref = np.asarray(ref.poses_se3)[:, :3, :3]
    R_est = np.asarray(est.poses_se3)[:, :3, :3]
    relative = np.einsum("nji,njk->nik", R_est, R_ref)  # R_estᵀ · R_ref
    angles = np.degrees(Rotation.from_matrix(relative).magnitude())
    return {"translation_m": _stats(metric.error), "rotation_deg": _stats(angles)}


def _rpe(ref: Any, est: Any, delta_m: float) -> dict[str, Any]:
    """RPE over pairs ``delta_m`` of reference path apart (consecutive poses if the path is shorter)."""
    from evo.core.filters import FilterException
    from evo.core.metrics import RPE, PoseRelation, Unit

    out: dict[str, Any] = {}
    for key, relation in (
        ("translation_m", PoseRelation.translation_part),
        ("rotation_deg", PoseRelation.rotation_angle_deg),
    ):
        try:
            metric = RPE(
                relation,
                delta=delta_m,
                delta_unit=Unit.meters,
                rel_delta_tol=0.1,
                pairs_from_reference=True,
            )
            metric.process_data((ref, est))
            out["delta"] = f"{delta_m:g} m"
        except FilterException:
            metric = RPE(relation, delta=1, delta_unit=Unit.frames)
            metric.process_data((ref, est))
            out["delta"] = "1 pose"
        out[key] = _stats(metric.error)
        out["pairs"] = len(metric.error)
    return out


def trajectory_errors(
    estimate: Trajectory,
    reference: Trajectory,
    *,
    planar: bool = False,
    max_time_diff: float = 0.01,
    rpe_delta_m: float = 1.0,
) -> dict[str, Any]:
    """APE after SE(3) Umeyama and after first-pose alignment, RPE, drift, for two trajectories.

    Poses are associated by time (within ``max_time_diff`` s; the denser trajectory interpolated
    at the sparser one's stamps). ``planar`` compares x, y and yaw only (2D Umeyama); its
    alignments still carry the mean (Umeyama) or first-pose height offset in z so that they move
    a cloud made with the planar trajectory into the reference frame. Errors are metres and
    degrees; the ``alignment`` entries give ``T_ref_est`` (map → world).
    Raises `InputError` when fewer than 3 poses overlap in time.
    """
    from evo.core import geometry, sync
    from evo.core.sync_method import SyncMethod

    heights = (estimate, reference)
    if planar:
        estimate, reference = _planar(estimate), _planar(reference)
    est_all = _to_evo(estimate, "estimate")
    ref_all = _to_evo(reference, "reference")
    try:
        ref, est = sync.associate_trajectories(
            ref_all, est_all, sync_method=SyncMethod.interpolation, max_diff=max_time_diff
        )
    except sync.SyncException as err:
        raise InputError(
            f"no poses of the estimate [{estimate.start:.3f}, {estimate.end:.3f}] s match the "
            f"reference [{reference.start:.3f}, {reference.end:.3f}] s within {max_time_diff} s"
        ) from err
    n = int(est.num_poses)
    if n < 3:
        raise InputError(f"only {n} poses of the estimate overlap the reference in time")

    result: dict[str, Any] = {
        "compared": "x, y, yaw" if planar else "6 DoF",
        "poses": len(estimate),
        "matched": n,
        "matched_fraction": round(n / min(len(estimate), len(reference)), 4),
        "time_span_s": round(float(est.timestamps[-1] - est.timestamps[0]), 3),
        "path_length_m": round(float(ref.path_length), 3),
    }

    dz_mean = dz_first = 0.0
    if planar:  # the planar comparison ignores z; the alignment (used for clouds) still needs it
        ts = np.asarray(est.timestamps)
        z_est = np.interp(ts, heights[0].times, heights[0].translations[:, 2])
        z_ref = np.interp(ts, heights[1].times, heights[1].translations[:, 2])
        dz_mean = float(np.mean(z_ref - z_est))
        dz_first = float(z_ref[0] - z_est[0])

    # SE(3) (or, planar, SE(2)) Umeyama without scale.
    umeyama = _copy(est)
    if planar:
        r2, t2, _ = geometry.umeyama_alignment(
            est.positions_xyz[:, :2].T, ref.positions_xyz[:, :2].T, False
        )
        R = np.eye(3)
        R[:2, :2] = r2
        T_umeyama = _se3(R, np.array([t2[0], t2[1], 0.0]))
        umeyama.transform(T_umeyama)
        method = "umeyama_se2"
    else:
        r3, t3, _ = umeyama.align(ref, correct_scale=False)
        T_umeyama = _se3(np.asarray(r3), np.asarray(t3))
        method = "umeyama_se3"
    ape_umeyama = _ape(ref, umeyama)
    T_umeyama[2, 3] += dz_mean
    result["umeyama"] = {
        "alignment": TrajectoryAlignment(method, T_umeyama).to_dict(),
        "ape": ape_umeyama,
    }

    first = _copy(est)
    T_first = np.array(first.align_origin(ref), dtype=np.float64)
    ape_first = _ape(ref, first)
    T_first[2, 3] += dz_first
    end_error = float(np.linalg.norm(first.positions_xyz[-1] - ref.positions_xyz[-1]))
    result["first_pose"] = {
        "alignment": TrajectoryAlignment("first_pose", T_first).to_dict(),
        "ape": ape_first,
        "end_error_m": end_error,
        "end_error_percent_of_path": (
            100.0 * end_error / float(ref.path_length) if ref.path_length > 0 else None
        ),
    }
    result["rpe"] = _rpe(ref, est, rpe_delta_m)
    return result


def _copy(traj: Any) -> Any:
    import copy

    return copy.deepcopy(traj)


def alignment_matrix(errors: dict[str, Any], method: str = "umeyama") -> F64:
    """``T_ref_est`` (4×4) recorded by `trajectory_errors` for ``method`` (umeyama | first_pose)."""
    return np.asarray(errors[method]["alignment"]["T_ref_est"], dtype=np.float64)


# --------------------------------------------------------------------------------------------
# clouds


def read_cloud_sample(
    path: str | os.PathLike[str],
    *,
    max_points: int = 500_000,
    seed: int = 0,
    chunk_points: int = 2_000_000,
) -> tuple[F64, int]:
    """At most ``max_points`` xyz of a cloud file, drawn uniformly without replacement (seeded).

    LAS/LAZ are streamed in chunks (memory bounded by the sample); other formats are read whole
    through `lasermap_cli.io.clouds.read_cloud`. Returns the sample and the file's point count.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"cloud file not found: {path}")
    rng = np.random.default_rng(seed)
    if path.suffix.lower() not in {".las", ".laz"}:
        from lasermap_cli.io.clouds import read_cloud

        xyz = read_cloud(path).xyz
        total = len(xyz)
        if total > max_points:
            xyz = xyz[np.sort(rng.choice(total, max_points, replace=False))]
        return np.asarray(xyz, np.float64), total

    import laspy

    try:
        with laspy.open(path) as reader:
            total = int(reader.header.point_count)
            keep = (
                np.sort(rng.choice(total, max_points, replace=False))
                if total > max_points
                else np.arange(total)
            )
            parts: list[F64] = []
            start = 0
            for chunk in reader.chunk_iterator(chunk_points):
                m = len(chunk)
                lo, hi = np.searchsorted(keep, [start, start + m])
                local = keep[lo:hi] - start
                if len(local):
                    parts.append(
                        np.column_stack(
                            [
                                np.asarray(chunk.x)[local],
                                np.asarray(chunk.y)[local],
                                np.asarray(chunk.z)[local],
                            ]
                        )
                    )
                start += m
    except (OSError, ValueError, laspy.errors.LaspyException) as err:
        raise InputError(
            f"{path}: not a readable LAS/LAZ cloud ({err.__class__.__name__}: {err})"
        ) from err
    xyz = np.concatenate(parts) if parts else np.zeros((0, 3))
    return xyz.astype(np.float64, copy=False), total


def cloud_distances(
    points: F64,
    vertices: F64,
    triangles: NDArray[np.integer[Any]],
    *,
    thresholds_m: Sequence[float] = (0.02, 0.05, 0.10),
    inlier_m: float = 0.10,
) -> dict[str, Any]:
    """Statistics of the unsigned distance of ``points`` to a triangle mesh, in metres.

    Mean, RMS, median, 95th percentile, max, the fraction of points within each threshold
    (``within_0.02m`` …) and the RMS of the points within ``inlier_m`` (``inlier_rms_m``: the
    accuracy of the surfaces, without moving objects such as people that the scene lacks). Coordinates are centred on the mesh in float64 before the float32
    raycasting scene, so large (georeferenced) coordinates keep sub-millimetre resolution.
    """
    import open3d

    o3d: Any = open3d  # untyped stubs: Tensor overloads reject numpy arrays
    points = np.asarray(points, np.float64).reshape(-1, 3)
    vertices = np.asarray(vertices, np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles).reshape(-1, 3)
    if len(points) == 0:
        raise InputError("the cloud has no points")
    if len(triangles) == 0:
        raise InputError("the scene mesh has no triangles")
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor((vertices - centre).astype(np.float32)),
        o3d.core.Tensor(triangles.astype(np.uint32)),
    )
    query = o3d.core.Tensor((points - centre).astype(np.float32))
    d = scene.compute_distance(query).numpy().astype(np.float64)
    out: dict[str, Any] = {
        "points": len(d),
        "mean_m": float(np.mean(d)),
        "rms_m": float(np.sqrt(np.mean(d**2))),
        "median_m": float(np.median(d)),
        "p95_m": float(np.percentile(d, 95)),
        "max_m": float(np.max(d)),
    }
    for threshold in thresholds_m:
        out[f"within_{threshold:g}m"] = float(np.mean(d <= threshold))
    inliers = d[d <= inlier_m]
    out["inlier_threshold_m"] = inlier_m
    out["inlier_rms_m"] = float(np.sqrt(np.mean(inliers**2))) if len(inliers) else None
    return out


def read_scene_mesh(path: str | os.PathLike[str]) -> tuple[F64, NDArray[np.int64]]:
    """Vertices (V, 3) and triangles (T, 3) of a mesh file (PLY, OBJ…) via open3d."""
    import open3d

    o3d: Any = open3d
    path = Path(path)
    if not path.is_file():
        raise InputError(f"scene mesh not found: {path}")
    mesh = o3d.io.read_triangle_mesh(str(path))
    vertices = np.asarray(mesh.vertices, np.float64)
    triangles = np.asarray(mesh.triangles, np.int64)
    if len(triangles) == 0:
        raise InputError(f"{path}: no triangles (not a readable mesh)")
    return vertices, triangles


# --------------------------------------------------------------------------------------------
# calibration


def calibration_errors(estimate: Rig, reference: Rig) -> dict[str, Any]:
    """Per sensor role in both rigs: translation error (mm), rotation angle (deg), time offset (ms).

    The error transform is ``T_ref⁻¹ · T_est`` (estimate expressed in the true sensor frame); its
    rotation angle is the geodesic distance on SO(3). Roles in only one rig are listed.
    """
    sensors: dict[str, Any] = {}
    for role in sorted(set(estimate.sensors) & set(reference.sensors)):
        T_est = estimate.sensors[role].T_base_sensor
        T_ref = reference.sensors[role].T_base_sensor
        E = invert(T_ref) @ T_est
        dt = np.asarray(T_est[:3, 3] - T_ref[:3, 3])
        angle = float(np.degrees(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec())))
        drpy = np.asarray(estimate.sensors[role].rotation_rpy_deg) - np.asarray(
            reference.sensors[role].rotation_rpy_deg
        )
        drpy = (drpy + 180.0) % 360.0 - 180.0
        sensors[role] = {
            "translation_mm": float(1000.0 * np.linalg.norm(dt)),
            "translation_xyz_mm": [round(float(v) * 1000.0, 3) for v in dt],
            "rotation_deg": angle,
            "rotation_rpy_deg": [round(float(v), 4) for v in drpy],
            "time_offset_ms": 1000.0
            * (estimate.sensors[role].time_offset - reference.sensors[role].time_offset),
        }
    return {
        "sensors": sensors,
        "only_in_estimate": sorted(set(estimate.sensors) - set(reference.sensors)),
        "only_in_reference": sorted(set(reference.sensors) - set(estimate.sensors)),
    }


# --------------------------------------------------------------------------------------------
# occupancy


def move_grid(grid: Any, T_world_map: F64) -> Any:
    """The grid with its origin moved by the planar part (x, y, yaw) of ``T_world_map``."""
    from dataclasses import replace

    yaw = math.atan2(float(T_world_map[1, 0]), float(T_world_map[0, 0]))
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy, oyaw = (float(v) for v in grid.origin)
    x = c * ox - s * oy + float(T_world_map[0, 3])
    y = s * ox + c * oy + float(T_world_map[1, 3])
    return replace(grid, origin=(x, y, oyaw + yaw))


def occupancy_agreement(estimate: Any, reference: Any) -> dict[str, Any]:
    """Agreement of an occupancy grid with the reference grid (IoU of occupied cells and more).

    Both are `lasermap_cli.io.grids.OccupancyGrid` in one frame; delegates to
    `lasermap_cli.maps.compare.compare_grids` (the figures of `lasermap compare-maps`):
    ``delta_percent``, ``iou_occupied``, ``iou_occupied_tolerant`` …
    """
    from lasermap_cli.maps.compare import compare_grids

    result: dict[str, Any] = compare_grids(estimate, reference).to_dict()
    return result


# --------------------------------------------------------------------------------------------
# a whole survey


def _grid_reference(gt: Path, name: str) -> str:
    """The ground-truth grid ``name`` is scored against (`GRID_REFERENCES`)."""
    reference = GRID_REFERENCES[name]
    return reference if (gt / reference).exists() else GT_OCCUPANCY


def _part(
    missing: list[str], files: Sequence[Path], compute: Callable[[], dict[str, Any]]
) -> dict[str, Any]:
    """Run one comparison if all ``files`` exist; record missing files or a one-line error."""
    absent = [str(f) for f in files if not f.exists()]
    if absent:
        missing.extend(a for a in absent if a not in missing)
        return {"status": "missing", "missing": absent}
    try:
        return {"status": "ok", **compute()}
    except LasermapError as err:
        logger.warning("%s", err)
        return {"status": "error", "error": str(err)}


def evaluate_survey(
    out_dir: str | os.PathLike[str],
    ground_truth: str | os.PathLike[str],
    *,
    max_points: int = 500_000,
    seed: int = 0,
    max_time_diff: float = 0.01,
    rpe_delta_m: float = 1.0,
) -> dict[str, Any]:
    """Compare everything ``out_dir`` holds with the ground truth in ``ground_truth`` (a folder).

    Returns ``{"trajectories": {...}, "clouds": {...}, "calibration": {...}, "occupancy": {...},
    "missing": [...]}``; each entry has ``status`` ok | missing | error. Nothing is written
    (see `write_evaluation`). Raises `InputError` when either folder does not exist.
    """
    from lasermap_cli.io.trajectories import read_tum

    out = Path(out_dir)
    gt = Path(ground_truth)
    for folder, what in ((out, "output folder"), (gt, "ground-truth folder")):
        if not folder.is_dir():
            raise InputError(f"{what} not found: {folder}")
    missing: list[str] = []
    gt_traj_path = gt / GT_TRAJECTORY
    cache: dict[str, Any] = {}

    def reference() -> Trajectory:
        if "ref" not in cache:
            cache["ref"] = read_tum(gt_traj_path)
        ref: Trajectory = cache["ref"]
        return ref

    def trajectory_part(name: str, planar: bool) -> dict[str, Any]:
        return trajectory_errors(
            read_tum(out / name),
            reference(),
            planar=planar,
            max_time_diff=max_time_diff,
            rpe_delta_m=rpe_delta_m,
        )

    trajectories: dict[str, Any] = {}
    for name, planar in TRAJECTORIES.items():
        trajectories[name] = _part(
            missing,
            [out / name, gt_traj_path],
            partial(trajectory_part, name, planar),
        )

    def mesh() -> tuple[F64, NDArray[np.int64]]:
        if "mesh" not in cache:
            cache["mesh"] = read_scene_mesh(gt / GT_SCENE)
        m: tuple[F64, NDArray[np.int64]] = cache["mesh"]
        return m

    def cloud_part(name: str, trajectory_name: str) -> dict[str, Any]:
        xyz, total = read_cloud_sample(out / name, max_points=max_points, seed=seed)
        traj = trajectories.get(trajectory_name, {})
        if traj.get("status") == "ok":
            T_world_map = alignment_matrix(traj, "umeyama")
            frame = f"map → world by the {traj['umeyama']['alignment']['method']} alignment of {trajectory_name}"
            xyz = transform_points(T_world_map, xyz)
        else:
            frame = f"as stored (no {trajectory_name} alignment available)"
        vertices, triangles = mesh()
        return {"frame": frame, "total_points": total, **cloud_distances(xyz, vertices, triangles)}

    clouds = {
        name: _part(
            missing,
            [out / name, gt / GT_SCENE],
            partial(cloud_part, name, traj),
        )
        for name, traj in CLOUDS.items()
    }

    calibration = _part(
        missing,
        [out / "rig.yaml", gt / GT_RIG],
        partial(_calibration_part, out / "rig.yaml", gt / GT_RIG),
    )

    def grid_part(name: str) -> dict[str, Any]:
        from lasermap_cli.io.grids import read_map_server

        grid = read_map_server(out / name)
        trajectory_name = GRIDS[name]
        traj = trajectories.get(trajectory_name, {})
        if traj.get("status") == "ok":
            grid = move_grid(grid, alignment_matrix(traj, "umeyama"))
            frame = f"map → world by the {traj['umeyama']['alignment']['method']} alignment of {trajectory_name}"
        else:
            frame = f"as stored (no {trajectory_name} alignment available)"
        reference = _grid_reference(gt, name)
        reference_grid = read_map_server(gt / reference)
        return {
            "frame": frame,
            "reference": reference,
            **occupancy_agreement(grid, reference_grid),
        }

    occupancy = {
        name: _part(missing, [out / name, gt / _grid_reference(gt, name)], partial(grid_part, name))
        for name in GRIDS
    }

    return {
        "out_dir": str(out),
        "ground_truth": str(gt),
        "alignment": (
            "trajectories: SE(3) Umeyama without scale (planar: SE(2) on x, y) and first-pose; "
            "clouds and grids: moved into the world frame with their trajectory's Umeyama alignment"
        ),
        "trajectories": trajectories,
        "clouds": clouds,
        "calibration": calibration,
        "occupancy": occupancy,
        "missing": missing,
    }


def _calibration_part(estimate: Path, reference: Path) -> dict[str, Any]:
    from lasermap_cli.io.rig import read_rig

    return calibration_errors(read_rig(estimate), read_rig(reference))


def _finite(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_evaluation(out_dir: str | os.PathLike[str], evaluation: dict[str, Any]) -> Path:
    """Write ``evaluation`` as ``out_dir/evaluation.json`` atomically (NaN/inf become null)."""
    text = json.dumps(_finite(evaluation), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(Path(out_dir) / EVALUATION_NAME, text)
