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
    # no dynamic removal here (backpack has it): this cloud is not refined and its floor is
    # 10-15 cm thick, so one band point per cell would turn the floor's spread into obstacles
    # (tiny actuated survey: navigation map precision 0.24 with 2 points, 0.18 with 1)
