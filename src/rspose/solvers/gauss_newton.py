"""The two pieces every Gauss-Newton refit of a pose shares (numba kernels).

* :func:`damped_step`: the step ``delta`` of the normal equations
  ``(H + 1e-9 diag(H)) delta = -g``, from ``H``'s upper triangle (mirrored in place).
* :func:`pose_jacobian_rows`: columns 0-5 of the two rows of ``d pi(Y) / d(dr, t)`` for
  ``Y = expm([dr]_x) R X + t + ...`` at ``dr = 0``: with ``iz = 1 / Y3``, ``a_k = -Y_k / Y3^2``,
  ``dpi/dY = [[iz, 0, a0], [0, iz, a1]]``, ``dY/ddr = -[R X]_x``, ``dY/dt = I``.
* :func:`rotation_step_into`: Rodrigues' formula ``E = expm([d]_x) = I + a [d]_x + b [d]_x^2``
  with ``a = sin|d| / |d|``, ``b = (1 - cos|d|) / |d|^2`` (``a = 1, b = 1/2`` for
  ``|d| <= 1e-12``), written into ``E``; returns ``|d|``. The refit then applies
  ``R <- E R``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def damped_step(H, g, n):
    """``delta`` (n,) with ``(H + 1e-9 diag(H)) delta = -g``; ``H``'s lower triangle is overwritten."""
    for a in range(n):
        for b in range(a):
            H[a, b] = H[b, a]
        H[a, a] *= 1.0 + 1e-9
    return np.linalg.solve(H, -g)


@njit(cache=True, error_model="numpy")
def rotation_step_into(kx, ky, kz, E):
    """``E = expm([d]_x)`` for ``d = (kx, ky, kz)`` (Rodrigues); returns ``|d|``."""
    th = np.sqrt(kx ** 2 + ky ** 2 + kz ** 2)
    if th > 1e-12:
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / (th * th)
    else:
        a = 1.0
        b = 0.5
    E[0, 0] = 1.0 - b * (ky * ky + kz * kz)
    E[0, 1] = -a * kz + b * kx * ky
    E[0, 2] = a * ky + b * kx * kz
    E[1, 0] = a * kz + b * kx * ky
    E[1, 1] = 1.0 - b * (kx * kx + kz * kz)
    E[1, 2] = -a * kx + b * ky * kz
    E[2, 0] = -a * ky + b * kx * kz
    E[2, 1] = a * kx + b * ky * kz
    E[2, 2] = 1.0 - b * (kx * kx + ky * ky)
    return th


@njit(cache=True, inline="always", error_model="numpy")
def pose_jacobian_rows(rx0, rx1, rx2, iz, a0, a1, J0, J1):
    """Fill ``J0[0:6]``, ``J1[0:6]`` (rows of ``u`` and ``v``) with ``d pi / d(dr, t)`` (module docstring);
    ``(rx0, rx1, rx2) = R X``."""
    J0[0] = a0 * rx1
    J0[1] = iz * rx2 - a0 * rx0
    J0[2] = -iz * rx1
    J1[0] = -iz * rx2 + a1 * rx1
    J1[1] = -a1 * rx0
    J1[2] = iz * rx0
    J0[3] = iz
    J0[4] = 0.0
    J0[5] = a0
    J1[3] = 0.0
    J1[4] = iz
    J1[5] = a1
