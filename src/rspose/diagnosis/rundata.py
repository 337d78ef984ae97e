"""The pipeline's outputs for one dataset, as the diagnosis reads them.

Everything comes from the stage folders of a finished pipeline run
(``build/<name>/{features,map,match,localize,evaluate}``, read through
:mod:`rspose.stages.artifacts`) and the dataset folder; nothing from a renderer's truth file.

* map observations: ``obs_point`` (N,), ``obs_frame`` (N,), ``obs_xy`` raw px (N,2);
  ``obs_scale`` (N,) the SIFT scale (px) of each observation's keypoint;
  map points ``xyz`` (P,3) ``point3D_in_world`` and their ``error_px`` (P,);
* per query frame: the 2D-3D matches (``xy`` raw px, ``point`` map index, the keypoint's
  SIFT ``scale`` px) and,
  per method, the inlier mask and the estimated :class:`~rspose.model.RSPose`
  (None when not localised);
* ``errors``: the evaluate stage's table (one row per query frame and method).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..attitude import Attitude
from ..dataset import Dataset
from ..localize import LocalizerOptions
from ..model import RSPose
from ..stages import artifacts as art
from ..stages.runtime import read_summary
from ..vehicle import VehicleMotion

METHODS = ("rs", "rs_refined", "gs_refined")


@dataclass
class QueryData:
    frame_id: int
    xy: np.ndarray
    point: np.ndarray
    inliers: dict[str, np.ndarray] = field(default_factory=dict)
    poses: dict[str, RSPose | None] = field(default_factory=dict)
    scale: np.ndarray | None = None   # (n,) SIFT scale of each match's keypoint, px (None: unknown)

    def inlier_union(self) -> np.ndarray:
        """(n,) bool: the matches that any method of :data:`METHODS` took as an inlier."""
        m = np.zeros(len(self.xy), bool)
        for meth in METHODS:
            m |= self.inliers.get(meth, np.zeros(len(self.xy), bool))
        return m


@dataclass
class RunData:
    dataset: Dataset
    xyz: np.ndarray
    error_px: np.ndarray
    obs_point: np.ndarray
    obs_frame: np.ndarray
    obs_xy: np.ndarray
    queries: dict[int, QueryData]
    errors: pd.DataFrame
    localize_cfg: dict
    obs_scale: np.ndarray | None = None   # (N,) SIFT scale of each map observation's keypoint (None: unknown)
    # The localiser's vehicle-motion constraint and attitude check as the run used them (None: not used):
    # the twin and the corrected runs localise with the same ones (localize summary.json).
    vehicle: VehicleMotion | None = None
    attitude: Attitude | None = None

    @property
    def query_ids(self) -> list[int]:
        return sorted(self.queries)


def load_run(ds: Dataset, stage_dirs: dict[str, Path], localize_cfg: LocalizerOptions | dict | None = None) -> RunData:
    """Read the map, match, localize and evaluate outputs of a finished run.

    ``localize_cfg``: the localizer options the run used (kept as a plain dict in ``RunData``).
    """
    if isinstance(localize_cfg, LocalizerOptions):
        from ..config import to_dict

        localize_cfg = to_dict(localize_cfg)
    m = art.load_map(stage_dirs["map"])
    obs_point, obs_frame, obs_kp = m["obs_point"], m["obs_frame"], m["obs_kp"]
    obs_xy = np.zeros((len(obs_point), 2))
    obs_scale = np.ones(len(obs_point))
    for f in np.unique(obs_frame):
        kp = art.load_keypoints(stage_dirs["features"], int(f))
        sel = obs_frame == f
        obs_xy[sel] = kp[obs_kp[sel], :2]
        obs_scale[sel] = kp[obs_kp[sel], 2]
    results = art.read_results(stage_dirs["localize"])
    queries: dict[int, QueryData] = {}
    for f in ds.query_frame_ids:
        f = int(f)
        if art.has_matches(stage_dirs["match"], f):
            z = art.load_matches(stage_dirs["match"], f)
            q = QueryData(f, np.asarray(z["xy"], float).reshape(-1, 2), np.asarray(z["point"], int))
            if "kp" in z and art.has_features(stage_dirs["features"], f):
                kq = art.load_keypoints(stage_dirs["features"], f)
                q.scale = np.asarray(kq[np.asarray(z["kp"], int), 2], float)
        else:
            q = QueryData(f, np.zeros((0, 2)), np.zeros(0, int))
        zi = art.load_inliers(stage_dirs["localize"], f)
        for meth in METHODS:
            q.inliers[meth] = zi[meth] if meth in zi else np.zeros(len(q.xy), bool)
            rows = results[(results.frame_id == f) & (results.method == meth)]
            q.poses[meth] = art.pose_from_row(rows.iloc[0]) if len(rows) else None
        queries[f] = q
    errors = art.read_errors(stage_dirs["evaluate"])
    vehicle, attitude = run_constraints(read_summary(stage_dirs["localize"]))
    return RunData(ds, np.asarray(m["xyz"], float), np.asarray(m["error_px"], float),
                   np.asarray(obs_point, int), np.asarray(obs_frame, int), obs_xy, queries, errors,
                   dict(localize_cfg or {}), obs_scale, vehicle, attitude)


def run_constraints(summary: dict) -> tuple[VehicleMotion | None, Attitude | None]:
    """The vehicle-motion constraint and the attitude check a localize stage ran with, from its
    ``summary.json`` (``vehicle_motion``, ``attitude``; absent or null: not used)."""
    return VehicleMotion.from_dict(summary.get("vehicle_motion")), Attitude.from_dict(summary.get("attitude"))
