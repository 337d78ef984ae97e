"""Image pairs for the map, chosen from the GPS/INS poses of the map frames.

Contract
--------
:func:`select_pairs` takes camera centres (n,3) and viewing directions (n,3)
(world frame) and returns sorted unique index pairs ``(i, j)``, ``i < j``:
for every frame its ``max_pairs_per_frame`` nearest frames by centre
distance, kept only if the distance is <= ``max_distance_m`` and the angle
between the viewing directions is <= ``max_view_angle_deg``.
"""

from __future__ import annotations

import numpy as np


def select_pairs(
    centres: np.ndarray,
    view_dirs: np.ndarray,
    max_pairs_per_frame: int = 4,
    max_distance_m: float = 30.0,
    max_view_angle_deg: float = 60.0,
) -> list[tuple[int, int]]:
    C = np.asarray(centres, float)
    V = np.asarray(view_dirs, float)
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    n = len(C)
    if n < 2:
        return []
    D = np.linalg.norm(C[:, None] - C[None], axis=2)
    np.fill_diagonal(D, np.inf)
    cosang = np.clip(V @ V.T, -1, 1)
    ok = (D <= max_distance_m) & (cosang >= np.cos(np.deg2rad(max_view_angle_deg)))
    pairs = set()
    for i in range(n):
        cand = np.nonzero(ok[i])[0]
        cand = cand[np.argsort(D[i, cand], kind="stable")][:max_pairs_per_frame]
        for j in cand:
            pairs.add((int(min(i, j)), int(max(i, j))))
    return sorted(pairs)
