# Open-world validation protocol, ROUND 3 (rspose.validation.open_world;
# `python scripts/validate_open_world.py --protocol configs/open_world_round3.yaml --out
# reports/diagnosis_validation/open_world/round3`). Written on 2026-12-24 after round 2's results
# and before any trial of round 3; rounds 1 and 2 are kept as they ran.
# What changed, and why:
# * the diagnosis: a joint model may start under a noise or per-frame verdict, from the confirmed
#   cross-fitted fit of largest held-out gain when that gain is >= joint_under_noise_min_gain (0.1,
#   chosen on rounds 1-2's four noise verdicts); round 3 is its first test. The scoring is round
#   2's. The pipeline under the diagnosis changed since round 2 (the map's phantom filter and a
#   car's attitude check, docs/sideways.md sections 5-6), so the round also re-tests the rest;
# * pairs: 18 (round 2: 12), so that more pairs can meet a noise verdict;
# * new streets (route seeds 306-308) and seed 3: fresh drives, controls and noise.
seed: 3
preset: diag_long
route_seeds: [306, 307, 308]
controls_per_drive: 2
singles: 12
pairs: 18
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
