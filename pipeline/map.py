"""Stage 2 — the 3D map, from the even (map) frames only.

1. Image pairs from the GPS/INS poses (:mod:`rspose.sfm.pairs`).
2. SIFT matching per pair (ratio test, mutual check), geometric verification:
   an OpenCV USAC fundamental matrix on undistorted points (loose threshold),
   then the epipolar constraint of the GPS/INS poses of each match's own two
   scanlines (:mod:`rspose.sfm.verification`).
3. Tracks (connected components), triangulated with, per observation, the
   GPS/INS ``cam_from_world`` of the scanline at which that raw keypoint was
   exposed (``RollingShutterCamera.time_of_pixel``). With
   ``map.triangulation.pose: image`` every observation of an image uses one
   pose instead (the diagnosis variant), at ``image_pose_s`` after the first
   row. Points with a reprojection error > ``max_reproj_px`` (1 px, paper) in
   any observation are discarded.
4. Points that at least as many map frames between their first and last observer missed (they lie
   in the frame's view, and no keypoint with their descriptor is where they project) as the point
   has observers minus one are discarded (``map.phantoms``, :mod:`rspose.sfm.visibility`: the
   phantoms of a texture repeating along the street).

Output ``<out_dir>/`` (formats in :mod:`rspose.stages.artifacts`): ``map.npz`` (points and
observations), ``retrieval.npz`` (visual words and VLAD vectors of the map frames,
:mod:`rspose.sfm.retrieval`), ``pairs.csv``, ``colmap/`` (a COLMAP model; image poses at the
middle scanline), ``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rspose.sfm.colmap_export import write_colmap_model
from rspose.sfm.matching import match_descriptors, normalise
from rspose.sfm.pairs import select_pairs
from rspose.sfm.retrieval import build_vocabulary, vlad_vectors
from rspose.sfm.tracks import build_tracks
from rspose.sfm.triangulation import triangulate_filtered
from rspose.sfm.visibility import phantoms, unseen_views, without_points
from rspose.sfm.verification import fundamental_inliers, known_pose_inliers
from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages.cache import input_key
from rspose.stages.config import MapConfig, PipelineConfig, TriangulationConfig, stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import log, run_cached

STAGE = "map"


def _match_pair(item) -> dict:
    root, features_dir, fa, fb, mcfg, seed = item
    ds = context.dataset(root)
    cam = ds.camera
    ka, da = art.load_features(features_dir, fa)
    kb, db = art.load_features(features_dir, fb)
    ia, ib, _ = match_descriptors(da, db, ratio=mcfg.matching.ratio, mutual=mcfg.matching.mutual)
    out = {"n_raw": len(ia)}
    xa, xb = ka[ia, :2].astype(float), kb[ib, :2].astype(float)
    na, nb = cam.undistort(xa), cam.undistort(xb)
    v = mcfg.verification
    keep = np.ones(len(ia), bool)
    f_px = v.fundamental_px
    if f_px > 0:
        keep &= fundamental_inliers(na, nb, cam.focal_px, f_px, seed=seed + fa * 7919 + fb)
    out["n_fundamental"] = int(keep.sum())
    k_px = v.known_pose_px
    if k_px > 0 and keep.any():
        sel = np.nonzero(keep)[0]
        Ra, ta = ds.gt_scanline_poses(fa, cam.time_of_pixel(xa[sel]))
        Rb, tb = ds.gt_scanline_poses(fb, cam.time_of_pixel(xb[sel]))
        ok = known_pose_inliers(na[sel], nb[sel], Ra, ta, Rb, tb, cam.focal_px, k_px)
        keep[sel[~ok]] = False
    out["n_verified"] = int(keep.sum())
    if keep.sum() < v.min_inliers:
        keep[:] = False
    out["matches"] = np.c_[ia[keep], ib[keep]].astype(np.int64)
    return out


def _observation_poses(ds, fid: int, s: np.ndarray, tcfg: TriangulationConfig) -> tuple[np.ndarray, np.ndarray]:
    mode = tcfg.pose
    if mode == "scanline":
        return ds.gt_scanline_poses(fid, s)
    if mode == "image":
        R, t = ds.gt_scanline_poses(fid, np.array([tcfg.image_pose_s]))
        return np.repeat(R, len(s), axis=0), np.repeat(t, len(s), axis=0)
    raise ValueError(f"map.triangulation.pose must be 'scanline' or 'image', got {mode!r}")


def _projector(ds, fids: list[int], tcfg: TriangulationConfig):
    """``project(k, X) -> (raw px, depth)`` in map image ``k``, at the pose of the scanline each point is
    exposed at (the triangulation's pose mode): the camera's fixed point from the middle scanline
    (:meth:`rspose.camera.RollingShutterCamera.project_trajectory`), five projections with the time
    kept within the readout (each pass shrinks the scanline's error by the image motion during the
    readout over the image size)."""
    cam = ds.camera

    def project(k: int, X: np.ndarray):
        xy, _, depth = cam.project_trajectory(lambda s: _observation_poses(ds, fids[k], s, tcfg), X,
                                              max_iter=5, tol_px=None, clip_time=True)
        return xy, depth

    return project


def main(cfg: PipelineConfig, dataset: str | Path, features_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Build the map of ``dataset`` from ``features_dir`` into ``out_dir`` (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    features_dir = Path(features_dir)
    mcfg: MapConfig = cfg.map
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "features": input_key(features_dir, "features")}

    def body(tmp: Path) -> dict:
        cam = ds.camera
        ok_ids = art.feature_frame_ids(features_dir)
        fids = [int(f) for f in ds.map_frame_ids if int(f) in ok_ids]
        if len(fids) < 2:
            raise RuntimeError(f"map needs >= 2 map frames with features, have {len(fids)}")
        mid = 0.5 * cam.readout_time_s
        R_mid, t_mid = zip(*(tuple(a[0] for a in ds.gt_scanline_poses(f, np.array([mid]))) for f in fids))
        R_mid, t_mid = np.array(R_mid), np.array(t_mid)
        centres = -np.einsum("nji,nj->ni", R_mid, t_mid)
        view = R_mid[:, 2, :]  # optical axis in world
        p = mcfg.pairs
        pairs = select_pairs(centres, view, p.max_pairs_per_frame, p.max_distance_m, p.max_view_angle_deg)
        seed = cfg.seed
        items = [(str(ds.root), str(features_dir), fids[a], fids[b], mcfg, seed) for a, b in pairs]
        pair_matches, rows = {}, []
        for (a, b), res in zip(pairs, ex.map(_match_pair, items, desc="map pairs")):
            if res.ok:
                pair_matches[(a, b)] = res.value["matches"]
                rows.append((fids[a], fids[b], "ok", res.value["n_raw"], res.value["n_fundamental"],
                             res.value["n_verified"], len(res.value["matches"])))
            else:
                rows.append((fids[a], fids[b], f"error: {res.error}", 0, 0, 0, 0))
        art.write_pairs(tmp, rows)
        tcfg = mcfg.triangulation
        track, img, kp = build_tracks(pair_matches, tcfg.min_track_length)
        log(f"[map] {len(pairs)} pairs, {int(track.max()) + 1 if len(track) else 0} tracks, {len(track)} observations")
        xy = np.zeros((len(track), 2))
        desc = np.zeros((len(track), 128), np.uint8)
        R = np.zeros((len(track), 3, 3))
        t = np.zeros((len(track), 3))
        kps, descs = {}, {}
        for i, fid in enumerate(fids):
            sel = np.nonzero(img == i)[0]
            k, d = art.load_features(features_dir, fid)
            kps[fid], descs[fid] = k, d
            if len(sel) == 0:
                continue
            xy[sel] = k[kp[sel], :2]
            desc[sel] = d[kp[sel]]
            R[sel], t[sel] = _observation_poses(ds, fid, cam.time_of_pixel(xy[sel]), tcfg)
        xn = cam.undistort(xy) if len(xy) else np.zeros((0, 2))
        tri = triangulate_filtered(track, xn, xy, R, t, cam, tcfg.max_reproj_px, tcfg.min_angle_deg,
                                   tcfg.min_track_length)
        ph = mcfg.phantoms
        kept = tri.obs_keep
        # Images by time. An observation the triangulation rejected is a miss like any other: a phantom's
        # track often links the frames between its observers to the facade point they see instead.
        by_time = np.argsort([ds.t_first_row(f) for f in fids], kind="stable")
        rank = np.empty(len(fids), np.int64)
        rank[by_time] = np.arange(len(fids))
        fids_by_time = [fids[i] for i in by_time]
        ids, first = np.unique(tri.obs_point[kept], return_index=True)
        point_desc = np.zeros((len(tri.xyz), 128), np.float32)
        point_desc[ids] = normalise(desc[kept][first])      # each point's first observation's descriptor
        unseen = unseen_views(tri.obs_point[kept], rank[img[kept]], tri.xyz, _projector(ds, fids_by_time, tcfg),
                              len(fids), cam.width, cam.height, ph.margin_frac * min(cam.width, cam.height),
                              keypoints=[(kps[f][:, :2], descs[f]) for f in fids_by_time], point_desc=point_desc,
                              radius_px=ph.radius_px, max_desc_dist=ph.max_desc_dist)
        n_obs = np.bincount(tri.obs_point[kept], minlength=len(tri.xyz))
        phantom = phantoms(unseen, n_obs)
        if ph.enabled:
            tri = without_points(tri, phantom)
        keep = tri.obs_keep
        obs_frame = np.asarray(fids)[img[keep]] if len(img) else np.zeros(0, int)
        art.write_map(tmp, frame_ids=np.asarray(fids), xyz=tri.xyz, error_px=tri.error_px,
                 obs_point=tri.obs_point[keep], obs_frame=obs_frame, obs_kp=kp[keep], obs_desc=desc[keep])
        images = [{"image_id": i + 1, "name": str(ds.frames.image[ds.frames.frame_id == f].iloc[0]),
                   "keypoints": kps[f][:, :2], "R": R_mid[i], "t": t_mid[i]} for i, f in enumerate(fids)]
        write_colmap_model(tmp / art.COLMAP_DIR, cam.camera, images, tri.xyz, tri.obs_point[keep],
                           img[keep] + 1, kp[keep], tri.error_px)
        # Appearance retrieval index of the map frames (bag of visual words over all their keypoints).
        rcfg = mcfg.retrieval
        all_desc = [descs[f] for f in fids]
        words = build_vocabulary(all_desc, rcfg.n_words, rcfg.max_samples, seed)
        art.write_retrieval(tmp, words, vlad_vectors(words, all_desc), np.asarray(fids))
        used = np.unique(obs_frame)
        return {"n_map_frames": len(fids), "n_cameras": int(len(used)), "n_points3D": int(len(tri.xyz)),
                "n_observations": int(keep.sum()), "n_pairs": len(pairs),
                "n_tracks_triangulated": int(tri.n_tracks_in),
                "n_points_unseen_between": int((unseen > 0).sum()), "n_phantoms": int(phantom.sum()),
                "phantoms_dropped": bool(ph.enabled),
                "mean_track_length": float(keep.sum() / max(len(tri.xyz), 1)),
                "mean_reproj_px": float(np.mean(tri.error_px)) if len(tri.xyz) else float("nan"),
                "triangulation_pose": tcfg.pose}

    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Map from the even frames: pairs from GPS/INS, verified SIFT matches, "
                   "per-scanline triangulation, COLMAP export.", main)
