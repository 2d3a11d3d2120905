# lasermap export-map: cloud export, filters and the navigation map (every default written out).
# Use with `lasermap export-map OUT --config configs/export.yaml`; a file naming only some keys
# overrides just those; command-line options override the file.

# --- cloud file
format: laz              # laz | las (LAS 1.4, point format 6) | ply | pcd (binary) | e57
fields: [intensity, time, slice]  # per-point fields besides xyz: intensity, time, slice, beam
chunk_points: 2000000    # points converted and written per chunk (bounds the extra memory)

# --- filters, applied in this order: crop, dynamic removal, outliers, voxel
crop: null               # [xmin, ymin, zmin, xmax, ymax, zmax] in m keeps the points inside; null: all
dynamic_removal: false   # drop points in voxels that other passes saw through (people walking by)
dynamic_action: drop     # drop: out of the cloud; classify: kept with LAS classification 64 (out of the maps either way)
dynamic_voxel: 0.2       # voxel edge of the dynamic test, m
dynamic_min_time_gap: 2.0  # a ray through a voxel counts when this far outside its hit times, s
dynamic_ray_margin: 0.3  # rays stop this short of their own point (grazing rays near surfaces), m
dynamic_ray_fraction: 0.1 # and this fraction of their range (a ray grazing the far floor runs inside it)
dynamic_ray_step: 1      # cast the ray of every n-th point (raise for very large clouds)
dynamic_ratio: 1.0       # a voxel is dynamic when its other-time passes exceed ratio × its hits
dynamic_min_passes: 2    # and number at least this many
remove_outliers: false   # statistical outlier removal (open3d remove_statistical_outlier)
outlier_neighbors: 20    # neighbours of each point's mean distance
outlier_std_ratio: 2.0   # keep points within this many standard deviations of the mean distance
voxel: 0.0               # voxel down-sampling edge, m (one real point per voxel); 0: off

# --- navigation map from the 3D cloud (occupancy.pgm + .yaml for map_server, occupancy.png)
occupancy: false         # write the map (the `--occupancy` option)
occupancy_resolution: 0.05  # cell size, m
robot_height: 1.0        # top of the robot above the floor, m: anything higher is passed under
step_height: 0.1         # obstacles up to this height above the floor are driven over, m
floor_height: null       # floor z in the map frame, m; null: estimated (densest low-z bin)
floor_tolerance: 0.05    # points this near a cell's floor are floor (make the cell free), m
max_floor_step: 0.15     # a cell's local floor may differ from the global one by this much, m
floor_window: 5          # sliding window (cells, square) of the local floor minimum
occupancy_min_points: null  # band points that make an obstacle; null: 1 after dynamic removal, else 2
occupancy_rays: true     # free space along the sensor rays projected into the plane (needs poses)
follow_floor: false      # grow the floor cell by cell (steps <= step_height): ramps and low steps stay floor

# --- floor and ceiling height grids (floor.pgm/.yaml, ceiling.pgm/.yaml: 16-bit PGM, 1 mm a level)
floor_ceiling: false     # write them (the `--floor-ceiling` option)
ceiling_threshold: null  # ceiling = lowest surface more than this above the floor, m; null: robot_height

# --- 3D occupancy (occupancy3d.bt for OctoMap tools, occupancy3d.npz, occupancy3d_occupied.ply)
occupancy3d: false       # write it (the `--occupancy3d` option; needs the trajectory)
occupancy3d_resolution: 0.1  # voxel edge, m
occupancy3d_max_range: 30.0  # rays longer than this are cut there and end without a hit, m
occupancy3d_free_margin: 0.1  # a ray frees voxels up to this short of its point (grazing beams), m
occupancy3d_max_voxels: 400000000  # a larger dense grid is refused (4 bytes a voxel): coarsen it

# --- trajectory
trajectory_format: none  # none | tum | kitti: also write the survey trajectory in this format
