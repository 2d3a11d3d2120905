# The 3D sensor's range gates and blind sectors (every default written out): one section shared
# by unwind, calibrate and refine, so cloud_unwound.laz and cloud.laz hold the same points.
# In a pipeline file it is the top-level `gating:` mapping; `lasermap run --set gating.max_range=60`
# overrides one key; the single-stage commands take `--gating FILE` (and --min-range/--max-range).
min_range: 0.5           # drop returns nearer than this, m: the person carrying the rig
max_range: 80.0          # drop returns farther than this, m
blind_sectors_deg: []    # azimuth intervals [start, end], deg from +x towards +y in the sensor
                         # frame, dropped (the carrier's body), e.g. [[150, -150]] (wraps ±180)
