"""Running the twin through the pipeline's map and localisation (:func:`run_twin`, :func:`synthesize_run`).

A twin run (:func:`run_twin`) replaces every real observation of a map point
by its exact rolling-shutter projection through the world (plus noise), keeps
the real query matches that no method took as an inlier as they are (the same
outliers), then runs the *same* map triangulation and localisation as the
pipeline and scores the estimates against the reported motion exactly as the
evaluate stage does (Eq. 10, 11 and the speed).

"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..camera import RollingShutterCamera
from ..localize import localize_frame
from ..metrics import scanline_errors
from ..model import MPS_TO_KMH, RSPose
from ..config import to_dict
from ..sfm.triangulation import triangulate_filtered
from ..stages.config import TriangulationConfig
from .motion import FrameMotion
from .rundata import METHODS, QueryData, RunData
from .twin import TwinWorld
from .twin_noise import noisy_projection, track_offsets, unstable_tracks


def speed_of(motion: FrameMotion, s: float, h: float = 1e-3) -> float:
    """|dC/ds| of a motion's camera centre at time ``s`` (central difference)."""
    R, t = motion.cam_from_world(np.array([s - h, s + h]))
    C = -np.einsum("nji,nj->ni", R, t)
    return float(np.linalg.norm(C[1] - C[0]) / (2 * h))



def triangulate_map(run: RunData, world: TwinWorld, rng: np.random.Generator, map_cfg: dict,
                    shared: np.ndarray | None = None, unstable: np.ndarray | None = None):
    """Twin map: the real tracks re-observed through the world, triangulated with the reported motion
    (``shared``, ``unstable``: the track errors of :func:`track_offsets` and the unstable tracks of
    :func:`unstable_tracks`, per real point)."""
    cam = world.declared_camera
    xyz = run.xyz
    xy = np.full((len(run.obs_point), 2), np.nan)
    for f in np.unique(run.obs_frame):
        sel = np.flatnonzero(run.obs_frame == f)
        xy[sel] = noisy_projection(world, world.true_motion[int(f)], xyz[run.obs_point[sel]], rng,
                                    None if run.obs_scale is None else run.obs_scale[sel],
                                    None if shared is None else shared[run.obs_point[sel]],
                                    None if unstable is None else unstable[run.obs_point[sel]])
    idx = np.flatnonzero(cam.in_image(xy))
    tri, new_id = triangulate_tracks(run.obs_point[idx], run.obs_frame[idx], xy[idx], cam, world.reported_motion,
                                     len(xyz), map_cfg)
    return tri, new_id, xy, idx



def triangulate_tracks(point: np.ndarray, frame: np.ndarray, xy: np.ndarray, cam: RollingShutterCamera,
                       motion: dict[int, FrameMotion], n_points: int, map_cfg: dict):
    """The map stage's triangulation (``triangulate_filtered`` with the map config) of observations
    ``xy`` of real points ``point`` in frames ``frame``, through ``cam`` at the per-scanline poses of
    ``motion``. Returns ``(tri, new_id)``: new_id maps a real point index to its index in ``tri``
    (-1 where it was dropped). ``map_cfg`` may be partial: the rest are the pipeline's defaults."""
    tcfg = {**to_dict(TriangulationConfig()), **map_cfg}
    R = np.empty((len(xy), 3, 3))
    t = np.empty((len(xy), 3))
    s = cam.time_of_pixel(xy)
    for f in np.unique(frame):
        sel = frame == f
        R[sel], t[sel] = motion[int(f)].cam_from_world(s[sel])
    tri = triangulate_filtered(point, cam.undistort(xy), xy, R, t, cam,
                               max_reproj_px=float(tcfg["max_reproj_px"]),
                               min_angle_deg=float(tcfg["min_angle_deg"]),
                               min_track_length=int(tcfg["min_track_length"]))
    new_id = np.full(n_points, -1)
    sel = tri.obs_point >= 0
    new_id[point[sel]] = tri.obs_point[sel]
    return tri, new_id



def pose_errors(pose, cam: RollingShutterCamera, R_gt, t_gt, s_eval, speed_gt_mps: float) -> dict:
    """The evaluate stage's errors of an estimate against ground-truth poses at ``s_eval``: mean
    rotation angle, mean camera-centre distance (Eq. 10, 11) and the speed error (NaN for a global
    shutter); all NaN when there is no estimate."""
    if pose is None:
        return {"dtheta_rad": np.nan, "dt_m": np.nan, "speed_err_kmh": np.nan}
    dth, dt = scanline_errors(pose, R_gt, t_gt, s_eval)
    return {"dtheta_rad": dth, "dt_m": dt,
            "speed_err_kmh": abs(pose.speed_mps - speed_gt_mps) * MPS_TO_KMH if cam.readout_time_s > 0 else np.nan}



