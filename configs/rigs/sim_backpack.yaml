# The simulated backpack (lasermap simulate, variant rotating) as its builder would describe it:
# nominal mounting from the drawing, not the calibrated truth. Use with
#   lasermap run LOG -o OUT --rig configs/rigs/sim_backpack.yaml
# to replace the log's /tf_static; `lasermap calibrate` refines the scanner's entry.
base_frame: base_link
sensors:
  profiler:                      # horizontal 2D profiler (SICK LMS100 class)
    frame: profiler
    topic: /profiler/scan
    translation: [0.12, 0.0, 0.08]      # metres, in base_link
    rotation_rpy_deg: [0.0, 0.0, 0.0]   # roll, pitch, yaw (extrinsic x-y-z), degrees
    time_offset: 0.0                    # seconds added to the sensor's stamps
  scanner:                       # self-rotating 3D line scanner (Riegl VZ-400 class)
    frame: scanner
    topic: /scanner/points
    translation: [0.0, 0.0, 0.35]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
    time_offset: 0.0
