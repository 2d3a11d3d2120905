"""Plain parameters of the 2D SLAM (`run_slam2d`); the stage builds them from `Slam2dConfig`."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Slam2dParams"]


@dataclass(frozen=True)
class Slam2dParams:
    """Plain parameters of `run_slam2d` (the command builds them from `Slam2dConfig`)."""

    cell_size: float = 0.05
    truncation: float = 0.1
    max_weight: float = 50.0
    model_range: float = 30.0
    dynamic_rejection: bool = True
    blob_max_width: float = 0.7
    blob_min_jump: float = 0.25
    blob_min_beams: int = 3
    static_min_weight: float = 8.0
    deskew: bool = True
    map_normals: bool = True
    max_incidence_deg: float = 80.0
    ransac: str = "fallback"  # always | fallback | off
    ransac_iterations: int = 50
    ransac_subsample: int = 4
    ransac_max_translation: float = 0.3
    ransac_max_rotation_deg: float = 15.0
    ransac_pair_tolerance: float = 0.05
    inlier_distance: float = 0.1
    correlative: str = "fallback"  # always | fallback | off
    search_speed: float = 2.0
    search_turn_rate_deg: float = 120.0
    search_min_xy: float = 0.1
    search_min_yaw_deg: float = 3.0
    search_max_xy: float = 2.0
    search_max_yaw_deg: float = 45.0
    search_points: int = 200
    search_doubt_inliers: bool = False
    icp_iterations: int = 20
    icp_max_distance: float = 0.3
    icp_min_distance: float = 0.05
    icp_huber: float = 0.02
    icp_weak_axis_search: float = 0.3
    motion_sigma_xy: float = 0.01
    motion_sigma_yaw_deg: float = 0.5
    range_sigma: float = 0.01
    min_points: int = 20
    min_inlier_ratio: float = 0.6
    max_rms: float = 0.05
    max_prediction_gap: float = 1.0
    velocity_window: int = 1
    max_acceleration: float = 3.0
    stationary_range_change: float = 0.0
    submap_scans: int = 100
    loop_closure: bool = True
    loop_search_radius: float = 5.0
    loop_search_growth: float = 0.05
    loop_min_separation: int = 3
    loop_min_inlier_ratio: float = 0.7
    loop_min_inliers: int = 100
    loop_voxel: float = 0.05
    odometry_sigma_xy: float = 0.02
    odometry_sigma_yaw_deg: float = 0.2
    loop_sigma_xy: float = 0.03
    loop_sigma_yaw_deg: float = 0.3
    seed: int = 0
    max_unmatched_share: float = 0.05
    lost_min_scans: int = 5
    restart_after_s: float = 2.0
