# Profiler + actuated 2D lidar: a LaserScan turned by a motor, its angle from the tf chain
# (a dynamic link anywhere between base and laser) and/or a JointState; lasermap resolves both
# (see README "Actuated lidars"). Calibrate first, then unwind with the calibrated rig.
# Semi-rigid refinement needs PointCloud2 slices and is not in this pipeline yet.
description: profiler + actuated 2D lidar (slam2d → calibrate → unwind with the calibrated rig → export)
stages:
  slam2d: {}
  calibrate: {}
  unwind:
    rig: calibrated
  export:
    # the final cloud of this pipeline is the calibrated unwound cloud
    robot_height: 1.0
    dynamic_removal: true  # people out of the navigation map (and a point per cell suffices)
