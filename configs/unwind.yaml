# lasermap unwind: every scanner point into the map frame at its own time (every default written out).
# Use with `lasermap unwind LOG --trajectory T.tum -o cloud_unwound.laz --config configs/unwind.yaml`;
# a file naming only some keys overrides just those.

# --- the sensor's mount (the range gates and blind sectors are configs/gating.yaml)
rig: prior               # prior: the rig file, else the log's tf; calibrated: OUT/rig.yaml written
                         # by a calibrate stage before this one (pipelines only)

# --- interpolation and streaming
pose_grid_dt: 0.002      # the trajectory (Slerp + linear) is sampled every this many s; a point
                         # blends its two grid poses (error < 0.1 mm at 50 m for 2 rad/s)
batch_points: 1000000    # points decoded, unwound and written per batch (bounds the memory)
fields: [intensity, time, slice, beam]   # per-point attributes written besides xyz
