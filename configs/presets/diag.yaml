# diag: small datasets for the validation of the sim-to-real diagnosis (make validate-diagnosis):
# 24 frames at 480x640, ~30 km/h with one 90-degree turn, so that rolling-shutter and
# calibration effects leave a trace in a few seconds of driving.
name: diag
seed: 21
frames: 24
camera: {width: 480, height: 640, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
city: {n_x: 4, n_y: 4}
drive: {length_m: 55.0, min_turns: 1, max_turns: 1, turn_prob: 0.5}
