"""How many of a query frame's 2D-3D matches the ground truth explains: the ceiling of any estimator.

For a dataset with ground truth (a render, or GPS/INS trusted as truth) and the match stage's output,
:func:`true_match_counts` gives, per query frame, its matches and those within ``threshold_px`` of the
projection at the true pose under the full rolling-shutter model (:func:`rspose.reselect.full_model_inliers`,
the inlier rule of the localiser). A frame whose true matches are fewer than ``min_inliers`` cannot be
localised correctly from its matches by any estimator: its failure lies in the map or the matching,
not in the solver. The share of frames at or above it is the ceiling of "within 5 mrad" at this matching.
Evaluation only: it reads the ground truth, so nothing that estimates may call it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .reselect import full_model_inliers
from .stages import artifacts as art


def true_match_counts(ds, match_dir: str | Path, threshold_px: float, min_inliers: int) -> pd.DataFrame:
    """One row per query frame of ``matches.csv``: ``frame_id``, ``n_matches``, ``n_true`` (matches the
    ground truth explains within ``threshold_px``) and ``localisable`` (``n_true >= min_inliers``)."""
    match_dir = Path(match_dir)
    table = art.read_matches_table(match_dir)
    rows = []
    for fid, st in zip(table.frame_id.astype(int), table.status):
        n = n_true = 0
        if st == "ok":
            m = art.load_matches(match_dir, fid)
            n = len(m["kp"])
            if n:
                inl = full_model_inliers(ds.gt_rspose(fid), m["x_norm"], m["X"], m["s"],
                                         threshold_px / ds.camera.focal_px)
                n_true = int(np.count_nonzero(inl))
        rows.append({"frame_id": fid, "n_matches": n, "n_true": n_true, "localisable": n_true >= min_inliers})
    return pd.DataFrame(rows)