def localize_twin_frame(run: RunData, world: TwinWorld, f: int, X_map: np.ndarray, new_id: np.ndarray,
                        rng: np.random.Generator, cfg: dict, seed: int, n_scanlines: int = 64,
                        collect: list | None = None, synth: dict | None = None,
                        shared: np.ndarray | None = None, unstable: np.ndarray | None = None) -> list[dict]:
    q = run.queries[f]
    cam = world.declared_camera
    rows = []
    keep = new_id[q.point] >= 0 if len(q.point) else np.zeros(0, bool)
    inl = q.inlier_union()
    xy = q.xy.copy()
    if inl.any():
        xy[inl] = noisy_projection(world, world.true_motion[f], run.xyz[q.point[inl]], rng,
                                    None if q.scale is None else q.scale[inl],
                                    None if shared is None else shared[q.point[inl]],
                                    None if unstable is None else unstable[q.point[inl]])
    keep &= np.isfinite(xy).all(axis=1)
    xy = xy[keep]
    X = X_map[new_id[q.point[keep]]] if keep.any() else np.zeros((0, 3))
    x_n = cam.undistort(xy)
    s = cam.time_of_pixel(xy)
    rep = world.reported_motion[f]
    s_eval = cam.scanline_times(n_scanlines) if cam.readout_time_s > 0 else np.zeros(1)
    R_gt, t_gt = rep.cam_from_world(s_eval)
    speed_gt = speed_of(rep, 0.5 * cam.readout_time_s)
    gt_res = gt_residual_rms(cam, rep, xy[inl[keep]], X[inl[keep]])
    qd = QueryData(f, xy, new_id[q.point[keep]], scale=None if q.scale is None else q.scale[keep]) \
        if synth is not None else None
    for m in METHODS:
        r = localize_frame(m, x_n, X, s, cam, cfg, seed=seed, vehicle=run.vehicle, attitude=run.attitude)
        if qd is not None:
            qd.inliers[m] = r.inliers
            qd.poses[m] = r.pose
        row = {"frame_id": f, "method": m, "status": r.status, "n_matches": len(xy), "n_inliers": r.n_inliers,
               "gt_residual_px": gt_res,
               "speed_est_kmh": r.pose.speed_kmh if r.pose is not None else np.nan,
               "speed_gt_kmh": speed_gt * MPS_TO_KMH}
        row.update(pose_errors(r.pose, cam, R_gt, t_gt, s_eval, speed_gt))
        if r.pose is not None:
            Y = r.pose.transform(X[r.inliers], s[r.inliers])
            res = cam.focal_px * np.linalg.norm(Y[:, :2] / Y[:, 2:3] - x_n[r.inliers], axis=1)
            if collect is not None and m == "rs_refined":
                collect.append(residual_profile(cam, r.pose, xy[r.inliers], X[r.inliers], f))
            row["residual_px"] = float(np.sqrt(np.mean(res**2))) if len(res) else np.nan
        else:
            row["residual_px"] = np.nan
        rows.append(row)
    if qd is not None:
        synth[f] = qd
    return rows



def gt_residual_rms(cam: RollingShutterCamera, motion: FrameMotion, xy: np.ndarray, X: np.ndarray) -> float:
    """RMS raw-pixel residual of observations ``xy`` of points ``X`` at the reported (GPS/INS) motion."""
    if len(xy) == 0:
        return np.nan
    R, t = motion.cam_from_world(cam.time_of_pixel(xy))
    r = cam.img_from_cam(np.einsum("nij,nj->ni", R, X) + t) - xy
    d2 = np.sum(r**2, axis=1)
    d2 = d2[np.isfinite(d2)]
    return float(np.sqrt(np.median(d2))) if len(d2) else np.nan



MOTION_STEP_S = 1e-3   # the time step of the image motion's direction in residual_profile


