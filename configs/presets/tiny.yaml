# tiny: about 12 small frames for the tests (< 30 s with two workers).
name: tiny
seed: 11
frames: 12
camera: {width: 480, height: 640, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
city: {n_x: 4, n_y: 4}
drive: {length_m: 40.0, min_turns: 0, max_turns: 1, turn_prob: 0.2}
