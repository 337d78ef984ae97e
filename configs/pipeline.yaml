# rspose Streetview pipeline (paper Section IV-B). Each section is one stage;
# changing a value reruns that stage and the stages downstream of it only.
# Transforms are target_from_source; quaternions scalar-first (qw, qx, qy, qz).
seed: 0

features:                  # pycolmap SIFT (CPU)
  max_num_features: 8192
  first_octave: auto       # -1 (upsample) for images up to 0.6 Mpx, 0 above (full-resolution speed)
  peak_threshold: 0.006666666666666667
  max_image_size: 4096     # never downscale (keypoints stay in full-resolution pixels)

map:
  pairs:                   # image pairs chosen from the GPS/INS poses of the even frames
    max_pairs_per_frame: 4
    max_distance_m: 30.0
    max_view_angle_deg: 60.0
  matching:
    ratio: 0.8
    mutual: true
  verification:
    fundamental_px: 4.0    # OpenCV USAC F on undistorted points; loose, a rolling shutter bends epipolar lines
    known_pose_px: 2.0     # Sampson distance with the GPS/INS poses of each match's two scanlines; 0 = off
    min_inliers: 15        # a pair with fewer verified matches contributes nothing
  triangulation:
    pose: scanline         # scanline: GPS/INS pose of each observation's own scanline; image: one pose per image
    image_pose_s: 0.0      # for pose: image, seconds after the first row
    max_reproj_px: 1.0     # paper: points with reprojection error > 1 px are discarded
    min_angle_deg: 1.0
    min_track_length: 2
  retrieval:               # VLAD vectors of the map frames, for appearance retrieval in `match`
    n_words: 64
    max_samples: 100000

match:                     # query (odd) frames against the map; no GT, no temporal neighbours
  ratio: 0.7
  mutual: false
  retrieval_top_k: 10               # map frames searched per query, chosen by appearance only ...
  retrieval_min_descriptors: 50000  # ... when the map has more observations than this (else the whole map)

localize:
  methods: [rs, rs_refined, gs_refined]
  min_matches: 20          # paper: fewer than 20 matches -> status too_few_matches
  localizer:               # passed to rspose.localize.localize_frame (its defaults otherwise)
    threshold_px: 2.0      # RANSAC inlier threshold, raw pixels

evaluate:
  n_scanlines: 0           # scanlines averaged in Eq. 10/11; 0 = every scanline
  motion_check_samples: 33 # scanlines sampled for the Figure-2 motion-model check

report:
  hist_bins: 20
  rot_hist_max_rad: 0.002  # last histogram bin is open to infinity (paper Figure 6)
  trans_hist_max_m: 0.05
  speed_hist_max_kmh: 5.0
  example_method: rs_refined
