"""Nearest-neighbour descriptor matching with Lowe's ratio test and a mutual check.

Contract
--------
:func:`match_descriptors` matches query descriptors ``dq`` (n,128) to
database descriptors ``db`` (m,128) (uint8 or float; both are L2-normalised
first) exactly, by brute force in float32 blocks. It returns
``(iq, idb, dist)``: indices of accepted pairs and their Euclidean distances.
A pair is accepted when ``d1 < ratio * d2`` (``d2`` is the distance to the
second-nearest database descriptor *of another label* when ``labels`` is
given, e.g. the 3D point id of each map descriptor, so several descriptors
of one point do not fail the test) and, with ``mutual``, the query descriptor
is also the nearest query descriptor of its database descriptor. Each query
index appears at most once; with ``labels`` each label is kept at most once
(the closest pair wins). Deterministic.
"""

from __future__ import annotations

import numpy as np



def normalise(desc: np.ndarray) -> np.ndarray:
    d = np.asarray(desc, dtype=np.float32)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return d / np.maximum(n, 1e-12)


def match_descriptors(
    dq: np.ndarray,
    db: np.ndarray,
    ratio: float = 0.8,
    mutual: bool = True,
    labels: np.ndarray | None = None,
    block_elems: int = 1 << 25,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = normalise(dq)
    d = normalise(db)
    n, m = len(q), len(d)
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    if n == 0 or m < 2:
        return empty
    best_j = np.empty(n, dtype=np.int64)
    best_s = np.empty(n, dtype=np.float32)
    second_s = np.empty(n, dtype=np.float32)
    col_best_s = np.full(m, -np.inf, dtype=np.float32)
    if labels is not None:
        labels = np.asarray(labels)
        # Members of each label, to mask the best match's own label when looking for the second best.
        order = np.argsort(labels, kind="stable")
        uniq, first, counts = np.unique(labels[order], return_index=True, return_counts=True)
        lab_pos = np.searchsorted(uniq, labels)
    step = max(1, block_elems // m)
    for a in range(0, n, step):
        S = q[a:a + step] @ d.T  # cosine similarity; dist^2 = 2 - 2 S
        rows = np.arange(S.shape[0])
        if mutual:
            np.maximum(col_best_s, S.max(axis=0), out=col_best_s)
        j = S.argmax(axis=1)
        best_j[a:a + len(rows)] = j
        best_s[a:a + len(rows)] = S[rows, j]
        if labels is None:
            S[rows, j] = -np.inf
        else:
            li = lab_pos[j]
            cnt = counts[li]
            r_rep = np.repeat(rows, cnt)
            offs = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            S[r_rep, order[np.repeat(first[li], cnt) + offs]] = -np.inf
        second_s[a:a + len(rows)] = S.max(axis=1)
    d1 = np.sqrt(np.maximum(2.0 - 2.0 * best_s.astype(float), 0.0))
    d2 = np.sqrt(np.maximum(2.0 - 2.0 * second_s.astype(float), 0.0))
    ok = d1 < ratio * d2
    if mutual:
        # Mutual: no other query descriptor is closer to this database descriptor.
        ok &= best_s >= col_best_s[best_j]
    iq = np.nonzero(ok)[0]
    idb = best_j[iq]
    dist = d1[iq]
    if labels is not None and len(iq):
        lab = labels[idb]
        order = np.lexsort((dist, lab))
        keep = np.ones(len(order), bool)
        keep[1:] = lab[order][1:] != lab[order][:-1]
        sel = np.sort(order[keep])
        iq, idb, dist = iq[sel], idb[sel], dist[sel]
    return iq, idb, dist
