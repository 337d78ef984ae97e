# diag_long: the diag preset with twice the frames (48 frames, ~14 s, ~80 m with a turn; 24 map
# frames and 24 queries, so 12 held-out queries). For effects the 6 s diag drive cannot show
# (docs/diagnosis_validation.md): scripts/validate_diagnosis.py --preset diag_long. A trial takes
# about twice as long.
name: diag_long
seed: 21
frames: 48
camera: {width: 480, height: 640, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
city: {n_x: 5, n_y: 5}
drive: {length_m: 110.0, min_turns: 2, max_turns: 2, turn_prob: 0.5}
