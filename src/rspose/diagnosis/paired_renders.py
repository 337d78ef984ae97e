"""Keypoints of paired renders: the measurements behind the diagnosis's shake-warp and blur laws.

Two renders of one frame (the same scene and sensor noise streams, one with the effect) are paired
keypoint by keypoint (:func:`pair_keypoints`); the spread of their offsets from the predicted
position, :func:`robust_sigma`, is the keypoint noise the effect adds. ``scripts/measure_shake_warp_noise.py``
and ``scripts/measure_blur_response.py`` are the CLIs (docs/diagnosis_constants.md).
"""

from __future__ import annotations

import numpy as np


def stream_rng(seed: int, *stream: int) -> np.random.Generator:
    """The renderer's generator of one noise stream of a frame: ``SeedSequence([seed, *stream])``, as
    :mod:`rspose.render.generate` draws it (``STREAM`` names the streams), so a paired render
    reproduces the sensor noise of the rendered dataset."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, stream)]))


def robust_sigma(d: np.ndarray) -> float:
    """Per-axis MAD sigma of (n, 2) differences, averaged over the two axes."""
    if len(d) < 2:
        return np.nan
    return float(np.mean(1.4826 * np.median(np.abs(d - np.median(d, axis=0)), axis=0)))


def pair_keypoints(kA: np.ndarray, dA: np.ndarray, kB: np.ndarray, dB: np.ndarray, pred: np.ndarray,
                   radius: float) -> np.ndarray:
    """(m, 2) index pairs (into A, into B): for each A keypoint with a finite prediction, the B keypoint
    within ``radius`` px of it whose scale is within 15 % and whose descriptor is closest (L2 < 100)."""
    from scipy.spatial import cKDTree

    if len(kB) == 0:
        return np.zeros((0, 2), int)
    tree = cKDTree(kB[:, :2])
    out = []
    for i in np.flatnonzero(np.isfinite(pred).all(axis=1)):
        best = None
        for j in tree.query_ball_point(pred[i], radius):
            if abs(np.log(kB[j, 2] / kA[i, 2])) > 0.15:
                continue
            dd = float(np.linalg.norm(dA[i].astype(float) - dB[j].astype(float)))
            if dd < 100 and (best is None or dd < best[0]):
                best = (dd, j)
        if best is not None:
            out.append((i, best[1]))
    return np.array(out, int).reshape(-1, 2)
