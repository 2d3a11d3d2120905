# true extrinsics of the simulated rig (the log's /tf_static carries a perturbed guess)
base_frame: base_link
sensors:
  profiler:
    frame: profiler
    topic: /profiler/scan
    translation: [0.12, 0.0, 0.08]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
    time_offset: 0.0
  scanner:
    frame: scanner
    topic: /scanner/points
    translation: [-0.04, 0.01, 0.35]
    rotation_rpy_deg: [0.6, -1.1, 0.4]
    time_offset: 0.0
