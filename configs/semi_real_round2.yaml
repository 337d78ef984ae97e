# Semi-real validation protocol, ROUND 2 (rspose.validation.semi_real;
# `python scripts/validate_semi_real.py --protocol configs/semi_real_round2.yaml
#  --out reports/diagnosis_validation/semi_real/round2`). Written on 2026-12-24 after round 1's
# results (docs/diagnosis_validation.md#semi-real-round-1-results) and before any copy of round 2;
# round 1's protocol (configs/semi_real.yaml) is kept as it ran. What changed, and why:
# * trim_frames 2: round 1's trim of 1 frame (100 ms at 10 Hz) left INS offsets of 3x and 4x the
#   mdb (108, 144 ms) outside the INS rows: 4 of its 40 copies were not datasets;
# * INS offsets at 0.5x-2.5x the original's mdb (round 1 measured 36 ms at trim 1, so 2.5x is
#   ~90 ms, inside the offset's 100 ms search bound), and the pairs' offsets at 2x at most;
# * seed 2: new neutral names.
# Checked before any copy ran (`--only` with no index: the original diagnosed in 113 s and the plan
# written): the 2-frame-trimmed original's INS offset mdb is 39.5 ms (boresight 0.99 / 1.45 / 51 mrad
# per axis), so 2.5x is 98.7 ms, just inside the bound, and all 40 copies are datasets.
# Not changed: the diagnosis. The INS offset at 2x its mdb was named image noise in round 1 (a noise
# verdict is taken whenever it explains most of the gap, even beside a confirmed geometric fit); that
# is not fixed, so this round measures whether it recurs. The cross-talk is now also read from the
# joint model's conditional fits (theta_folds), which round 1's reports lacked.
seed: 2
trim_frames: 2
change_tolerance: 0.25
named_at_mdb_multiple: 2.0
singles:
  - effect: boresight
    axis: 0
    mdb_multiples: [0.5, -1.0, 2.0, -4.0, 8.0]
  - effect: boresight
    axis: 1
    mdb_multiples: [-0.5, 1.0, -2.0, 4.0, -8.0]
  - effect: ins_time_offset
    mdb_multiples: [0.5, -1.0, 1.5, -2.0, 2.5]
  - effect: boresight          # roll: mdb ~47 mrad, above the 40 mrad search bound
    axis: 2
    values: [0.0025, -0.005, 0.01, -0.02, 0.03]
  - effect: principal_point    # cx, px
    axis: 0
    values: [2.0, -5.0, 10.0, -20.0, 30.0]
  - effect: focal_error        # the original's fit sits at its +10 % bound: only negative injections can move it
    values: [-0.005, -0.01, -0.02, -0.03, -0.05]
  - effect: lever_arm          # y only: the original's x and z fits sit at the +-0.4 m bound
    axis: 1
    values: [0.02, -0.05, 0.1, -0.2, 0.3]
pairs:
  - [{effect: boresight, axis: 0, mdb_multiple: 4.0}, {effect: ins_time_offset, mdb_multiple: 2.0}]
  - [{effect: boresight, axis: 1, mdb_multiple: -4.0}, {effect: ins_time_offset, mdb_multiple: -1.5}]
  - [{effect: boresight, axis: 1, mdb_multiple: 8.0}, {effect: focal_error, value: -0.03}]
  - [{effect: ins_time_offset, mdb_multiple: 2.0}, {effect: principal_point, axis: 0, value: 10.0}]
  - [{effect: boresight, axis: 0, mdb_multiple: -2.0}, {effect: lever_arm, axis: 1, value: 0.1}]
