"""The two pieces every Gauss-Newton refit of a pose shares (numba kernels).

* :func:`damped_step`: the step ``delta`` of the normal equations
  ``(H + 1e-9 diag(H)) delta = -g``, from ``H``'s upper triangle (mirrored in place).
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
