# lasermap unwind: every scanner point into the map frame at its own time (every default written out).
# Use with `lasermap unwind LOG --trajectory T.tum -o cloud_unwound.laz --config configs/unwind.yaml`;
# a file naming only some keys overrides just those.

# --- gating (in the scanner frame)
min_range: 0.5           # drop returns nearer than this, m: the person carrying the rig
max_range: 80.0          # drop returns farther than this, m
blind_sectors_deg: []    # azimuth intervals [start, end], deg from +x towards +y in the scanner
                         # frame, dropped (the carrier's body), e.g. [[150, -150]] (wraps ±180)

# --- interpolation and streaming
pose_grid_dt: 0.002      # the trajectory (Slerp + linear) is sampled every this many s; a point
                         # blends its two grid poses (error < 0.1 mm at 50 m for 2 rad/s)
batch_points: 1000000    # points decoded, unwound and written per batch (bounds the memory)
fields: [intensity, time, slice, beam]   # per-point attributes written besides xyz
