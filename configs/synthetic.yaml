# Synthetic study (paper Section IV-A, Figures 3-5), issue 3.
#   make synthetic        -> reports/synthetic/   (this file as is)
#   make synthetic-quick  -> build/synthetic_quick/ (the `quick:` overrides below)
# Changing anything under `protocol`, `methods`, `bound` or `sweeps` starts a new
# work directory (results are cached per chunk, keyed by a hash of those sections).
seed: 0
trials: 1000                 # trials per sweep point (paper: median over 1000 trials)
block_size: 25               # trials per work chunk (the unit of resuming and of parallel work)

protocol:
  image_size_px: 1000        # square image, SIMPLE_PINHOLE, principal point at the centre
  focal_px: 1000.0
  readout_s: 0.072
  n_points: 1000
  depth_m: [10.0, 30.0]      # uniform depth along the ray: average depth 20 m
  outlier_ratio: 0.0         # the paper adds no outliers in IV-A
  pose_translation_m: [0.0, 1.0]     # camera centre uniform in this range per axis (t = -R C)
  pose_rotation_rad: [-0.01, 0.01]   # rotation vector uniform in this range per axis
  angular_direction: random  # Fig. 5: direction of w uniform on the sphere (the paper does not say)
  # horizontal shutter = horizontal scanlines (rows) read top to bottom;
  # vertical shutter = vertical scanlines (columns) read left to right.
  shutters: {horizontal: top_to_bottom, vertical: left_to_right}
  # Sideways = along the camera x axis, forward = along the optical (z) axis; v in the camera frame.
  motions: {sideways: [1.0, 0.0, 0.0], forward: [0.0, 0.0, 1.0]}
  # Column order of the figures, as in the paper: sideways first, then forward.
  settings:
    - [horizontal, sideways]
    - [vertical, sideways]
    - [horizontal, forward]
    - [vertical, forward]

methods:
  # RANSAC inlier threshold: the 99 % quantile of the 2-D Gaussian residual norm,
  # sqrt(chi2_2(0.99)) = 3.035 sigma, never below min_px (for 0 px noise).
  threshold_sigma_multiple: 3.035
  threshold_min_px: 1.0
  confidence: 0.999          # both RANSACs, adaptive stopping
  max_iterations: 1000       # hard cap on minimal samples, the same for the 5-point RS and the P3P RANSAC
  rs_lo_rounds: 3            # local optimisation of the RS RANSAC (core default)
  refine_loss: linear        # paper Eq. 8: plain least squares on the RANSAC inliers
  refine_max_evaluations: 100

bound:
  draws_per_trial: 1         # parameter-error draws from N(0, CRB) per trial (pooled for the median)

sweeps:
  fig3:                      # translational velocity, w = 0, 0.5 px
    param: speed_mps
    values: [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
    fixed: {noise_px: 0.5, angular_rad_s: 0.0}
  fig4:                      # pixel noise, 6.9 m/s, w = 0
    param: noise_px
    values: [0.0, 0.5, 1.0, 1.5, 2.0]
    fixed: {speed_mps: 6.9, angular_rad_s: 0.0}
  fig5:                      # angular velocity, 6.9 m/s, 0.5 px
    param: angular_rad_s
    values: [0.0, 0.55, 1.1, 1.65, 2.2, 2.75, 3.3]
    fixed: {speed_mps: 6.9, noise_px: 0.5}

claims:
  flat_max_ratio: 1.5        # "flat": every median over the speed sweep <= 1.5 x the median at 0 m/s
  grow_min_ratio: 2.0        # "grows": the median at the top speed >= 2 x the median at 0 m/s
  best_tolerance: 1.05       # "most accurate": <= 1.05 x the best other method (1000-trial medians ~ +-4 %)
  best_range_rad_s: [0.0, 2.2]
  inlier_drop_min: 0.70      # GS RANSAC inlier count at the top speed below (1 - 0.70) x its count at 0 m/s
  inlier_drop_speed_mps: 12.0

quick:                       # make synthetic-quick (part of make test)
  trials: 2
  block_size: 2
  bound: {draws_per_trial: 10}
