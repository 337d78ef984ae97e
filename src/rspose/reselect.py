"""Refinement that re-selects its inliers under the full model until the set is stable.

The paper refines once, on the inliers of a RANSAC whose model is simpler than
the data's (``w = 0`` for RS, ``v = w = 0`` for P3P). Those inliers are the
correspondences whose noise happens to agree with the simple model, so the
refinement inherits its bias. Re-selection repeats

    I_k+1 = { i : z_i(p_k) > 0  and  |pi(expm([w_k]_x s_i)(R_k X_i + t_k - s_i v_k)) - x_i| < tau }
    p_k+1 = argmin_p  sum_{i in I_k+1} rho(|r_i(p)|)        (refine_rs, started at p_k)

from the robust estimate ``p_0`` with its inliers ``I_0`` until ``I_k+1 = I_k``
(converged), ``I_k+1`` is a set met before (a cycle: not converged), or
``max_rounds`` refinements were run (not converged). Not converged keeps the
last estimate and set and reports them as such. ``tau`` is the RANSAC's
threshold, in normalised image units here (``threshold_px / focal_px``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import RSPose
from .refine import RefineResult, refine_rs


@dataclass
class ReselectResult:
    pose: RSPose
    inliers: np.ndarray         # (n,) bool: the set the last refinement ran on
    rounds: int                 # refinements run (>= 1 when the first one succeeded)
    converged: bool             # the last re-selection returned the set the last refinement ran on
    success: bool               # every refinement succeeded and the set kept >= min_inliers
    last: RefineResult          # the last refinement
    message: str = ""


def full_model_inliers(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, thr_norm: float) -> np.ndarray:
    """``(n,)`` bool: in front of the camera at its own scanline time and reprojected within ``thr_norm``."""
    Y = pose.transform(X, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = Y[:, :2] / Y[:, 2:3] - x
    return (Y[:, 2] > 0) & (np.einsum("ni,ni->n", r, r) < thr_norm**2)


def reselect_refine(pose: RSPose, inliers: np.ndarray, x: np.ndarray, X: np.ndarray, s: np.ndarray, *,
                    focal_px: float, threshold_px: float, max_rounds: int = 10, min_inliers: int = 12,
                    first: RefineResult | None = None, **refine_kwargs) -> ReselectResult:
    """Refine ``pose`` on ``inliers``, re-select under the refined model, repeat (module docstring).

    ``refine_kwargs`` go to :func:`rspose.refine.refine_rs` (``loss``, ``motion``, ``vehicle``, ...).
    ``first``: the first refinement (``pose`` on ``inliers`` with the same ``refine_kwargs``) when the
    caller has it already (the paper's once-only refinement is that step); it is not run again.
    ``max_rounds >= 1`` caps the refinements. A failed refinement, or a re-selected set below
    ``min_inliers``, stops with ``success=False`` and the last good estimate.
    """
    if max_rounds < 1:
        raise ValueError(f"max_rounds must be >= 1, got {max_rounds}")
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    s = np.asarray(s, dtype=float).reshape(-1)
    m = np.asarray(inliers, dtype=bool).copy()
    thr = threshold_px / focal_px
    ref = first if first is not None else refine_rs(pose, x[m], X[m], s[m], focal_px=focal_px, **refine_kwargs)
    if not ref.success:
        return ReselectResult(pose.copy(), m, 1, False, False, ref, ref.message or "refinement failed")
    current, rounds = ref.pose, 1
    seen = {np.packbits(m).tobytes()}
    while True:
        m_new = full_model_inliers(current, x, X, s, thr)
        if np.array_equal(m_new, m):
            return ReselectResult(current, m, rounds, True, True, ref)
        key = np.packbits(m_new).tobytes()
        if key in seen:
            return ReselectResult(current, m, rounds, False, True, ref,
                                  f"inlier sets cycle after {rounds} refinements")
        seen.add(key)
        if int(m_new.sum()) < min_inliers:
            return ReselectResult(current, m, rounds, False, False, ref,
                                  f"re-selection kept {int(m_new.sum())} < {min_inliers} inliers")
        if rounds >= max_rounds:
            return ReselectResult(current, m, rounds, False, True, ref,
                                  f"inlier set still changing after {rounds} refinements")
        nxt = refine_rs(current, x[m_new], X[m_new], s[m_new], focal_px=focal_px, **refine_kwargs)
        rounds += 1
        if not nxt.success:
            return ReselectResult(current, m, rounds, False, False, nxt, nxt.message or "refinement failed")
        m, ref, current = m_new, nxt, nxt.pose
