"""Two diagnostics that explain where the study's curves sit relative to the accuracy limit.

Both re-create trials of the study exactly (same seeds, :func:`.protocol.trial_seed`).

* :func:`known_w_bound`: the limit when ``w`` is known (9 parameters R, t, v):
  ``CRB_9 = (F_{9x9})^{-1}``, the leading block of the Fisher information.
  RS (no refinement) assumes ``w = 0``, which is exact in Figures 3 and 4, so
  it is bounded by ``CRB_9``, not by the 12-parameter limit, and may lie below
  the latter.
* :func:`reselect_refinement`: RS + refinement as in the paper (refined on the
  linear-model RANSAC inliers) against the same refinement followed by inlier
  re-selection under the full model (same threshold) and re-refinement, until
  the inlier set no longer changes (at most ``rounds``). With ``w != 0`` the
  linear-model inliers are a noise-selected subset whose errors lean towards
  ``w = 0``, which biases the paper's refinement. The same holds for the GS
  (P3P) inliers with ``v != 0`` (``method="gs"``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from ..metrics import scanline_errors
from ..gs import ransac_gs
from ..ransac import ransac_rs
from ..refine import refine_rs
from ..reselect import reselect_refine
from ..simulate import make_correspondences
from .crb import bound_errors, fisher_information
from .protocol import random_trial_pose, study_camera, sweep_points, threshold_px, trial_seed


def _trial_data(cfg: dict[str, Any], point, trial: int):
    P = cfg["protocol"]
    seed = trial_seed(cfg["seed"], point, trial)
    rng = np.random.default_rng(seed)
    cam = study_camera(P, point.shutter)
    gt = random_trial_pose(rng, P, point)
    c = make_correspondences(rng, cam, gt, int(P["n_points"]), depth=tuple(P["depth_m"]),
                             noise_px=point.noise_px, outlier_ratio=float(P["outlier_ratio"]))
    return seed, cam, gt, c


def _points(cfg, figure, values):
    return [p for p in sweep_points(cfg) if p.figure == figure and p.sweep_value in values]


def known_w_bound(cfg: dict[str, Any], figure: str, values: list[float], n_trials: int,
                  draws: int = 5) -> pd.DataFrame:
    """Median Eq. 10/11 limits with 12 parameters and with ``w`` known (9), per setting and value."""
    rows = []
    focal = float(cfg["protocol"]["focal_px"])
    for p in _points(cfg, figure, values):
        e12, e9 = [], []
        for trial in range(n_trials):
            seed, cam, gt, c = _trial_data(cfg, p, trial)
            F = fisher_information(gt, c.x, c.X, c.s, focal, p.noise_px)
            C12 = np.linalg.inv(F)
            C9 = np.zeros((12, 12))
            C9[:9, :9] = np.linalg.inv(F[:9, :9])
            s = cam.scanline_times()
            e12.append(bound_errors(np.random.default_rng([seed, 2]), gt, C12, s, draws))
            e9.append(bound_errors(np.random.default_rng([seed, 2]), gt, C9, s, draws))
        m12, m9 = np.median(np.concatenate(e12), 0), np.median(np.concatenate(e9), 0)
        rows.append({"diagnostic": "known_w_bound", "figure": figure, "setting": p.setting,
                     "sweep_value": p.sweep_value, "n_trials": n_trials, "bound12_rot_rad": m12[0],
                     "bound12_trans_m": m12[1], "bound9_rot_rad": m9[0], "bound9_trans_m": m9[1]})
    return pd.DataFrame(rows)


def reselect_refinement(cfg: dict[str, Any], values: list[float], n_trials: int, settings: list[str] | None = None,
                        rounds: int = 5, figure: str = "fig5", method: str = "rs") -> pd.DataFrame:
    """Medians of the paper's ``<method>`` + refinement and of the re-selecting variant (``method`` rs or gs)."""
    M = cfg["methods"]
    focal = float(cfg["protocol"]["focal_px"])
    rows = []
    if method not in ("rs", "gs"):
        raise ValueError("method must be 'rs' or 'gs'")
    for p in _points(cfg, figure, values):
        if settings and p.setting not in settings:
            continue
        paper, resel, n_inl = [], [], []
        for trial in range(n_trials):
            seed, cam, gt, c = _trial_data(cfg, p, trial)
            thr = threshold_px(M, p.noise_px)
            if method == "rs":
                rr = ransac_rs(c.x, c.X, c.s, threshold_px=thr, focal_px=focal, confidence=float(M["confidence"]),
                               max_iterations=int(M["max_iterations"]), seed=seed,
                               lo_rounds=int(M["rs_lo_rounds"]))
            else:
                rr = ransac_gs(c.x, c.X, threshold_px=thr, focal_px=focal, confidence=float(M["confidence"]),
                               max_iterations=int(M["max_iterations"]), seed=seed + 1)
            s = cam.scanline_times()
            R_gt, t_gt = gt.cam_from_world(s)
            if rr.pose is None:
                paper.append((np.inf, np.inf))
                resel.append((np.inf, np.inf))
                continue
            m = rr.inliers
            pose = refine_rs(rr.pose, c.x[m], c.X[m], c.s[m], focal_px=focal, loss=M["refine_loss"]).pose
            paper.append(scanline_errors(pose, R_gt, t_gt, s))
            res = reselect_refine(rr.pose, m, c.x, c.X, c.s, focal_px=focal, threshold_px=thr,
                                  max_rounds=rounds + 1, loss=M["refine_loss"])
            resel.append(scanline_errors(res.pose, R_gt, t_gt, s))
            n_inl.append((rr.n_inliers, int(res.inliers.sum())))
        a, b = np.median(paper, 0), np.median(resel, 0)
        ni = np.median(n_inl, 0) if n_inl else (np.nan, np.nan)
        rows.append({"diagnostic": f"reselect_refinement_{method}", "figure": figure, "setting": p.setting,
                     "sweep_value": p.sweep_value, "n_trials": n_trials, "paper_rot_rad": a[0], "paper_trans_m": a[1],
                     "reselect_rot_rad": b[0], "reselect_trans_m": b[1], "ransac_inliers": ni[0],
                     "reselect_inliers": ni[1]})
    return pd.DataFrame(rows)
