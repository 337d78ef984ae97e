"""Gauss-Newton refit of the linear-velocity rolling-shutter pose ``(R, t, v)`` (w = 0) over a set of inliers.

Model. ``Y_i = R X_i + t - s_i v``, residual ``r_i = pi(Y_i) - x_i`` with
``pi(Y) = (Y1 / Y3, Y2 / Y3)``; the refit minimises ``sum_i |r_i|^2`` over the
masked points in front of the camera.

Step. Parameters ``(d, dt, dv)`` with ``R <- expm([d]_x) R`` re-linearised at
every step: ``dY/dd = -[R X]_x``, ``dY/dt = I``, ``dY/dv = -s I`` and
``dpi/dY = [[1/Y3, 0, -Y1/Y3^2], [0, 1/Y3, -Y2/Y3^2]]``; the normal equations
``(J^T J (1 + 1e-9 on the diagonal)) delta = -J^T r`` are solved and
``expm`` is Rodrigues' formula. It stops when fewer than 6 points are usable
or the step is not finite.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .gauss_newton import damped_step, pose_jacobian_rows, rotation_step_into


@njit(cache=True, error_model="numpy")
def gauss_newton_rs(x, X, s, mask, R, t, v, iters):
    """Gauss-Newton on the reprojection error of the linear-velocity model over ``mask``.

    Parameters ``(d, t, v)`` with ``R <- expm([d]_x) R`` re-linearised each step;
    ``dY/dd = -[R X]_x``, ``dY/dt = I``, ``dY/dv = -s I``. Updates R, t, v in place.
    """
    n = x.shape[0]
    H = np.empty((9, 9))
    g = np.empty(9)
    Jrow = np.empty((2, 9))
    for _ in range(iters):
        for a in range(9):
            g[a] = 0.0
            for b in range(9):
                H[a, b] = 0.0
        m = 0
        for i in range(n):
            if not mask[i]:
                continue
            rx0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2]
            rx1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2]
            rx2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2]
            y0 = rx0 + t[0] - s[i] * v[0]
            y1 = rx1 + t[1] - s[i] * v[1]
            y2 = rx2 + t[2] - s[i] * v[2]
            if y2 <= 0.0:
                continue
            m += 1
            iz = 1.0 / y2
            r0 = y0 * iz - x[i, 0]
            r1 = y1 * iz - x[i, 1]
            a0 = -y0 * iz * iz
            a1 = -y1 * iz * iz
            pose_jacobian_rows(rx0, rx1, rx2, iz, a0, a1, Jrow[0], Jrow[1])
            for k in range(3):
                Jrow[0, 6 + k] = -s[i] * Jrow[0, 3 + k]
                Jrow[1, 6 + k] = -s[i] * Jrow[1, 3 + k]
            for a in range(9):
                g[a] += Jrow[0, a] * r0 + Jrow[1, a] * r1
                for b in range(a, 9):
                    H[a, b] += Jrow[0, a] * Jrow[0, b] + Jrow[1, a] * Jrow[1, b]
        if m < 6:
            return
        delta = damped_step(H, g, 9)
        if not np.all(np.isfinite(delta)):
            return
        E = np.empty((3, 3))
        rotation_step_into(delta[0], delta[1], delta[2], E)
        Rn = E @ R
        R[:, :] = Rn
        for k in range(3):
            t[k] += delta[3 + k]
            v[k] += delta[6 + k]
