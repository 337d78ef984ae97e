# Open-world validation protocol, ROUND 2 (rspose.validation.open_world;
# `python scripts/validate_open_world.py --protocol configs/open_world_round2.yaml --out
# reports/diagnosis_validation/open_world/round2`). Written on 2026-12-24 after round 1's results and
# before any trial of round 2: round 1's protocol (configs/open_world.yaml) is kept as it ran.
# What changed, and why:
# * pair_low_multiple 2.0: round 1 drew a pair's magnitudes from 0.5x their size, so only 1 of its 12
#   pairs had both effects at >= 2x and the pair target could not be read; effects that cannot reach
#   2x within the search bound on a drive (the lever arm here) are left out of the pairs and listed in
#   skipped.csv;
# * new streets (route seeds 303-305) and seed 2: fresh drives, controls and noise, so the round tests
#   the diagnosis and its mdb on data none of round 1's readings were chosen on.
# The diagnosis and the scoring are what round 1's re-scoring used; no threshold of the diagnosis was tuned on
# round 1 (the residual pointer's 1.5x level was chosen on its controls: round 2 is its first test).
seed: 2
preset: diag_long
route_seeds: [303, 304, 305]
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
pair_low_multiple: 2.0
high_multiple: 4.0
bound_fraction: 0.8
pair_correlation_limit: 0.7     # the diagnosis's ambiguity_correlation
named_at_mdb_multiple: 2.0
change_tolerance: 0.25
confident_share: 0.5
