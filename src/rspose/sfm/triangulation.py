"""Multi-view triangulation with one known pose per observation (rolling-shutter aware).

Contract
--------
Every observation ``i`` of a track has its own ``cam_from_world`` pose
``(R_i, t_i)`` — for a rolling-shutter map the GPS/INS pose of the scanline
at which that keypoint was exposed, for the single-pose variant the image's
pose — and its undistorted normalised coordinates ``xn_i``.

* :func:`triangulate` returns ``point3D_in_world`` (T,3) per track: linear
  (DLT from the summed normal equations) then Gauss-Newton on the normalised
  reprojection error.
* :func:`triangulate_filtered` also measures the reprojection error in raw
  pixels (through the camera's distortion); for every track with an
  observation above ``max_reproj_px`` or behind the camera it drops the
  worst observation and re-triangulates (``max_rounds`` times); it keeps a
  point only if *every* remaining observation is within ``max_reproj_px``,
  it has >= ``min_track_length`` observations and a triangulation angle >=
  ``min_angle_deg``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _accumulate(track: np.ndarray, values: np.ndarray, n_tracks: int) -> np.ndarray:
    """``out[k] = sum of values[i] over the observations i of track k``: one bincount over
    (track, component) pairs; the same sums as ``np.add.at``, in the same order, 3x faster."""
    flat = values.reshape(len(values), -1)
    c = flat.shape[1]
    idx = (track[:, None] * c + np.arange(c)).ravel()
    return np.bincount(idx, weights=flat.ravel(), minlength=n_tracks * c).reshape((n_tracks,) + values.shape[1:])


def triangulate(track, xn, R, t, n_tracks: int, iterations: int = 5) -> np.ndarray:
    track = np.asarray(track, dtype=np.int64)
    P = np.concatenate([R, t[:, :, None]], axis=2)  # (N,3,4)
    r1 = xn[:, 0:1] * P[:, 2] - P[:, 0]
    r2 = xn[:, 1:2] * P[:, 2] - P[:, 1]
    M = np.einsum("ni,nj->nij", r1, r1) + np.einsum("ni,nj->nij", r2, r2)
    A = _accumulate(track, M, n_tracks)
    _, vecs = np.linalg.eigh(A)
    h = vecs[:, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        X = h[:, :3] / h[:, 3:4]
    for _ in range(iterations):
        Xc = np.einsum("nij,nj->ni", R, X[track]) + t
        z = Xc[:, 2]
        zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
        proj = Xc[:, :2] / zs[:, None]
        r = xn - proj  # (N,2)
        # d proj / d Xc, then chain with R.
        Jp = np.zeros((len(z), 2, 3))
        Jp[:, 0, 0] = 1 / zs
        Jp[:, 1, 1] = 1 / zs
        Jp[:, 0, 2] = -Xc[:, 0] / zs**2
        Jp[:, 1, 2] = -Xc[:, 1] / zs**2
        J = Jp @ R  # (N,2,3)
        H = _accumulate(track, np.einsum("nki,nkj->nij", J, J), n_tracks)
        g = _accumulate(track, np.einsum("nki,nk->ni", J, r), n_tracks)
        H += 1e-12 * np.eye(3)
        try:
            dX = np.linalg.solve(H, g[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            break
        X = X + np.where(np.isfinite(dX), dX, 0.0)
    return X


@dataclass
class Triangulated:
    xyz: np.ndarray          # (P,3) point3D_in_world
    error_px: np.ndarray     # (P,) mean reprojection error of the kept observations, raw pixels
    obs_keep: np.ndarray     # (N,) bool: observation kept
    obs_point: np.ndarray    # (N,) point index for kept observations, -1 otherwise
    n_tracks_in: int


def reprojection_px(camera, X, R, t, xy_raw):
    """Raw-pixel reprojection error of points X (N,3) in poses (R, t) and depth; NaN behind."""
    Xc = np.einsum("nij,nj->ni", R, X) + t
    proj = camera.img_from_cam(Xc)
    err = np.linalg.norm(proj - xy_raw, axis=1)
    return np.where(Xc[:, 2] > 0, err, np.nan), Xc[:, 2]


def _angles_deg(track, X, R, t, n_tracks):
    C = -np.einsum("nji,nj->ni", R, t)  # camera centres
    ray = X[track] - C
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    first = np.full(n_tracks, -1)
    idx = np.arange(len(track))
    # first observation of each track
    order = np.lexsort((idx, track))
    starts = np.r_[True, track[order][1:] != track[order][:-1]]
    first[track[order][starts]] = order[starts]
    cosv = np.einsum("ni,ni->n", ray, ray[first[track]])
    ang = np.degrees(np.arccos(np.clip(cosv, -1, 1)))
    out = np.zeros(n_tracks)
    np.maximum.at(out, track, ang)
    return out


def triangulate_filtered(
    track, xn, xy_raw, R, t, camera,
    max_reproj_px: float = 1.0, min_angle_deg: float = 1.0, min_track_length: int = 2,
    max_rounds: int = 3,
) -> Triangulated:
    track = np.asarray(track, dtype=np.int64)
    N = len(track)
    T = int(track.max()) + 1 if N else 0
    if T == 0:
        return Triangulated(np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool), np.zeros(0, int), 0)
    keep = np.ones(N, bool)
    X = triangulate(track, xn, R, t, T)
    # Drop the worst observation of every inconsistent track and re-triangulate, a few rounds.
    for _ in range(max_rounds):
        err, depth = reprojection_px(camera, X[track], R, t, xy_raw)
        bad = keep & ~(np.isfinite(err) & (err <= max_reproj_px) & (depth > 0))
        bad_tracks = np.unique(track[bad])
        if len(bad_tracks) == 0:
            break
        score = np.where(np.isfinite(err) & (depth > 0), err, np.inf)
        score = np.where(keep, score, -np.inf)  # dropped observations are never the worst
        order = np.lexsort((score, track))
        last = np.r_[track[order][1:] != track[order][:-1], True]
        worst = order[last]  # worst observation of each track
        worst = worst[np.isin(track[worst], bad_tracks)]
        keep[worst] = False
        cnt = np.bincount(track[keep], minlength=T)
        keep &= cnt[track] >= min_track_length
        if not keep.any():
            break
        sub = np.nonzero(keep)[0]
        redo = np.zeros(T, bool)
        redo[bad_tracks] = True
        X2 = triangulate(track[sub], xn[sub], R[sub], t[sub], T)
        X = np.where(redo[:, None], X2, X)
    err, depth = reprojection_px(camera, X[track], R, t, xy_raw)
    ok_obs = keep & np.isfinite(err) & (depth > 0)
    bad_obs = keep & ~(ok_obs & (err <= max_reproj_px))
    good = np.bincount(track[ok_obs], minlength=T) >= min_track_length
    good &= np.bincount(track[bad_obs], minlength=T) == 0
    good &= np.isfinite(X).all(axis=1)
    if ok_obs.any():
        ang = _angles_deg(track[ok_obs], X, R[ok_obs], t[ok_obs], T)
        good &= ang >= min_angle_deg
    final = ok_obs & good[track]
    new_id = np.full(T, -1)
    new_id[good] = np.arange(good.sum())
    obs_point = np.where(final, new_id[track], -1)
    e_sum = np.bincount(track[final], weights=err[final], minlength=T)
    e_cnt = np.bincount(track[final], minlength=T)
    error = (e_sum / np.maximum(e_cnt, 1))[good]
    return Triangulated(X[good], error, final, obs_point, T)
