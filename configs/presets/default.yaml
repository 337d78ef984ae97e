# default: the embedded dataset that `make all` renders when no DATASET is given
# (about 40 frames at half resolution, < 3 minutes with two workers).
name: default
seed: 7  # a drive with a 90-degree turn (yaw rate ~0.3 rad/s) and accelerations inside the 40 frames
frames: 40
camera: {width: 972, height: 1296, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
city: {n_x: 5, n_y: 5}
drive: {length_m: 110.0, min_turns: 1, max_turns: 1, turn_prob: 0.4}
