"""Map points that the map frames between their observers should have seen and did not.

A texture that repeats along the direction of travel matches between two map frames that do not
see the same part of the scene. With the GPS/INS poses such a match still satisfies the epipolar
constraint (for a camera looking sideways the epipolar lines run along the street, and so does the
repetition), and it triangulates to a *phantom* point behind the facade, in the only region both
frusta share. A query frame can then localise against a layer of phantoms at a wrong place with
a consistent set of inliers (docs/sideways.md, section 5).

A phantom seen from frames ``i`` and ``j`` lies inside the view of the frames between them, which
see the facade in front of it and so never match it. A real point there would be matched by them
too, unless its detection failed in every one of them.

A real point is also missed by the pair matching when its keypoint there fails the ratio test; its
keypoint is then still where the point projects, with a similar descriptor. A view with such a
keypoint does not count as unseen.

Contract
--------
:func:`unseen_views` takes the kept observations of a map (``obs_point`` (N,) point index,
``obs_image`` (N,) image index, images numbered in time order), the points ``X`` (P,3), a
``project(k, X) -> (uv, depth)`` for image ``k`` (raw pixels through the camera's distortion and the
pose of the scanline each point is exposed at) and the image size. It returns, per point, the number
of images ``k`` with ``min(observers) < k < max(observers)`` that do not observe it although it lies
in front of them and projects inside the image at least ``margin_px`` from its border. With
``keypoints`` (per image: raw pixels (n,2), descriptors (n,128), normalised here) and ``point_desc`` (P,128, unit),
an image with a keypoint within ``radius_px`` of the projection whose descriptor is within
``max_desc_dist`` (Euclidean, unit vectors) of the point's is not counted. An observation the
triangulation rejected is not passed: for a phantom it is the frame's match to the facade point it
sees instead, so that frame counts as a miss.
:func:`phantoms` marks the points missed by at least their observers minus one such images (a
real point seen by four frames whose middle frame did not detect it is kept; a two-view point with
one frame between them that has it in view and no keypoint like it there is not).
:func:`without_points` removes points and their observations from a
:class:`~rspose.sfm.triangulation.Triangulated`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .matching import normalise
from .triangulation import Triangulated


def unseen_views(obs_point: np.ndarray, obs_image: np.ndarray, X: np.ndarray, project, n_images: int,
                 width: int, height: int, margin_px: float, *, radius_px: float, max_desc_dist: float,
                 keypoints=None, point_desc: np.ndarray | None = None) -> np.ndarray:
    """Per point, the images between its first and last observer that should see it and do not."""
    obs_point = np.asarray(obs_point, np.int64)
    obs_image = np.asarray(obs_image, np.int64)
    P, M = len(X), int(n_images)
    out = np.zeros(P, np.int64)
    if P == 0 or len(obs_point) == 0:
        return out
    lo = np.full(P, M, np.int64)
    hi = np.full(P, -1, np.int64)
    np.minimum.at(lo, obs_point, obs_image)
    np.maximum.at(hi, obs_point, obs_image)
    observed = np.unique(obs_point * M + obs_image)
    cand_p, cand_k = [], []
    for d in range(1, int(np.max(hi - lo, initial=0))):
        p = np.nonzero(hi - lo > d)[0]
        k = lo[p] + d
        miss = ~np.isin(p * M + k, observed)
        cand_p.append(p[miss])
        cand_k.append(k[miss])
    if not cand_p:
        return out
    cand_p, cand_k = np.concatenate(cand_p), np.concatenate(cand_k)
    for k in np.unique(cand_k):
        p = cand_p[cand_k == k]
        uv, depth = project(int(k), X[p])
        with np.errstate(invalid="ignore"):
            inside = ((depth > 0) & np.isfinite(uv).all(axis=1) & (uv[:, 0] >= margin_px)
                      & (uv[:, 0] < width - margin_px) & (uv[:, 1] >= margin_px) & (uv[:, 1] < height - margin_px))
        if keypoints is not None and inside.any() and len(keypoints[int(k)][0]):
            xy, desc = keypoints[int(k)]
            tree, unit = cKDTree(xy), normalise(desc)
            for i in np.nonzero(inside)[0]:
                near = tree.query_ball_point(uv[i], radius_px)
                if near and np.min(np.linalg.norm(unit[near] - point_desc[p[i]], axis=1)) <= max_desc_dist:
                    inside[i] = False
        np.add.at(out, p[inside], 1)
    return out


def phantoms(unseen: np.ndarray, n_observers: np.ndarray) -> np.ndarray:
    """Points missed by at least as many frames between their observers as they have observers minus
    one (and by at least one): a two-view point with one such frame, a three-view point with two."""
    unseen = np.asarray(unseen)
    return (unseen > 0) & (unseen >= np.asarray(n_observers) - 1)


def without_points(tri: Triangulated, drop: np.ndarray) -> Triangulated:
    """``tri`` without the points ``drop`` (P,) bool marks, nor their observations; the rest renumbered."""
    drop = np.asarray(drop, bool)
    keep_pt = ~drop
    new_id = np.full(len(drop), -1, np.int64)
    new_id[keep_pt] = np.arange(int(keep_pt.sum()))
    obs_point = np.full(len(tri.obs_point), -1, np.int64)
    valid = tri.obs_point >= 0
    obs_point[valid] = new_id[tri.obs_point[valid]]
    return Triangulated(tri.xyz[keep_pt], tri.error_px[keep_pt], tri.obs_keep & (obs_point >= 0), obs_point,
                        tri.n_tracks_in)
