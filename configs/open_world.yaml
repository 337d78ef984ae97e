# Open-world validation protocol on renders (rspose.validation.open_world; `make validate-open-world`).
#
# Written on 2026-12-24 before any trial of round 1 ran. Three drives of the diag_long preset (48
# frames, ~14 s, two turns, 24 queries), one per route seed (21 is the preset's own street), two
# controls each. Sizes come from the controls' own mdb (the least-determined direction of a vector),
# or the published diag_long floor for an effect without an analytic mdb (ins_noise). The effects
# left out and why: angular_velocity, acceleration and motion_blur (published floors above or at the
# top of their realistic range on diag_long), image_noise, timestamp_jitter and mount_vibration (no
# floor measured and no analytic mdb), rs_direction (a code, no magnitude).
seed: 1
preset: diag_long
route_seeds: [21, 301, 302]
controls_per_drive: 2
singles: 12
pairs: 12
out_of_catalogue: 6
effects: [readout_time_error, lens_distortion, ins_time_offset, lever_arm, boresight, focal_error,
          principal_point, k2, tangential, aspect, ins_clock_drift, ins_noise]
# The realistic maximum per effect (renderer units), the largest error a user's rig could plausibly
# carry: the catalogue's realistic ranges' tops (docs/rendering.md#effects).
realistic_max:
  readout_time_error: 0.3      # relative
  lens_distortion: 0.15        # k1
  ins_time_offset: 0.05        # s
  lever_arm: 0.2               # m
  boresight: 0.02              # rad
  focal_error: 0.05            # relative
  principal_point: 20.0        # px
  k2: 0.1
  tangential: 0.003            # |(p1, p2)|
  aspect: 0.01                 # fy / fx - 1
  ins_clock_drift: 0.01        # relative rate
  ins_noise: 0.2               # m
floors: configs/detection_floors/diag_long.csv
out_of_catalogue_ranges:
  nonlinear_line_timing: [0.2, 0.6]    # |M|, sign random: the middle scanline off by M T / 4 (3.6-10.8 ms)
  moving_cars: [2, 6]                  # cars in the oncoming lane
low_multiple: 0.5
high_multiple: 4.0
bound_fraction: 0.8
pair_correlation_limit: 0.7     # the diagnosis's ambiguity_correlation
named_at_mdb_multiple: 2.0
change_tolerance: 0.25
confident_share: 0.5
