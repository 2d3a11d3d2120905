# lasermap refine: semi-rigid SLAM, a 6-DoF pose per scanner slice (every default written out).
# Use with `lasermap refine LOG --trajectory T.tum --rig rig.yaml -o OUT --config configs/refine.yaml`;
# a file naming only some keys overrides just those.

# --- points (the range gates and blind sectors are configs/gating.yaml)
min_separation: 1.5      # pairs only between points recorded this far apart, s: points of the
                         # same sweep share the same pose error and tell nothing; the head's
                         # return sweep (well under one 6 s period later) already sees the same
                         # surfaces from elsewhere in the gait (1.5 s: 13 mm RMS vs 16 mm at 6 s)

# --- step 0: coarse before fine (issue 21): rigid sections of the walk registered against each
# other by point-to-plane ICP in x, y and heading (the association shrinking level by level,
# a prior holding what the surfaces leave free, e.g. along a bare corridor), revisits found
# within a radius growing with the distance walked, one robust pose graph over the sections
# (Levenberg-Marquardt); each round rebuilds the sections from the last one's poses; height,
# roll and pitch are left alone (the floor holds). Off: it repairs a drifted input (paper
# preset, seed 1, 0.5 m / 2° / 5 cm drift in the relative motion: 6-DoF ATE 88.6 → 18.7 mm,
# cloud RMS 45.9 → 8.8 mm against 5.3 mm with the truth) but costs a good one (the same seed
# without drift: 6.5 → 12.7 mm, 6.2 → 7.9 mm): the step's own error is about 2 cm (19-35 mm
# ATE after it from inputs at 6.5-99 mm). From the true trajectory its links are right to
# 2-4 mm and 0.1°, yet the pose graph puts the sections 4 cm (rms) off: the point-to-plane
# information overstates what the links know — tests/benchmarks/results/refine_drift.json
coarse: false
coarse_section_s: 3.0    # a section every this many seconds (one sweep of the scanner's head)
coarse_voxel: 0.1        # finest voxel of the section clouds, m
coarse_match_start: 1.0  # widest association distance, m (3σ of the guess, at most this)
coarse_match_end: 0.1    # last association distance (halved down to it), m
coarse_min_overlap: 0.05 # share of a section's flat, upright points paired to keep a link
coarse_neighbours: 2     # sections linked along the walk
coarse_rounds: 2         # register + solve rounds, each from the last solution
coarse_odometry_sigma: 0.05    # σ of the input's relative motion, m/√m walked
coarse_odometry_sigma_deg: 0.5 # … of its heading, deg/√m walked
loop_radius: 10.0        # sections this close horizontally are candidate links, m
loop_radius_growth: 0.05 # … plus this much per metre walked between them

# --- step 1: globally consistent scan matching (LUM) over rigid sections
section_every: 100       # a section representative every N slices (sections span ±N slices)
section_iterations: 0    # LUM iterations (0: skip; the planar SLAM is already consistent)
section_voxel: 0.2       # voxel of each section's points, m
section_min_pairs: 250   # closest-point pairs needed to link two sections
match_distance: 0.25     # pair distance of the sections, m

# --- step 2: the semi-rigid solve over every slice pose
semirigid_iterations: 10 # outer iterations, re-pairing each time (stops early when converged)
semirigid_voxel: 0.1     # voxel of each slice's own points, m (more points: slower, steadier)
semirigid_match_distance: 0.1 # pair distance, m
# σ of the correction's random walk between consecutive slices, per map axis: the planar
# SLAM fixes x, y and yaw well; the gait's bob, sway and nod need freedom in z, roll and pitch
# (higher follows the gait more freely but fits more noise)
smooth_horizontal: 0.01  # x, y, m/√s
smooth_vertical: 0.03    # z, m/√s
smooth_yaw_deg: 0.3      # rotation about z, deg/√s
smooth_tilt_deg: 3.0     # rotations about x and y (roll, pitch), deg/√s (3 with the gait
                         # prior below; without it, 1 is better)
prior_translation: 0.05  # σ holding each rig position near the input trajectory, m (0: off)
# the gait prior (a walking carrier): the body roll sways at the stride frequency, the body
# pitch nods and the height bobs at the step frequency; an oscillator prior at those
# frequencies carries the sway through the stretches where the scan line cannot see it
gait_step_hz: auto       # steps per second, Hz; auto: from the input trajectory's heading
                         # wobble and sideways sway (off when none shows); null: off (a trolley,
                         # a robot)
gait_tilt_sigma_deg: 30.0 # how far the roll and pitch may depart from a sway and nod at those
                         # frequencies (σ of D³θ + ω²Dθ over the gait strength), deg/s^2.5
gait_height_sigma: 0.3   # … the height from a bob, m/s^2.5
normal_neighbours: 10    # neighbours of a normal estimate (same time block)
min_planarity: 0.7       # flatness needed at a pair's target: (λ₂ − λ₃)/λ₁ of its neighbourhood
                         # (1 flat; a single scan line or a blob scores low)
robust_kernel: cauchy    # M-estimator on point pairs: none | huber | cauchy (people walking by)
robust_c: 1.5            # kernel constant in robust σ (1.4826·MAD of the residuals)
min_sigma: 0.003         # lower bound of that σ, m

# --- ground constraint: a horizontal floor plane below the rig, a fixed scan to link to
ground: true             # on for walking rigs on flat floors
ground_radius: 3.0       # floor points within this horizontal distance of the rig, m
ground_below: 0.5        # … and at least this far below it, m
floor_height: null       # map z of the floor; null: estimated, then refined with the poses

# --- convergence and resources
tolerance_m: 0.0002      # stop when no pose moves more than this in an iteration, m
tolerance_deg: 0.005     # … and none turns more than this, deg
rms_tolerance: 0.03      # … or when an iteration lowered the pair RMS by less than this fraction
solver_tolerance: 0.001  # relative residual at which the conjugate-gradient solve stops (each
                         # step is re-linearised anyway: an inexact Gauss-Newton step suffices)
workers: -1              # k-d tree query threads (-1: all cores)
figure_points: 400000    # points drawn in the before/after PNGs