def residual_profile(cam: RollingShutterCamera, pose: RSPose, xy: np.ndarray, X: np.ndarray,
                     frame_id: int = -1) -> dict:
    """Residual vectors (px) of a pose on its inliers with their row, column, radius, depth, query
    frame (``frame_id``, -1 when not given) and ``along``: the residual's component along the point's
    image motion under the pose (px; 0 where the point does not move), the direction a timing error
    displaces it."""
    s = cam.time_of_pixel(xy)
    Y = pose.transform(X, s)
    x0 = Y[:, :2] / Y[:, 2:3]
    r = cam.focal_px * (x0 - cam.undistort(xy))
    Y1 = pose.transform(X, s + MOTION_STEP_S)
    v = Y1[:, :2] / Y1[:, 2:3] - x0
    sp = np.linalg.norm(v, axis=1)
    along = np.where(sp > 0, np.einsum("ij,ij->i", r, v / np.where(sp > 0, sp, 1.0)[:, None]), 0.0)
    pp = np.array([cam.width / 2.0, cam.height / 2.0])
    return {"r": r, "row": xy[:, 1], "col": xy[:, 0], "radius": np.linalg.norm(xy - pp, axis=1), "depth": Y[:, 2],
            "frame": np.full(len(xy), int(frame_id)), "along": along}



def merge_profiles(profiles: list[dict]) -> dict:
    keys = ("r", "row", "col", "radius", "depth", "frame", "along")
    if not profiles:
        return {"r": np.zeros((0, 2)), **{k: np.zeros(0) for k in keys[1:]}}
    return {k: np.concatenate([p[k] for p in profiles]) for k in keys}



@dataclass
class TwinRun:
    frames: pd.DataFrame      # one row per query frame and method
    map_error_px: np.ndarray  # per twin map point
    map_kept: float           # fraction of real points the twin map keeps
    residuals: dict | None = None



def twin_rng(seed: int, frame_id: int | None = None) -> np.random.Generator:
    """The random stream of a twin run's map (``frame_id`` None) or of one query frame."""
    return np.random.default_rng([int(seed), 0] if frame_id is None else [int(seed), 1, int(frame_id)])



def run_twin(run: RunData, world: TwinWorld, seed: int, frames: list[int] | None = None,
             map_cfg: dict | None = None, loc_cfg: dict | None = None, perfect_map: bool = False) -> TwinRun:
    """One twin run; ``perfect_map`` localises against the scene points themselves (a hybrid run).

    Random numbers are common across runs of the same ``seed``: the map and every
    query frame draw from their own stream (:func:`twin_rng`), so a run on a subset
    of the frames, or in another world, sees the same noise on the frames it shares
    with a run of the nominal world, and their difference is the world's alone.
    """
    shared = track_offsets(world, len(run.xyz), seed)
    unstable = unstable_tracks(world, len(run.xyz), seed)
    if perfect_map:
        X_map, new_id, err = run.xyz, np.arange(len(run.xyz)), np.zeros(len(run.xyz))
    else:
        tri, new_id, _, _ = triangulate_map(run, world, twin_rng(seed), map_cfg or {}, shared, unstable)
        X_map, err = tri.xyz, tri.error_px
    rows: list[dict] = []
    prof: list[dict] = []
    for f in frames if frames is not None else run.query_ids:
        rows += localize_twin_frame(run, world, f, X_map, new_id, twin_rng(seed, f), loc_cfg or run.localize_cfg,
                                    seed + f, collect=prof, shared=shared, unstable=unstable)
    return TwinRun(pd.DataFrame(rows), err, float(np.mean(new_id >= 0)) if len(new_id) else 0.0,
                   merge_profiles(prof))



def synthesize_run(run: RunData, world: TwinWorld, seed: int, map_cfg: dict | None = None) -> RunData:
    """A complete 'real' run made by the world: its map, matches, estimates and errors.

    The observations of the real run's tracks and matches are regenerated
    through ``world`` (true motion and camera), the map is triangulated with the
    reported motion and the declared camera, and every query is localised and
    scored, exactly as a twin run. Used to test the diagnosis on data whose
    effects are known.
    """
    shared = track_offsets(world, len(run.xyz), seed)
    unstable = unstable_tracks(world, len(run.xyz), seed)
    tri, new_id, xy, idx = triangulate_map(run, world, twin_rng(seed), map_cfg or {}, shared, unstable)
    kept = tri.obs_point >= 0
    synth: dict = {}
    rows: list[dict] = []
    for f in run.query_ids:
        rows += localize_twin_frame(run, world, f, tri.xyz, new_id, twin_rng(seed, f), run.localize_cfg, seed + f,
                                    synth=synth, shared=shared, unstable=unstable)
    return RunData(run.dataset, tri.xyz, tri.error_px, tri.obs_point[kept], run.obs_frame[idx[kept]],
                   xy[idx[kept]], synth, pd.DataFrame(rows), dict(run.localize_cfg),
                   None if run.obs_scale is None else run.obs_scale[idx[kept]], run.vehicle, run.attitude)
