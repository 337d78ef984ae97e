# preset d: shaped like a sequence of the paper's Table I (170 frames, ~400 m),
# full resolution 1944x2592 portrait, 72 ms readout, 4 Hz, INS at 100 Hz.
name: seq-d
seed: 404
frames: 170
camera: {width: 1944, height: 2592, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
rig: {yaw_deg: 25.0, pitch_deg: 4.0}
city: {n_x: 7, n_y: 7}
drive: {length_m: 400.0, min_turns: 1, max_turns: 1, turn_prob: 0.3, turn_radius: 14.0, accel: 2.0, decel: 2.5}
