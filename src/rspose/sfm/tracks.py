"""Feature tracks: connected components of pairwise matches.

Contract
--------
:func:`build_tracks` takes, per image pair ``(a, b)``, an (k,2) array of
matched keypoint indices and returns ``(track, image, keypoint)``: three
aligned int arrays, one row per observation, sorted by track then image.
Observations are nodes ``(image, keypoint)``; a track is a connected
component. Components that contain two keypoints of the same image are
inconsistent and dropped, as are components with fewer than
``min_length`` images. Track ids are 0..T-1 in order of first appearance.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def build_tracks(pair_matches: dict[tuple[int, int], np.ndarray], min_length: int = 2):
    ai, ak, bi, bk = [], [], [], []
    for (a, b), m in sorted(pair_matches.items()):
        m = np.asarray(m, dtype=np.int64).reshape(-1, 2)
        ai.append(np.full(len(m), a)); ak.append(m[:, 0])
        bi.append(np.full(len(m), b)); bk.append(m[:, 1])
    empty = (np.zeros(0, int),) * 3
    if not ai:
        return empty
    ai, ak, bi, bk = map(np.concatenate, (ai, ak, bi, bk))
    if len(ai) == 0:
        return empty
    shift = int(max(ak.max(), bk.max())) + 1
    codes_a = ai * shift + ak
    codes_b = bi * shift + bk
    nodes, inv = np.unique(np.r_[codes_a, codes_b], return_inverse=True)
    e = len(codes_a)
    g = coo_matrix((np.ones(e), (inv[:e], inv[e:])), shape=(len(nodes), len(nodes)))
    _, comp = connected_components(g, directed=False)
    img = nodes // shift
    kp = nodes % shift
    # Reject components seeing one image twice, and short ones.
    order = np.lexsort((img, comp))
    comp, img, kp = comp[order], img[order], kp[order]
    dup = np.zeros(len(comp), bool)
    dup[1:] = (comp[1:] == comp[:-1]) & (img[1:] == img[:-1])
    bad = np.unique(comp[dup])
    ncomp = comp.max() + 1
    length = np.bincount(comp, minlength=ncomp)
    good = np.ones(ncomp, bool)
    good[bad] = False
    good &= length >= min_length
    keep = good[comp]
    comp, img, kp = comp[keep], img[keep], kp[keep]
    _, track = np.unique(comp, return_inverse=True)
    return track.astype(np.int64), img.astype(np.int64), kp.astype(np.int64)
