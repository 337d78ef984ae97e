"""Gauss-Newton refit of the rolling-shutter pose with a known velocity direction: ``(R, t, lam)``, ``v = lam d``.

Model. ``Y_i = R X_i + t - s_i lam d`` (``w = 0``, ``d`` a unit vector in the first scanline's camera
frame), residual ``r_i = pi(Y_i) - x_i``; the refit minimises ``sum_i |r_i|^2`` over the masked points
in front of the camera.

Step. Parameters ``(dr, dt, dlam)`` with ``R <- expm([dr]_x) R`` re-linearised at every step:
``dY/ddr = -[R X]_x``, ``dY/dt = I``, ``dY/dlam = -s d``; normal equations as in
:mod:`rspose.solvers.refit_rs` (:func:`rspose.solvers.gauss_newton.damped_step`). The velocity on
entry is projected on ``d`` (``lam = d . v``). It stops when fewer than 4 points are usable or the
step is not finite.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .gauss_newton import damped_step, pose_jacobian_rows, rotation_step_into

N_PARAMS = 7


@njit(cache=True, error_model="numpy")
def gauss_newton_vdir(x, X, s, mask, R, t, v, iters, d):
    """Gauss-Newton on the reprojection error of ``x ~ R X + t - s lam d`` over ``mask``; updates
    ``R``, ``t`` and ``v = lam d`` in place (``d`` unit, (3,))."""
    n = x.shape[0]
    H = np.empty((N_PARAMS, N_PARAMS))
    g = np.empty(N_PARAMS)
    J = np.empty((2, N_PARAMS))
    lam = d[0] * v[0] + d[1] * v[1] + d[2] * v[2]
    for _ in range(iters):
        H[:, :] = 0.0
        g[:] = 0.0
        m = 0
        for i in range(n):
            if not mask[i]:
                continue
            rx0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2]
            rx1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2]
            rx2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2]
            sl = s[i] * lam
            y0 = rx0 + t[0] - sl * d[0]
            y1 = rx1 + t[1] - sl * d[1]
            y2 = rx2 + t[2] - sl * d[2]
            if y2 <= 0.0:
                continue
            m += 1
            iz = 1.0 / y2
            r0 = y0 * iz - x[i, 0]
            r1 = y1 * iz - x[i, 1]
            a0 = -y0 * iz * iz
            a1 = -y1 * iz * iz
            pose_jacobian_rows(rx0, rx1, rx2, iz, a0, a1, J[0], J[1])
            J[0, 6] = -s[i] * (iz * d[0] + a0 * d[2])
            J[1, 6] = -s[i] * (iz * d[1] + a1 * d[2])
            for a in range(N_PARAMS):
                g[a] += J[0, a] * r0 + J[1, a] * r1
                for b in range(a, N_PARAMS):
                    H[a, b] += J[0, a] * J[0, b] + J[1, a] * J[1, b]
        if m < 4:
            break
        delta = damped_step(H, g, N_PARAMS)
        if not np.all(np.isfinite(delta)):
            break
        E = np.empty((3, 3))
        rotation_step_into(delta[0], delta[1], delta[2], E)
        Rn = E @ R
        R[:, :] = Rn
        for k in range(3):
            t[k] += delta[3 + k]
        lam += delta[6]
    for k in range(3):
        v[k] = lam * d[k]
