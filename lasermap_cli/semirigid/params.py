"""The refinement's parameters: one frozen record, built by the stage from its configuration.

Field names are those of `lasermap_cli.config.refine.RefineConfig` (``params_from(config,
RefineParams)``); the meaning and the reason of each default is written in configs/refine.yaml.
Distances in metres, times in seconds, angles in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lasermap_cli.semirigid.robust import RobustKernel

__all__ = ["RefineParams"]


@dataclass(frozen=True)
class RefineParams:
    """What `refine_trajectory` needs to know besides the data."""

    # pairs
    min_separation: float = 1.5  # pairs only between points this far apart in time, s
    # step 0: coarse before fine, rigid sections registered against each other (pose graph)
    coarse: bool = False  # run the coarse step (x, y and heading of sections; floor held)
    coarse_section_s: float = 3.0  # a section every this many seconds
    coarse_voxel: float = 0.1  # finest voxel of the section clouds
    coarse_match_start: float = 1.0  # first association distance; halved level by level
    coarse_match_end: float = 0.1  # last association distance
    coarse_min_overlap: float = 0.05  # share of a section's points paired to keep a link
    coarse_neighbours: int = 2  # sections linked along the walk
    coarse_rounds: int = 2  # build sections + register + solve, each round from the last
    coarse_odometry_sigma: float = 0.05  # σ of the input's relative motion, m/√m walked
    coarse_odometry_sigma_deg: float = 0.5  # … of its heading, deg/√m walked
    loop_radius: float = 10.0  # sections this close (horizontally) are candidate links
    loop_radius_growth: float = 0.05  # … plus this much per metre walked between them
    # step 1: globally consistent scan matching over sections (LUM)
    section_every: int = 100  # a section representative every N slices
    section_iterations: int = 0  # outer iterations over the sections (0: skip the step)
    section_voxel: float = 0.2  # voxel of the section points
    section_min_pairs: int = 250  # pairs needed to link two sections
    match_distance: float = 0.25  # pair distance of the sections
    # step 2: the semi-rigid solve over every slice
    semirigid_iterations: int = 10
    semirigid_voxel: float = 0.1
    semirigid_match_distance: float = 0.1
    smooth_horizontal: float = 0.01  # σ of the correction's random walk in x, y, m/√s
    smooth_vertical: float = 0.03  # … in z, m/√s
    smooth_yaw_deg: float = 0.3  # … about z, deg/√s
    smooth_tilt_deg: float = 3.0  # … about x and y, deg/√s
    prior_translation: float = 0.05  # σ holding each rig position near the input (0: off)
    gait_step_hz: float | Literal["auto"] | None = "auto"
    gait_tilt_sigma_deg: float = 30.0
    gait_height_sigma: float = 0.3
    normal_neighbours: int = 10
    min_planarity: float = 0.7
    robust_kernel: RobustKernel = "cauchy"
    robust_c: float = 1.5
    min_sigma: float = 0.003
    # the ground constraint
    ground: bool = True
    ground_radius: float = 3.0
    ground_below: float = 0.5
    floor_height: float | None = None  # map z of the floor; None: estimated and refined
    # convergence and resources
    tolerance_m: float = 2e-4
    tolerance_deg: float = 0.005
    rms_tolerance: float = 0.03
    solver_tolerance: float = 1e-3
    workers: int = -1  # k-d tree query threads (-1: all cores)
