"""SIFT (pycolmap, CPU) for measuring rendered frames: counts and ground-truth-consistent matches.

Keypoints are raw pixels in COLMAP's convention (first pixel centre at 0.5).
"""

from __future__ import annotations

import numpy as np
import pycolmap

_SIFT: dict[int, object] = {}


def sift(img: np.ndarray, max_features: int = 40000) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (n, 4: x, y, scale, orientation) and float descriptors (n, 128) of a grey uint8 image."""
    ex = _SIFT.get(max_features)
    if ex is None:
        opts = pycolmap.FeatureExtractionOptions()
        opts.num_threads = 1
        opts.max_image_size = 100000
        opts.sift.max_num_features = max_features
        ex = pycolmap.FeatureExtractor.create(opts, device=pycolmap.Device.cpu)
        _SIFT[max_features] = ex
    kp, desc = ex.extract_from_uint8_array(np.ascontiguousarray(img, dtype=np.uint8))
    K = np.asarray(pycolmap.keypoints_to_matrix(kp), dtype=np.float32).reshape(-1, 4)
    D = np.asarray(desc.data, dtype=np.float32).reshape(-1, 128)
    return K, D


def mutual_ratio_matches(d1: np.ndarray, d2: np.ndarray, ratio: float = 0.8) -> np.ndarray:
    """Mutual nearest neighbours passing Lowe's ratio test, (m, 2) index pairs."""
    import cv2

    if len(d1) < 2 or len(d2) < 2:
        return np.zeros((0, 2), int)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    knn = bf.knnMatch(d1.astype(np.float32), d2.astype(np.float32), k=2)
    back = bf.match(d2.astype(np.float32), d1.astype(np.float32))
    rev = {m.queryIdx: m.trainIdx for m in back}
    out = [(a.queryIdx, a.trainIdx) for a, b in knn if a.distance < ratio * b.distance and rev.get(a.trainIdx) == a.queryIdx]
    return np.array(out, dtype=int).reshape(-1, 2)
