# Profiler + actuated 2D lidar (a LaserScan on a motor, angle from /joint_states).
# Semi-rigid refinement needs PointCloud2 slices and is not in this pipeline yet.
description: profiler + actuated 2D lidar (slam2d → unwind → calibrate → export)
stages:
  slam2d: {}
  unwind: {}
  calibrate: {}
  export:
    # the final cloud of this pipeline is the calibrated unwound cloud
    robot_height: 1.0
