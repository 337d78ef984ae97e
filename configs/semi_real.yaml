# Semi-real validation protocol (rspose.validation.semi_real; `make validate-semi-real`).
#
# Copies of a real dataset (default: kitti-seq1) whose declared calibration is off by known amounts;
# the images and GPS/INS stay real. Magnitudes are multiples of the ORIGINAL's mdb along one axis
# (mdb_multiples, signs alternate so the response is seen both ways) or values in the effect's unit
# where the mdb is out of reach. Written before round 1, with the original's mdb on kitti-seq1 from
# its diagnosis at 2aba8b8 (given the named boresight):
#   boresight per axis 0.94 / 1.36 / 47 mrad (roll about the optical axis least determined),
#   ins_time_offset 23 ms, focal_error 11.8 %, principal_point 67 / 156 px (indistinguishable from
#   a boresight on this straight drive), lever_arm 4.7 / 2.3 / 2.9 m.
# So only boresight pitch/yaw and the INS offset can be injected at >= 2x their mdb within the
# search bounds (twice the realistic maximum); the other series test the response and the
# cross-talk only, below their mdb, and are not scored for `named`.
seed: 1
trim_frames: 1               # kitti-seq1 at 10 Hz: INS offsets up to 100 ms keep its other 49 frames inside the INS range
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
    mdb_multiples: [0.5, -1.0, 2.0, -3.0, 4.0]
  - effect: boresight          # roll: mdb 47 mrad, above the 40 mrad search bound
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
  - [{effect: boresight, axis: 1, mdb_multiple: -4.0}, {effect: ins_time_offset, mdb_multiple: -3.0}]
  - [{effect: boresight, axis: 1, mdb_multiple: 8.0}, {effect: focal_error, value: -0.03}]
  - [{effect: ins_time_offset, mdb_multiple: 3.0}, {effect: principal_point, axis: 0, value: 10.0}]
  - [{effect: boresight, axis: 0, mdb_multiple: -2.0}, {effect: lever_arm, axis: 1, value: 0.1}]
