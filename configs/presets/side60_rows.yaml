# side60_rows: a mapping car filming sideways (issue 29): the camera turned 60 degrees right,
# towards the facades on the right-hand side of the street (6.5-10.5 m from the lane), readout along the
# rows (top_to_bottom), 25-50 km/h, full resolution 1944x2592 portrait like a-e, 72 ms readout,
# 4 Hz, INS at 100 Hz; an L-shaped street (at most one turn, radius 20 m).
name: side60-rows
seed: 260
frames: 118
camera: {width: 1944, height: 2592, hfov_deg: 55.0, k1: -0.02, readout_time_s: 0.072, direction: top_to_bottom}
rig: {yaw_deg: 60.0, pitch_deg: 4.0}
city: {n_x: 7, n_y: 7}
drive: {length_m: 300.0, duration_s: 29.0, v_min_kmh: 25.0, v_max_kmh: 50.0, min_turns: 0, max_turns: 1, turn_prob: 0.3, turn_radius: 20.0, accel: 2.0, decel: 2.5}
