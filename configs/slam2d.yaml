# lasermap slam2d: 2D SDF-SLAM of the horizontal profiler (every default written out).
# Use with `lasermap slam2d LOG -o OUT --config configs/slam2d.yaml`; a file naming only some
# keys overrides just those.

# --- TSD grid: the map the scans are tracked against
cell_size: 0.05          # TSD cell size, m (2.5–5 cm)
truncation: 0.1          # truncation radius of the signed distance, m (a few cells)
max_weight: 50.0         # weight cap of a cell; lower forgets faster (people, doors). A scan adds
                         # cos² of its incidence on the surface (1 head-on, 0.25 from 60° on)
model_range: 30.0        # returns and model rays beyond this range are ignored, m
# dynamic objects: a short run of returns standing in front of the background on both sides (a
# person) is kept out of ICP unless most of its points lie on map cells of static weight; in a
# corridor a person is otherwise often the only feature along the axis and the tracking follows
dynamic_rejection: true  # false: match every return
blob_max_width: 0.7      # widest blob, m (distance of its end points; a person is ~0.4 m)
blob_min_jump: 0.25      # the beams beside a blob return at least this much farther (or none), m
blob_min_beams: 3        # fewest returns of a blob (single far returns are edges, not people)
static_min_weight: 8.0   # a blob whose points mostly lie on cells of this weight (about as many
                         # head-on scans) is static (pillar, furniture) and matched; a walking
                         # person leaves lighter cells
deskew: true             # undo the motion during a scan with the constant-velocity estimate
map_normals: true        # model normals from the TSD gradient (far, sparse surfaces keep their
                         # orientation); false: from neighbouring model-scan points only
max_incidence_deg: 80.0  # model points whose surface the ray meets more obliquely are not matched
                         # (their noisy normals would couple range noise into a corridor's axis)

# --- RANSAC pre-registration (model vs scene, 2-point hypotheses)
ransac: fallback         # always | fallback (only when ICP from the prediction fails) | off
ransac_iterations: 50    # model point pairs drawn per scan
ransac_subsample: 4      # use every n-th model and scene point
ransac_max_translation: 0.3   # admissible correction of the constant-velocity prediction, m
ransac_max_rotation_deg: 15.0 # admissible rotation correction, deg
ransac_pair_tolerance: 0.05   # scene pair distance must agree with the model pair's within, m
inlier_distance: 0.1     # a scene point with a model point this near is an inlier, m

# --- correlative scan-to-map search (Olson 2009; Hess et al. 2016): branch and bound over the
# target submap's likelihood grid (1 on a surface, 0 at the truncation radius and where nothing
# was seen, -1 where the last scans saw empty space), for every translation and rotation of a
# window around the prediction; its pose is ICP's start (the prediction stays ICP's prior, its σ
# widened to half the window). It needs no good prediction: a slow sensor rate, a sharp turn or
# a lost track are found again. The first window is 1.5 × the 90th percentile of the last 50
# matched steps (doubled per failed scan since the last match); while the scan does not match,
# the window doubles: the smallest motion that explains the scan wins
correlative: fallback     # always | fallback (only when ICP from the prediction fails) | off
search_min_xy: 0.1        # the first window is at least ± this, m
search_min_yaw_deg: 3.0   # … and ± this, deg
search_speed: 2.0         # the widest window reaches as far as this speed goes since the last
search_turn_rate_deg: 120.0 # matched scan (m/s) and turns as far as this rate (deg/s), doubled
                          # per failed scan since (a jump a walker or robot cannot make between
                          # two scans is not a match) …
search_max_xy: 2.0        # … and at most ± this, m
search_max_yaw_deg: 45.0  # … and ± this, deg
search_points: 200        # scan points scored (evenly subsampled)
search_doubt_inliers: false # true: after a doubted match (it passed the check, but its inlier
                          # ratio is 0.1 under the recent median), a search's pose replaces it
                          # only if, on the match's own model, it explains at least as many scan
                          # points: a search's model ray-cast from elsewhere overlaps fewer
                          # points, and a higher ratio of fewer points is no better match (in a
                          # corridor, a pose slid sideways or along the axis wins that way)
restart_after_s: 2.0      # after this long without a match the track is lost: map anew from the
                          # held pose in a fresh submap, tied to the old ones by an edge that
                          # knows nothing (a loop closure places it); its scans stay unmatched.
                          # Until a loop ties the new stretch to the old map, its loops are
                          # verified from every heading that edge allows (5° apart)

