"""Gauss-Newton refit of the global-shutter pose ``(R, t)`` over a set of inliers.

Model. ``Y_i = R X_i + t``, residual ``r_i = pi(Y_i) - x_i`` with
``pi(Y) = (Y1 / Y3, Y2 / Y3)``; the refit minimises ``sum_i |r_i|^2`` over the
masked points in front of the camera.

Step. Parameters ``(d, dt)`` with ``R <- expm([d]_x) R`` re-linearised at every
step: ``dY/dd = -[R X]_x``, ``dY/dt = I`` and ``dpi/dY = [[1/Y3, 0, -Y1/Y3^2],
[0, 1/Y3, -Y2/Y3^2]]``; the normal equations ``(J^T J (1 + 1e-9 on the
diagonal)) delta = -J^T r`` are solved and ``expm`` is Rodrigues' formula. It
stops when fewer than 4 points are usable, the step is not finite, or the step
is negligible (``|d| < 1e-13`` and ``|dt|^2 < 1e-26 (1 + |t|^2)``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .gauss_newton import damped_step, pose_jacobian_rows, rotation_step_into


@njit(cache=True, error_model="numpy")
def gauss_newton_gs(x, X, mask, R, t, iters):
    """Gauss-Newton on the reprojection error of ``x ~ pi(R X + t)`` over ``mask``.

    Parameters ``(d, t)`` with ``R <- expm([d]_x) R`` re-linearised each step;
    ``dY/dd = -[R X]_x``, ``dY/dt = I``. Updates R, t in place; stops early once
    the step is negligible.
    """
    n = x.shape[0]
    H = np.empty((6, 6))
    g = np.empty(6)
    J0 = np.empty(6)
    J1 = np.empty(6)
    E = np.empty((3, 3))
    Rn = np.empty((3, 3))
    for _ in range(iters):
        for a in range(6):
            g[a] = 0.0
            for b in range(6):
                H[a, b] = 0.0
        m = 0
        for i in range(n):
            if not mask[i]:
                continue
            rx0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2]
            rx1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2]
            rx2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2]
            y0 = rx0 + t[0]
            y1 = rx1 + t[1]
            y2 = rx2 + t[2]
            if y2 <= 0.0:
                continue
            m += 1
            iz = 1.0 / y2
            r0 = y0 * iz - x[i, 0]
            r1 = y1 * iz - x[i, 1]
            a0 = -y0 * iz * iz
            a1 = -y1 * iz * iz
            pose_jacobian_rows(rx0, rx1, rx2, iz, a0, a1, J0, J1)
            for a in range(6):
                g[a] += J0[a] * r0 + J1[a] * r1
                for b in range(a, 6):
                    H[a, b] += J0[a] * J0[b] + J1[a] * J1[b]
        if m < 4:
            return
        delta = damped_step(H, g, 6)
        if not np.all(np.isfinite(delta)):
            return
        th = rotation_step_into(delta[0], delta[1], delta[2], E)
        for a in range(3):
            for b in range(3):
                Rn[a, b] = E[a, 0] * R[0, b] + E[a, 1] * R[1, b] + E[a, 2] * R[2, b]
        R[:, :] = Rn
        dt = 0.0
        tn = 0.0
        for k in range(3):
            t[k] += delta[3 + k]
            dt += delta[3 + k] ** 2
            tn += t[k] ** 2
        if th < 1e-13 and dt < 1e-26 * (1.0 + tn):
            return  # converged
