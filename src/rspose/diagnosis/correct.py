"""The real errors after re-running the estimator with a fitted effect corrected.

For an effect the estimator can correct (a calibration or timing error of the declared model,
:data:`CORRECTABLE`), the corrected model is the GPS/INS world with the fitted effect applied
(:func:`.twin.ins_world`, ``EffectModel.apply``): its *true* camera and motion are what the
declared ones should have been. The real observations are then run through the same stages
again under that model:

1. map: the real map's observations, re-triangulated with the corrected camera (undistortion,
   scanline times) and the corrected GPS/INS poses (lever arm, boresight, time offset);
2. localize: every query frame's real keypoints and matches (outliers included), localised by
   every method with the corrected camera;
3. evaluate: the estimates scored against the corrected GPS/INS motion (the ground truth is
   corrected too), with the evaluate stage's errors (Eq. 10, 11 and the speed).

With no correction (``theta = 0``) these are the pipeline's own map, localisation and
evaluation, on the observations the pipeline kept, so the diagnosis reports both and the
difference is the correction's alone. Noise effects and per-frame motion are not corrections
of the model and have no corrected re-run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..localize import localize_frame
from .registry import CATALOGUE
from .rundata import METHODS, RunData
from .twin import TwinWorld, ins_world
from .twin_run import pose_errors, speed_of, triangulate_tracks

CORRECTABLE = ("readout_time_error", "lens_distortion", "ins_time_offset", "lever_arm", "boresight",
               "focal_error", "rs_direction", "principal_point", "k2", "tangential", "aspect", "ins_clock_drift")
ERROR_QUANTITIES = ("dtheta_rad", "dt_m", "speed_err_kmh")


def corrected_world(run: RunData, name: str | None, theta) -> TwinWorld:
    """The GPS/INS world with effect ``name`` at ``theta`` applied (None: the model as declared)."""
    base = ins_world(run.dataset, 0.0)
    if name is None:
        return base
    if name not in CORRECTABLE:
        raise ValueError(f"{name} is not a correction of the declared model; correctable: {CORRECTABLE}")
    return CATALOGUE[name].apply(base, np.atleast_1d(np.asarray(theta, float)), run.dataset,
                                 np.random.default_rng(0))


def rerun(run: RunData, world: TwinWorld, frames: list[int], map_cfg: dict | None = None,
          n_scanlines: int = 64) -> pd.DataFrame:
    """One row per frame and method (``frame_id, method, status, n_inliers, dtheta_rad, dt_m,
    speed_err_kmh``): the real observations re-run through the map, localize and evaluate
    stages under ``world`` (its true camera and motion taken as the corrected model)."""
    cam = world.true_camera
    tri, new_id = triangulate_tracks(run.obs_point, run.obs_frame, run.obs_xy, cam, world.true_motion,
                                     len(run.xyz), map_cfg or {})
    s_eval = cam.scanline_times(n_scanlines) if cam.readout_time_s > 0 else np.zeros(1)
    rows = []
    for f in frames:
        q = run.queries[f]
        keep = (new_id[q.point] >= 0) if len(q.point) else np.zeros(0, bool)
        qxy = q.xy[keep]
        X = tri.xyz[new_id[q.point[keep]]] if keep.any() else np.zeros((0, 3))
        motion = world.true_motion[f]
        R_gt, t_gt = motion.cam_from_world(s_eval)
        speed_gt = speed_of(motion, 0.5 * cam.readout_time_s)
        for m in METHODS:
            r = localize_frame(m, cam.undistort(qxy), X, cam.time_of_pixel(qxy), cam, run.localize_cfg, seed=f,
                               vehicle=run.vehicle, attitude=run.attitude)
            rows.append({"frame_id": f, "method": m, "status": r.status, "n_inliers": r.n_inliers,
                         **pose_errors(r.pose, cam, R_gt, t_gt, s_eval, speed_gt)})
    return pd.DataFrame(rows)


def median_errors(table: pd.DataFrame, method: str = "rs_refined") -> dict:
    """Median of each error quantity of ``method`` over the frames it localised (None if none)."""
    t = table[table.method == method]
    out = {}
    for q in ERROR_QUANTITIES:
        v = t[q].to_numpy(float)
        v = v[np.isfinite(v)]
        out[q] = float(np.median(v)) if len(v) else None
    out["n_localised"] = int((t.status == "ok").sum())
    out["n_frames"] = int(len(t))
    return out


def corrected_errors(run: RunData, name: str, theta, frames: list[int], map_cfg: dict | None = None,
                     declared: dict | None = None) -> dict:
    """The held-out real errors before (the model as declared, ``declared`` if already computed)
    and after correcting ``name`` at ``theta``, both re-run the same way (:func:`rerun`)."""
    before = declared or median_errors(rerun(run, corrected_world(run, None, None), frames, map_cfg))
    after = median_errors(rerun(run, corrected_world(run, name, theta), frames, map_cfg))
    return {"effect": name, "theta": [float(x) for x in np.atleast_1d(theta)], "before": before, "after": after}
