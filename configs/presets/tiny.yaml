# tiny: 12 small frames for the tests (< 30 s with two workers). The car drives
# slowly (~10 km/h, the bottom of the 10-40 km/h range) so that consecutive
# even frames (0.5 s apart) overlap enough for >= 1500 ground-truth-consistent
# SIFT matches at 480x640; at ~30 km/h the same scene gives ~800.
name: tiny
seed: 11
frames: 12
camera: {width: 480, height: 640, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
city: {n_x: 4, n_y: 4, ground_mix: 0.35}  # second photograph on the ground: +7% GT-consistent matches
drive: {length_m: 14.0, min_turns: 0, max_turns: 1, turn_prob: 0.2}
