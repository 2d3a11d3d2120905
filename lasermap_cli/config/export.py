"""Parameters of the export stage (``lasermap export-map``); defaults in configs/export.yaml."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from lasermap_cli.config.base import StageConfig

__all__ = ["ExportConfig"]

CloudFormat = Literal["laz", "las", "ply", "pcd", "e57"]
CloudField = Literal["intensity", "time", "slice", "beam"]


#: LAS classification of the points dynamic removal keeps with ``dynamic_action: classify``: the
#: first of the user-definable classes (64-255, LAS 1.4 R15 table 17), read as "dynamic (people)"
DYNAMIC_CLASS = 64


class ExportConfig(StageConfig):
    """Cloud file format and fields, filters, dynamic-point removal and the navigation map."""

    # cloud file
    format: CloudFormat = Field("laz", description="cloud format: laz, las, ply, pcd, e57")
    fields: tuple[CloudField, ...] = Field(
        ("intensity", "time", "slice"), description="per-point fields written besides xyz"
    )
    chunk_points: int = Field(2_000_000, ge=1000, description="points written per chunk")
    # filters (applied in this order: crop, dynamic removal, outliers, voxel)
    crop: tuple[float, float, float, float, float, float] | None = Field(
        None, description="keep points in xmin, ymin, zmin, xmax, ymax, zmax (m); null: all"
    )
    dynamic_removal: bool = Field(False, description="drop points that other passes saw as free")
    dynamic_action: Literal["drop", "classify"] = Field(
        "drop",
        description="what dynamic removal does to the written cloud: drop the points, or keep "
        f"them with classification {DYNAMIC_CLASS} (a LAS user class); the maps leave them out "
        "either way",
    )
    dynamic_voxel: float = Field(0.2, gt=0, description="voxel of the dynamic test, m")
    dynamic_min_time_gap: float = Field(
        2.0, ge=0, description="a pass-through counts when this far outside the hit times, s"
    )
    dynamic_ray_margin: float = Field(
        0.3, ge=0, description="rays stop this short of their point (grazing rays), m"
    )
    dynamic_ray_fraction: float = Field(
        0.1, ge=0, lt=1, description="and this fraction of their range (grazing rays), m/m"
    )
    dynamic_ray_step: int = Field(1, ge=1, description="cast the ray of every n-th point")
    dynamic_ratio: float = Field(1.0, gt=0, description="dynamic when passes > ratio × hits")
    dynamic_min_passes: int = Field(2, ge=1, description="fewest other-time passes to drop")
    remove_outliers: bool = Field(False, description="statistical outlier removal (open3d)")
    outlier_neighbors: int = Field(20, ge=2, description="neighbours of the mean distance")
    outlier_std_ratio: float = Field(2.0, gt=0, description="keep within this many σ")
    voxel: float = Field(0.0, ge=0, description="voxel down-sampling edge, m; 0: off")
    # navigation map from the 3D cloud
    occupancy: bool = Field(False, description="also write occupancy.pgm/.yaml/.png")
    occupancy_resolution: float = Field(0.05, gt=0, description="cell size of the map, m")
    robot_height: float = Field(1.0, gt=0, description="top of the robot above the floor, m")
    step_height: float = Field(
        0.1, ge=0, description="obstacles lower than this are driven over, m"
    )
    floor_height: float | None = Field(None, description="floor z in the map frame; null: estimate")
    floor_tolerance: float = Field(0.05, gt=0, description="floor points lie this near it, m")
    max_floor_step: float = Field(
        0.15, ge=0, description="local floor within this of the global, m"
    )
    floor_window: int = Field(5, ge=1, description="sliding window of the local floor, cells")
    occupancy_min_points: int | None = Field(
        None,
        ge=1,
        description="band points that make an obstacle; null: 1 after dynamic removal (the "
        "people are gone), else 2 (a passer-by's stray point is not a wall)",
    )
    occupancy_rays: bool = Field(
        True, description="free space along sensor rays projected into the plane (needs poses)"
    )
    follow_floor: bool = Field(
        False, description="grow the floor cell by cell (ramps, low steps) for the map"
    )
    # floor and ceiling grids (paper 001)
    floor_ceiling: bool = Field(False, description="also write floor and ceiling height grids")
    ceiling_threshold: float | None = Field(
        None, gt=0, description="ceiling: lowest surface this far above the floor, m; null: robot"
    )
    # 3D occupancy (OctoMap .bt, .npz, PLY of occupied voxel centres)
    occupancy3d: bool = Field(False, description="also write the 3D occupancy grid (needs poses)")
    occupancy3d_resolution: float = Field(0.1, gt=0, description="voxel edge, m")
    occupancy3d_max_range: float = Field(
        30.0, gt=0, description="rays are cut here and end without a hit, m"
    )
    occupancy3d_free_margin: float = Field(
        0.1, ge=0, description="a ray frees space up to this short of its point, m"
    )
    occupancy3d_max_voxels: int = Field(
        400_000_000, ge=1000, description="refuse a dense grid larger than this (4 B a voxel)"
    )
    # trajectory
    trajectory_format: Literal["none", "tum", "kitti"] = Field(
        "none", description="also write the survey trajectory in this format"
    )

    def extra_outputs(self) -> tuple[str, ...]:
        """The files the options add (in the pipeline: the navigation map is the stage's own;
        the cloud is refine's)."""
        out: list[str] = []
        if self.floor_ceiling:
            out += ["floor.pgm", "floor.yaml", "ceiling.pgm", "ceiling.yaml"]
        if self.occupancy3d:
            out += ["occupancy3d.bt", "occupancy3d.npz", "occupancy3d_occupied.ply"]
        if self.trajectory_format == "tum":
            out += ["trajectory_export.tum"]
        elif self.trajectory_format == "kitti":
            out += ["trajectory_kitti.txt", "trajectory_kitti_times.txt"]
        return tuple(out)

    @property
    def obstacle_min_points(self) -> int:
        """``occupancy_min_points`` resolved: with the people removed one band point is
        evidence enough (a sparse cloud leaves many wall and table cells a single point),
        without it a lone point may be a passer-by's."""
        if self.occupancy_min_points is not None:
            return self.occupancy_min_points
        return 1 if self.dynamic_removal else 2

    @field_validator("crop")
    @classmethod
    def _crop_ordered(
        cls, value: tuple[float, float, float, float, float, float] | None
    ) -> tuple[float, float, float, float, float, float] | None:
        if value is not None and not all(value[i] < value[i + 3] for i in range(3)):
            raise ValueError("crop needs xmin < xmax, ymin < ymax, zmin < zmax")
        return value

    @field_validator("fields")
    @classmethod
    def _unique_fields(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(dict.fromkeys(value))
