"""Parameters of semi-rigid refinement (``lasermap refine``); defaults in configs/refine.yaml."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from lasermap_cli.config.base import StageConfig

__all__ = ["RefineConfig"]


class RefineConfig(StageConfig):
    """Sections + LUM, the semi-rigid solve over every slice pose, robust weights, the floor."""

    # points (the range gates and blind sectors are the pipeline's `gating`)
    min_separation: float = Field(
        1.5, gt=0, description="pairs only between points this far apart in time, s"
    )
    # step 0: coarse before fine, rigid sections registered against each other (pose graph)
    coarse: bool = Field(
        False, description="register sections first (x, y, heading; the floor held)"
    )
    coarse_section_s: float = Field(3.0, gt=0, description="a section every this many seconds")
    coarse_voxel: float = Field(0.1, gt=0, description="finest voxel of the section clouds, m")
    coarse_match_start: float = Field(
        1.0, gt=0, description="first association distance, m (halved level by level)"
    )
    coarse_match_end: float = Field(0.1, gt=0, description="last association distance, m")
    coarse_min_overlap: float = Field(
        0.05, gt=0, le=1, description="share of a section's points paired to keep a link"
    )
    coarse_neighbours: int = Field(2, ge=0, description="sections linked along the walk")
    coarse_rounds: int = Field(
        2, ge=1, description="rounds of build sections + register + solve, each from the last"
    )
    coarse_odometry_sigma: float = Field(
        0.05, gt=0, description="σ of the input's relative motion, m/√m walked"
    )
    coarse_odometry_sigma_deg: float = Field(
        0.5, gt=0, description="… of its heading, deg/√m walked"
    )
    loop_radius: float = Field(
        10.0, gt=0, description="sections this close horizontally are candidate links, m"
    )
    loop_radius_growth: float = Field(
        0.05, ge=0, description="… plus this much per metre walked between them"
    )
    # step 1: globally consistent scan matching over sections (LUM)
    section_every: int = Field(100, ge=2, description="a section representative every N slices")
    section_iterations: int = Field(0, ge=0, description="LUM iterations over the sections")
    section_voxel: float = Field(0.2, gt=0, description="voxel of the section points, m")
    section_min_pairs: int = Field(250, ge=3, description="pairs needed to link two sections")
    match_distance: float = Field(0.25, gt=0, description="pair distance of the sections, m")
    # step 2: semi-rigid solve over every slice
    semirigid_iterations: int = Field(10, ge=0, description="outer iterations (re-pairing)")
    semirigid_voxel: float = Field(0.1, gt=0, description="voxel of each slice's points, m")
    semirigid_match_distance: float = Field(0.1, gt=0, description="pair distance, m")
    smooth_horizontal: float = Field(
        0.01, gt=0, description="σ of the correction's random walk in x, y, m/√s"
    )
    smooth_vertical: float = Field(0.03, gt=0, description="… in z, m/√s")
    smooth_yaw_deg: float = Field(0.3, gt=0, description="… of its rotation about z, deg/√s")
    smooth_tilt_deg: float = Field(3.0, gt=0, description="… about x and y, deg/√s")
    prior_translation: float = Field(
        0.05, ge=0, description="σ holding each rig position near the input trajectory, m (0: off)"
    )
    gait_step_hz: float | Literal["auto"] | None = Field(
        "auto",
        description="the carrier's steps per second, Hz (auto: from the input trajectory's "
        "sway; null: no gait prior)",
    )
    gait_tilt_sigma_deg: float = Field(
        30.0, gt=0, description="σ of the sway and nod oscillator's residual, deg/s^2.5"
    )
    gait_height_sigma: float = Field(
        0.3, gt=0, description="σ of the bob oscillator's residual, m/s^2.5"
    )
    normal_neighbours: int = Field(10, ge=3, description="neighbours of a normal estimate")
    min_planarity: float = Field(
        0.7, ge=0, le=1, description="flatness (λ₂ − λ₃)/λ₁ needed at a pair's target"
    )
    robust_kernel: Literal["none", "huber", "cauchy"] = Field(
        "cauchy", description="M-estimator of the pair residuals"
    )
    robust_c: float = Field(1.5, gt=0, description="kernel constant, in robust σ")
    min_sigma: float = Field(0.003, gt=0, description="lower bound of the residual σ, m")
    # ground constraint
    ground: bool = Field(True, description="link every slice to a horizontal floor plane")
    ground_radius: float = Field(3.0, gt=0, description="floor points within this of the rig, m")
    ground_below: float = Field(0.5, ge=0, description="floor points at least this far below, m")
    floor_height: float | None = Field(
        None, description="map z of the floor; null: estimated and refined with the poses"
    )
    # convergence and resources
    tolerance_m: float = Field(2e-4, gt=0, description="stop when no pose moves more, m")
    tolerance_deg: float = Field(0.005, gt=0, description="… and no pose turns more, deg")
    rms_tolerance: float = Field(
        0.03, ge=0, lt=1, description="… or when the pair RMS fell by less than this fraction"
    )
    solver_tolerance: float = Field(
        1e-3, gt=0, lt=1, description="relative residual ending the CG solve"
    )
    workers: int = Field(-1, description="k-d tree query threads (-1: all cores)")
    figure_points: int = Field(400_000, ge=1000, description="points drawn in the PNG previews")

    @field_validator("gait_step_hz", mode="before")
    @classmethod
    def _steps_per_second(cls, value: Any) -> Any:
        """A number of steps per second in (0, 5], ``auto`` or null."""
        if value is None or value == "auto":
            return value
        try:
            hz = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError("expected steps per second (a number), auto or null") from None
        if not 0.0 < hz <= 5.0:
            raise ValueError(f"{hz:g} steps per second is outside (0, 5]")
        return hz
