# lasermap calibrate: the 3D sensor's mount by minimising the Rényi quadratic entropy of the
# unwound cloud with Powell, coarse to fine (every default written out).
# Use with `lasermap calibrate LOG --trajectory T.tum -o rig.yaml --config configs/calibrate.yaml`;
# a file naming only some keys overrides just those.

# --- what is estimated
parameters: [x, y, z, roll, pitch, yaw]  # add time_offset for separately clocked sensors and
                         # lean for a walking carrier that stood still for a while (≥ 3 s)
                         # deltas to the prior: the mount's x y z (m) and roll pitch yaw (deg
                         # about the base axes), the sensor's time_offset (s, added to its
                         # stamps), the carrier's forward lean at full gait (deg: a walker leans
                         # into the walk and stands upright; only the standing stretches tell it
                         # from the mount's pitch); weakly observable ones are held at the prior
max_translation: 0.25    # largest correction of the prior, m
max_rotation_deg: 10.0   # largest correction of the prior, deg
max_time_offset: 0.05    # largest time offset correction, s
weak_ratio: 0.05         # hold a parameter whose entropy curvature is below this × the strongest
                         # of its kind (e.g. the height of a scanner on a rig that only yaws)
hold_weak: true          # false: optimise every parameter asked for, observable or not

# --- the entropy (closest-point RQE, Sheehan et al. 2012)
sigmas: [0.2, 0.08, 0.03, 0.015]  # kernel σ schedule, coarse to fine, m
translation_sigma_max: 0.05       # translations join only at σ ≤ this, m (rotations, the lean
                                  # and the time offset from the first σ)
radius_factor: 3.0       # pair search radius in σ
min_dt: 1.0              # least time between the two points of a pair, s (about one sweep, so a
                         # point meets other passes over its surface, not its own scan line)
query_voxel: 0.05        # one query point per voxel of the prior cloud, m
max_queries: 10000       # query points, fixed for the whole run
max_neighbours: 32       # pairs kept per query (a random subset of those in the radius, weighted)
reference_voxel_factor: 1.0  # candidates: one point per (factor·σ voxel, min_dt time block)
pool_points: 1500000     # scanner points (random subset of the log) the calibration uses
                         # (the range gates and blind sectors are configs/gating.yaml)

# --- Powell
xtol: 0.02               # in steps of 1 cm / 0.5° / 2 ms at the finest σ (scaled up with σ)
ftol: 1.0e-6             # relative change of the entropy
max_rounds: 4            # pair searches per σ at most
move_tolerance: 0.2      # repeat a σ with fresh pairs while a round moves points > this·σ
max_evaluations: 3000    # entropy evaluations in all
seed: 0                  # seed of the random choices (pool, queries, pairs)

# --- the profiler's mount against the scanner's surfaces (point-to-plane Gauss-Newton)
profiler: false          # fit its roll, pitch and height; each is held at the prior when its
                         # standard error is above 0.05° / 5 mm (vertical walls cannot show them).
                         # Experimental: right on sloped synthetic rooms, not yet on the simulated
                         # building (0.4° / 3 cm off with the true trajectory); a planar
                         # trajectory's missing sway (±1.5°) swamps it
profiler_scans: 400      # profiler scans the fit uses, evenly over the survey
