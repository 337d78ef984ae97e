# side_tiny: the small sideways preset of the tests (issue 29): the camera turned 90 degrees right towards
# the facades, rows read top to bottom, 640x480 landscape (f = 500 px), 8 frames at 25 km/h (the bottom of
# the sideways presets' 25-50 km/h: consecutive even frames, 0.5 s = 3.5 m apart, still overlap at 7-10 m).
name: side-tiny
seed: 31
frames: 8
camera: {width: 640, height: 480, hfov_deg: 65.2, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
rig: {yaw_deg: 90.0, pitch_deg: 4.0}
city: {n_x: 4, n_y: 4, ground_mix: 0.35}
drive: {length_m: 30.0, duration_s: 4.3, v_min_kmh: 25.0, v_max_kmh: 25.0, min_turns: 0, max_turns: 0}
