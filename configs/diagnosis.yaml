# Sim-to-real diagnosis (make diagnose). See src/rspose/diagnosis/diagnose.py for the method.
nominal_noise_px: 0.23         # keypoint noise of the twin (pycolmap SIFT on clean renders; a detector property)
nominal_noise_dof: 3            # its Student-t degrees of freedom: SIFT errors are heavy-tailed (twin.py; calibrated on clean renders)
# The unstable-feature twin (twin.nominal_twin_world), off: a share of the tracks with every view off by a
# Gaussian. Measured with 0.19 / 0.06 / 0.7 in reports/diagnosis_validation/unstable_twin_check/.
nominal_core_noise_px: null     # the core noise of the nominal twin (null: nominal_noise_px)
nominal_unstable_share: 0.0
nominal_unstable_px: 0.0
# Keypoint noise (px per axis) added by g grey levels of extra sensor noise: f(g) = k (g/10)^p, measured
# through the pipeline with the fit's own statistic on twelve diag drives (seeds 501-512, g = 0-30):
# make measure-detector-noise (scripts/measure_detector_noise.py --through-pipeline ... --levels 0 5 10 18 30)
image_noise_px_at_10_grey: 0.305  # k
image_noise_exponent: 0.341       # p
image_noise_calibration_log_sd: 0.096  # sd of log f about the law between those drives (widens the interval)
# Keypoint noise of an image sheared by a rolling-shutter shake (the angular_velocity forward model):
# k_w shear / (shear + s_w) px per axis, shear = f |rotational image velocity of the extra rate| T / n_lines.
# Measured on paired renders (make measure-shake-warp: diag seeds 9301-9302, 0.1-0.9 rad/s); 0 turns it off.
shake_warp_px: 0.103             # k_w
shake_warp_half_shear: 0.0088    # s_w
# Keypoint noise of a motion-blurred image (the motion_blur forward model, rspose.diagnosis.blur): a feature
# smeared over L = |image velocity| x exposure px is off by k_b max(L - L_0, 0) px along the image motion and
# r_b times that across it. Measured on paired renders (make measure-blur-response: diag seeds 9401-9402,
# exposures 3-10 ms); a box blur of length L would have a standard deviation of 0.289 L.
blur_noise_slope: 0.056          # k_b
blur_noise_onset_px: 0.84        # L_0
blur_across_ratio: 0.49          # r_b
motion_window_s: 0.1           # the twin's constant-velocity motion: INS rates over +-window around mid-readout
nominal_curvature_window_s: 0.1  # > 0: its rotation also bends over the readout as the GPS/INS records (a quadratic over +-window)
loss_scale_px: 1.0             # Cauchy scale of the consistency fit
n_twin_seeds: 3                # twin runs of the nominal world (noise floor = their spread)
pooled_twin: true              # true: the held-out gap against all of them pooled, its floor and perfect-twin gap by leaving one out
z_threshold: 3.0               # a stage has a gap when distance / floor >= this
gap_factor: 2.0                # the gap is real when the held-out gap >= gap_factor x its noise floor
residual_gap_factor: 3.0       # the residual component is real when the refined residuals are worse than the twin's by >= this x their floor
residual_component: not_with_consistency_alone  # it counts with the others, but not when consistency is the only other real component (noise cannot make a consistency gap); or always, or fallback (only when no other is real)
min_explained: 0.5             # an effect must explain >= this share of the gap to be the verdict
ambiguity_margin: 0.15         # effects within this share of the best are candidates for 'ambiguous'
ambiguity_correlation: 0.7
ambiguity_tie_break: consistency  # the verdict within an ambiguous set of confirmed geometric fits: the largest held-out consistency gain (consistency), or the largest explained share (explained)
seed: 0
z_consistency: 3.0             # a geometric fit is confirmed when its held-out frame t >= this ...
min_consistency_gain: 0.01     # ... and it lowers the held-out robust cost by >= this share
cross_fit: true                # ... both ways: each half's fit tested on the other half, frames pooled (fit.fit_all)
bootstrap_replicates: 2        # twin runs at a confirmed scalar fit that measure its attenuation (bias.py)
ins_noise_bootstrap_replicates: 8  # synthesised runs, each with its own GPS/INS error, that measure the ins_noise attenuation
                                   #   (8, not 4: the response's median is half as noisy; README, "Bias correction")
ins_noise_response: piecewise     # its model of the response g(sigma): through the medians (quadratic: g^2 = A sigma^2 + C, tried in round 16, not adopted)
bootstrap_noise_dof: .inf      # their keypoint noise: Gaussian (reproduces the measured attenuation; t3 does not, see bias.py)
# Calibrated on the 48 geometric trials of protocol rounds 1-3 with scripts/calibrate_intervals.py (README,
# "Interval coverage"); protocol round 5 is their fresh test. Recalibrated on the 165 geometric and noise trials of
# rounds 5-11 (calibrate_intervals.py --kinds geometric noise), the factors and a 1 % term did no better on the 72
# trials of rounds 14-16 (61 within 25 % with either, 64 covered against 63), so these stay (ROUNDS.md).
residual_attenuation:          # fit / truth that the bootstrap leaves, per effect: reported magnitude = fit / this
  angular_velocity: 0.9603     #   (the shake read off the GPS/INS: 10 rendered diag trials, 0.956-0.965 each)
  boresight: 0.9201
  focal_error: 0.9689
  ins_time_offset: 0.9888
  lens_distortion: 1.0090
  readout_time_error: 0.9668
systematic_rel:                # relative systematic sd added to the 90 % intervals, per effect kind (systematic.py):
  geometric: 0.0175            #   with the factors above, the value nearest 90 % coverage on rounds 1-3
  per_frame: 0.04
# Reporting floors: a fitted magnitude below its floor is not a candidate for the verdict
# (set from control runs: the largest magnitude a clean run fits, with a margin; see README).
min_magnitude:
  angular_velocity: 0.08       # rad/s
  acceleration: 0.5            # m/s^2
  ins_noise: 0.015             # m
  motion_blur: 0.012           # s
  image_noise: 3.0             # grey levels
