"""Appearance-based retrieval of map frames for a query image (VLAD global descriptors).

Contract
--------
* :func:`build_vocabulary` clusters (a seeded sample of) SIFT descriptors into
  ``n_words`` visual words with k-means (OpenCV, seeded, deterministic).
* :func:`vlad_vectors` turns each image's descriptor set into one VLAD vector
  (per-word sums of residuals to the word, intra-normalised, signed square
  root, L2-normalised); (n_images, n_words * 128) float32.
* :func:`top_k` returns, sorted, the indices of the ``k`` map images most
  similar to a query vector (dot product; ties broken by index).

Only image appearance is used — never a pose, a time or a frame number.
"""

from __future__ import annotations

import cv2
import numpy as np

from .matching import normalise


def build_vocabulary(descriptors: list[np.ndarray], n_words: int = 64, max_samples: int = 100_000,
                     seed: int = 0, iterations: int = 10) -> np.ndarray:
    """Words (n_words, 128) float32, unit norm."""
    allx = np.concatenate([normalise(d) for d in descriptors if len(d)])
    rng = np.random.default_rng(seed)
    if len(allx) > max_samples:
        allx = allx[np.sort(rng.choice(len(allx), max_samples, replace=False))]
    k = int(min(n_words, len(allx)))
    cv2.setRNGSeed(int(seed))
    crit = (cv2.TERM_CRITERIA_MAX_ITER + cv2.TERM_CRITERIA_EPS, iterations, 1e-4)
    _, _, centres = cv2.kmeans(np.ascontiguousarray(allx, np.float32), k, None, crit, 1, cv2.KMEANS_PP_CENTERS)
    return normalise(centres)


def vlad_vectors(words: np.ndarray, descriptors: list[np.ndarray]) -> np.ndarray:
    K, D = words.shape
    out = np.zeros((len(descriptors), K * D), np.float32)
    for i, d in enumerate(descriptors):
        if len(d) == 0:
            continue
        x = normalise(d)
        a = np.argmax(x @ words.T, axis=1)
        V = np.zeros((K, D), np.float32)
        np.add.at(V, a, x - words[a])
        V /= np.maximum(np.linalg.norm(V, axis=1, keepdims=True), 1e-12)
        v = V.ravel()
        v = np.sign(v) * np.sqrt(np.abs(v))
        out[i] = v / max(float(np.linalg.norm(v)), 1e-12)
    return out


def top_k(map_vectors: np.ndarray, query_vector: np.ndarray, k: int) -> np.ndarray:
    sim = map_vectors.astype(float) @ query_vector.astype(float)
    order = np.lexsort((np.arange(len(sim)), -sim))
    return np.sort(order[: min(k, len(sim))])
