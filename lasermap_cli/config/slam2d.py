"""Parameters of the 2D SDF-SLAM stage (``lasermap slam2d``); defaults in configs/slam2d.yaml."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from lasermap_cli.config.base import StageConfig

__all__ = ["Slam2dConfig"]


class Slam2dConfig(StageConfig):
    """TSD-grid tracking, RANSAC + ICP registration, submaps, loop closure and the output map."""

    @field_validator("ransac", "correlative", mode="before")
    @classmethod
    def _yaml_off(cls, value: object) -> object:
        # YAML 1.1 reads a bare `off` as false (and `on` as true): take it as the word meant
        if value is False:
            return "off"
        return value

    # TSD grid (the map the scans are tracked against)
    cell_size: float = Field(0.05, gt=0, description="TSD cell size, m")
    truncation: float = Field(0.1, gt=0, description="truncation radius of the signed distance, m")
    max_weight: float = Field(50.0, ge=1, description="weight cap of a cell (lower adapts faster)")
    model_range: float = Field(
        30.0, gt=0, description="returns and model rays beyond this are ignored, m"
    )
    # dynamic objects: small foreground blobs (people) the map does not confirm stay out of ICP
    dynamic_rejection: bool = Field(
        True, description="keep unconfirmed small foreground blobs (people) out of the matching"
    )
    blob_max_width: float = Field(0.7, gt=0, description="widest blob (end points apart), m")
    blob_min_jump: float = Field(
        0.25, gt=0, description="the background beside a blob is at least this much farther, m"
    )
    blob_min_beams: int = Field(3, ge=1, description="fewest returns of a blob")
    static_min_weight: float = Field(
        8.0, ge=0, description="a blob on cells of at least this weight is static (a pillar)"
    )
    deskew: bool = Field(True, description="undo the motion during a scan (constant velocity)")
    map_normals: bool = Field(
        True, description="model normals from the TSD gradient (else from the model scan)"
    )
    max_incidence_deg: float = Field(
        80.0, gt=0, le=90, description="model points seen more obliquely are not matched, deg"
    )
    # RANSAC pre-registration
    ransac: Literal["always", "fallback", "off"] = Field(
        "fallback", description="always; only when ICP from the prediction fails; never"
    )
    ransac_iterations: int = Field(50, ge=1, description="model point pairs drawn per scan")
    ransac_subsample: int = Field(4, ge=1, description="use every n-th model and scene point")
    ransac_max_translation: float = Field(
        0.3, gt=0, description="admissible correction of the prediction, m"
    )
    ransac_max_rotation_deg: float = Field(15.0, gt=0, description="admissible correction, deg")
    ransac_pair_tolerance: float = Field(0.05, gt=0, description="pair distance agreement, m")
    inlier_distance: float = Field(
        0.1, gt=0, description="a scene point with a model point this near is an inlier, m"
    )
    # correlative scan-to-map search (branch and bound over the target submap's likelihood)
    correlative: Literal["always", "fallback", "off"] = Field(
        "fallback",
        description="search before every ICP; only when ICP from the prediction fails; never",
    )
    search_speed: float = Field(
        2.0,
        gt=0,
        description="the widest window: as far as this speed goes since the last match, m/s",
    )
    search_turn_rate_deg: float = Field(
        120.0, gt=0, description="… and as far as this turn rate turns, deg/s"
    )
    search_min_xy: float = Field(0.1, gt=0, description="least first half-window, m")
    search_min_yaw_deg: float = Field(3.0, gt=0, description="least first half-window, deg")
    search_max_xy: float = Field(2.0, gt=0, description="widest half-window, m")
    search_max_yaw_deg: float = Field(45.0, gt=0, le=180, description="widest half-window, deg")
    search_points: int = Field(200, ge=10, description="scan points the search scores")
    search_doubt_inliers: bool = Field(
        False,
        description="after a doubted match, a search's pose replaces it only when it explains "
        "at least as many scan points (inlier ratio × overlap), not only a higher ratio",
    )
    # ICP refinement (point-to-line)
    icp_iterations: int = Field(20, ge=1, description="maximum ICP iterations")
    icp_max_distance: float = Field(0.3, gt=0, description="first correspondence gate, m")
    icp_min_distance: float = Field(0.05, gt=0, description="final correspondence gate, m")
    icp_huber: float = Field(0.02, gt=0, description="Huber threshold of the residuals, m")
    icp_weak_axis_search: float = Field(
        0.3,
        ge=0,
        description="a weakly observed translation is checked by a vote of the returns that "
        "see it, over ± this, m (0: off)",
    )
    motion_sigma_xy: float = Field(
        0.01, gt=0, description="σ of the constant-velocity prediction per scan, m"
    )
    motion_sigma_yaw_deg: float = Field(0.5, gt=0, description="its yaw σ, deg")
    range_sigma: float = Field(0.01, gt=0, description="σ of a point-to-line residual, m")
    # match check
    min_points: int = Field(20, ge=3, description="fewest overlapping points for a match")
    min_inlier_ratio: float = Field(
        0.6, ge=0, le=1, description="fewest inliers among overlapping points"
    )
    max_rms: float = Field(0.05, gt=0, description="largest point-to-line RMS of a match, m")
    max_prediction_gap: float = Field(
        1.0, gt=0, description="after a gap this long, predict no motion, s"
    )
    velocity_window: int = Field(
        1, ge=1, description="velocity from the motion over this many scans"
    )
    max_acceleration: float = Field(
        3.0, ge=0, description="largest change of the sensor's velocity, m/s² (0: unbounded)"
    )
    stationary_range_change: float = Field(
        0.0, ge=0, description="zero-velocity detection: 90th pct. range change below, m (0: off)"
    )
    use_odometry: bool = Field(
        True, description="predict with the log's wheel odometry (Odometry topic or /tf odom)"
    )
    odometry_topic: str | None = Field(
        None,
        description="nav_msgs/Odometry topic of the prior (null: the log's only one, else /tf "
        "odom → base_link); naming one uses it even with use_odometry false",
    )
    # submaps and loop closure
    submap_scans: int = Field(100, ge=5, description="scans per submap (each scan goes into two)")
    loop_closure: bool = Field(True, description="search, verify and close loops between submaps")
    loop_search_radius: float = Field(5.0, gt=0, description="candidate submap centres within, m")
    loop_search_growth: float = Field(
        0.05, ge=0, description="plus this fraction of the distance walked"
    )
    loop_min_separation: int = Field(3, ge=2, description="fewest submaps between a loop's ends")
    loop_min_inlier_ratio: float = Field(
        0.7, ge=0, le=1, description="inlier vote to accept a loop"
    )
    loop_min_inliers: int = Field(100, ge=3, description="fewest inlier points of a loop")
    loop_voxel: float = Field(0.05, gt=0, description="submap point cloud voxel size, m")
    odometry_sigma_xy: float = Field(
        0.02, gt=0, description="σ of a tracked submap-to-submap edge, m"
    )
    odometry_sigma_yaw_deg: float = Field(0.2, gt=0, description="its yaw σ, deg")
    loop_sigma_xy: float = Field(0.03, gt=0, description="σ of a loop edge, m")
    loop_sigma_yaw_deg: float = Field(0.3, gt=0, description="its yaw σ, deg")
    seed: int = Field(0, description="seed of the RANSAC draws")
    restart_after_s: float = Field(
        2.0,
        gt=0,
        description="after this long without a match, map anew in a fresh submap (loop "
        "closure places it), s",
    )
    # failure: the verdict of the run (`Slam2dResult.verdict`)
    max_unmatched_share: float = Field(
        0.05, ge=0, le=1, description="more scans than this share unmatched: the run failed"
    )
    lost_min_scans: int = Field(
        5, ge=1, description="an unmatched stretch this long at the log's end: track lost"
    )
    # report: weakly observed stretches
    weak_returns: float = Field(
        10.0, ge=0, description="fewer returns constrain the weakest direction: weakly observed"
    )
    weak_warning_s: float = Field(
        1.0, gt=0, description="weakly observed stretches this long are reported, s"
    )
    # output map
    map_resolution: float = Field(0.05, gt=0, description="occupancy map cell size, m")
    map_scan_stride: int = Field(2, ge=1, description="rays of every n-th scan carve free space")
    map_occupied_ratio: float = Field(
        0.4, gt=0, lt=1, description="hits/(hits+misses) above → occupied (maps.occupancy)"
    )
    allow_partial: bool = Field(
        False,
        description="keep and write a run whose verdict says it lost track (too many "
        "unmatched scans, or lost for good) instead of failing the stage",
    )
    map_no_return_free: float | None = Field(
        None,
        gt=0,
        description="a beam that returned nothing carves free space up to this range, m "
        "(capped at its range_max); null: it carves nothing (glass and black surfaces return "
        "nothing, so a no-return is not open space unless the sensor is known to say so)",
    )