# --- ICP refinement (point-to-line, normals from the model scan)
icp_iterations: 20       # maximum iterations
icp_max_distance: 0.3    # first correspondence gate, m (halves each iteration)
icp_min_distance: 0.05   # final correspondence gate, m
icp_huber: 0.02          # Huber threshold of the point-to-line residuals, m
icp_weak_axis_search: 0.3  # when a translation is observed by under 3 returns (a corridor's
                         # axis), the returns that see it vote for a shift along it within ± this,
                         # m; the winner restarts the last ICP steps (the far returns a shrunken
                         # gate drops); 0: off
motion_sigma_xy: 0.01    # σ of the constant-velocity prediction per scan, m: a prior in ICP, so
                         # along a direction the scan cannot observe (a corridor's axis) the
                         # prediction holds; lower trusts the prediction more
motion_sigma_yaw_deg: 0.5 # its yaw σ, deg
range_sigma: 0.01        # σ of a point-to-line residual, m (the profiler's range noise)

# --- match check: a scan that fails is not integrated, reported, and the prediction kept
min_points: 20           # fewest overlapping points for a match
min_inlier_ratio: 0.6    # fewest inliers among the overlapping points
max_rms: 0.05            # largest point-to-line RMS of the inliers, m
max_prediction_gap: 1.0  # after a gap in the scans this long, predict no motion, s
velocity_window: 1       # the prediction's velocity is the motion over this many matched scans
max_acceleration: 3.0    # the velocity changes by at most this much per second between scans
                         # (m/s², the sensor's own frame; 0 = unbounded). A walker reaches
                         # ~2 m/s² starting, stopping and in the gait; along a corridor's axis, which
                         # a few far returns observe, an unbounded velocity can run away with them
stationary_range_change: 0.0 # zero-velocity detection: when the 90th percentile of the beam-wise
                         # range change to the last scan is below this (m), the pose is held and
                         # the velocity zeroed; 0 = off (≈ 3σ of the range noise when used)
use_odometry: true       # when the log has wheel odometry (one nav_msgs/Odometry topic, or /tf
                         # odom → base_link), predict each scan with its motion instead of constant
                         # velocity; still only ICP's prior, so the scans correct slip and scale.
                         # A log without odometry is tracked as before
odometry_topic: null     # the nav_msgs/Odometry topic of that prior (null: the log's only one,
                         # else /tf odom → base_link); `lasermap run --odometry-topic T` sets it

# --- submaps and loop closure (pose graph, Levenberg-Marquardt)
submap_scans: 100        # scans per submap; each scan goes into the two youngest submaps
loop_closure: true       # search, verify and close loops between non-consecutive submaps
loop_search_radius: 5.0  # candidate submap centres within this distance, m
loop_search_growth: 0.05 # plus this fraction of the distance walked so far (drift grows)
loop_min_separation: 3   # fewest submaps between the two ends of a loop
loop_min_inlier_ratio: 0.7 # inlier vote (of the overlapping points) to accept a loop
loop_min_inliers: 100    # fewest inlier points of an accepted loop
loop_voxel: 0.05         # voxel size of a submap's point cloud, m
odometry_sigma_xy: 0.02  # σ of a tracked submap-to-submap edge, m
odometry_sigma_yaw_deg: 0.2 # its yaw σ, deg
loop_sigma_xy: 0.03      # σ of a loop edge, m (its information keeps the registration's own shape:
                         # a corridor's axis stays weak)
loop_sigma_yaw_deg: 0.3  # its yaw σ, deg (a cap on the yaw information)
seed: 0                  # seed of the RANSAC draws

# --- failure: the run's verdict (Slam2dResult.verdict; the command fails with it)
max_unmatched_share: 0.05 # more than this share of the scans stayed unmatched: the run failed
lost_min_scans: 5         # the log ends in an unmatched stretch this long (scans): track lost

# --- report: weakly observed stretches (the corridor case; no effect on the tracking)
weak_returns: 10.0       # a scan whose least observed direction is constrained by fewer than
                         # about this many returns (smallest eigenvalue of the registration's JᵀJ)
                         # is weakly observed: along that direction (a corridor's axis) the pose
                         # rests mostly on the prediction
weak_warning_s: 1.0      # stretches of weakly observed scans at least this long are listed in the
                         # report and warned about (the map may be stretched or shortened there)

# --- output map (map_2d.pgm/.yaml, rebuilt from the corrected trajectory)
map_resolution: 0.05     # occupancy cell size, m
map_scan_stride: 2       # the rays of every n-th scan carve free space
map_occupied_ratio: 0.4  # hits / (hits + misses) above this → occupied (as export-map's maps)
allow_partial: false  # true: keep a run that lost track (warned) instead of failing the stage
map_no_return_free: null  # a no-return carves free space up to this range, m; null: nothing (glass, black surfaces)
