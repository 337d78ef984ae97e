"""The accuracy limit: Cramer-Rao bound of the refinement problem and its expected error medians.

With i.i.d. Gaussian pixel noise of standard deviation ``sigma`` on both image
coordinates, the Fisher information of the 12 refinement parameters
``p = (d, t, v, w)`` (``R = expm([d]_x) R0``, :mod:`rspose.refine`) is

    I(p) = J^T J / sigma^2,        CRB = I^{-1}  (12 x 12),

``J`` the analytic Jacobian of the pixel residuals at the true pose
(:func:`rspose.refine.jacobian` with ``p = (0, t, v, w)`` and ``R0`` the true
rotation). An efficient estimator has parameter errors ``dp ~ N(0, CRB)``; the
limit on the paper's error measures (Eq. 10/11) is obtained by drawing ``dp``
and evaluating them on the perturbed pose (:func:`perturb`).

Not modelled: the simulator computes an observation's time from its *noisy*
pixel, so the residual noise of observation ``i`` is ``-(I - g_i e^T T/N) n_i``
(``g_i`` the image velocity of the point, ``e`` the scan axis), not ``-n_i``;
the bound treats it as ``-n_i``. The factor ``|g_i| T/N`` is at most
``f |v| / Z_min * T/N = 0.09`` for 12 m/s sideways at 10 m and about
``f |w| T/N = 0.24`` for 3.3 rad/s (f = 1000 px, T = 72 ms, N = 1000 lines), so
the noise along the scan axis is scaled by ``1 +- 0.09`` (Fig. 3, 4) and up to
``1 +- 0.24`` (Fig. 5); the bound ignores this noise x motion term.
"""

from __future__ import annotations

import numpy as np

from ..geometry import so3_exp
from ..metrics import perturbed_scanline_errors
from ..model import RSPose
from ..refine import N_PARAMS, jacobian


def fisher_information(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float,
                       sigma_px: float) -> np.ndarray:
    """``J^T J / sigma^2`` (12, 12) at ``pose`` for points ``X`` (n,3) observed at times ``s`` (n,)."""
    if sigma_px <= 0:
        raise ValueError("the Fisher information needs a positive pixel noise")
    p = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    J = jacobian(p, pose.R, x, X, s, focal_px)
    return J.T @ J / sigma_px**2


def crb_covariance(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float,
                   sigma_px: float) -> np.ndarray:
    """The Cramer-Rao bound ``(J^T J / sigma^2)^{-1}`` (12, 12); all zeros for ``sigma_px == 0``."""
    if sigma_px == 0:
        return np.zeros((N_PARAMS, N_PARAMS))
    F = fisher_information(pose, x, X, s, focal_px, sigma_px)
    # Columns have different units (rad, m, m/s, rad/s): invert the correlation form for conditioning.
    d = np.sqrt(np.diag(F))
    C = np.linalg.inv(F / np.outer(d, d)) / np.outer(d, d)
    return 0.5 * (C + C.T)


def perturb(pose: RSPose, dp: np.ndarray) -> RSPose:
    """The pose at parameter error ``dp = (d, dt, dv, dw)``: ``R = expm([d]_x) R``, the rest additive."""
    dp = np.asarray(dp, dtype=float).reshape(N_PARAMS)
    return RSPose(so3_exp(dp[:3]) @ pose.R, pose.t + dp[3:6], pose.v + dp[6:9], pose.w + dp[9:12])


def bound_errors(rng: np.random.Generator, pose: RSPose, cov: np.ndarray, scan_s: np.ndarray,
                 n_draws: int = 1, scan_poses: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Eq. 10/11 errors ``(n_draws, 2)`` = (rad, m) of poses drawn with ``dp ~ N(0, cov)``.

    ``scan_poses`` = ``pose.cam_from_world(scan_s)`` may be passed to save its computation.
    """
    R_gt, t_gt = scan_poses if scan_poses is not None else pose.cam_from_world(scan_s)
    if not np.any(cov):
        return np.zeros((n_draws, 2))
    # Cholesky with a tiny jitter on the relative scale (the CRB is positive definite for >= 6 points).
    d = np.sqrt(np.maximum(np.diag(cov), 0.0))
    d[d == 0] = 1.0
    L = np.linalg.cholesky(cov / np.outer(d, d) + 1e-12 * np.eye(N_PARAMS)) * d[:, None]
    Z = rng.standard_normal((n_draws, N_PARAMS))      # the same stream as n_draws draws of 12
    DP = np.ascontiguousarray(Z @ L.T)
    s = np.asarray(scan_s, dtype=float).reshape(-1)
    if len(s) == 0:
        return np.full((n_draws, 2), np.nan)
    return perturbed_scanline_errors(np.ascontiguousarray(np.asarray(R_gt, float).reshape(-1, 3, 3)),
                                     np.ascontiguousarray(np.asarray(t_gt, float).reshape(-1, 3)), s,
                                     np.asarray(pose.R, float), np.asarray(pose.t, float), np.asarray(pose.v, float),
                                     np.asarray(pose.w, float), DP)
