# The simulated actuated-lidar rig (lasermap simulate --variant actuated): a horizontal profiler
# and a 2D lidar spun about its x axis by a motor whose angle is logged as a JointState.
base_frame: base_link
sensors:
  profiler:
    frame: profiler
    topic: /profiler/scan
    translation: [0.12, 0.0, 0.08]      # metres, in base_link
    rotation_rpy_deg: [0.0, 0.0, 0.0]   # roll, pitch, yaw (extrinsic x-y-z), degrees
    time_offset: 0.0
  actuated:                      # the motor's base; the laser turns about joint_axis in it
    frame: tilt_base
    topic: /tilt/scan
    translation: [0.05, 0.0, 0.32]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
    time_offset: 0.0
    laser_frame: tilt_laser             # frame_id of the lidar's LaserScan messages
    joint: tilt_joint                   # JointState name of the motor angle (rad)
    joint_topic: /joint_states
    joint_axis: [1.0, 0.0, 0.0]         # rotation axis in tilt_base
