"""Small numba kernels for 3 x 3 conics: determinant, adjugate, the real roots of a cubic, the
factorisation of a singular conic into a line pair, and quadratic forms.

Shared by the minimal solvers that intersect two conics through a pencil (``det(D1 + g D2) = 0``
is a cubic in ``g``; a singular member is a line pair): :mod:`rspose.solvers.p3p` and
:mod:`rspose.solvers.rs_vdir`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit(cache=True, error_model="numpy")
def adj3(A, out):
    """Adjugate (transpose of the cofactor matrix) of a 3 x 3 matrix."""
    out[0, 0] = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    out[0, 1] = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    out[0, 2] = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    out[1, 0] = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    out[1, 1] = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    out[1, 2] = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    out[2, 0] = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    out[2, 1] = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    out[2, 2] = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]


@njit(cache=True, error_model="numpy")
def cubic_real_roots(c3, c2, c1, c0, roots):
    """Real roots of ``c3 g^3 + c2 g^2 + c1 g + c0`` (Cardano / trigonometric form,
    then two Newton steps each); a negligible ``c3`` degrades to the quadratic."""
    scale = max(abs(c3), abs(c2), abs(c1), abs(c0))
    if scale == 0.0:
        return 0
    if abs(c3) <= 1e-14 * scale:
        # Quadratic c2 g^2 + c1 g + c0 (the third root is at infinity).
        if abs(c2) <= 1e-14 * scale:
            if c1 == 0.0:
                return 0
            roots[0] = -c0 / c1
            return 1
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc < 0.0:
            return 0
        sq = np.sqrt(disc)
        qq = -0.5 * (c1 + sq if c1 >= 0.0 else c1 - sq)
        roots[0] = qq / c2
        if qq != 0.0:
            roots[1] = c0 / qq
            return 2
        return 1
    p2 = c2 / c3
    p1 = c1 / c3
    p0 = c0 / c3
    # g = y - p2 / 3:  y^3 + p y + q = 0.
    sh = p2 / 3.0
    p = p1 - p2 * sh
    q = 2.0 * sh * sh * sh - sh * p1 + p0
    disc = 0.25 * q * q + p * p * p / 27.0
    nr = 0
    if disc > 0.0:
        sq = np.sqrt(disc)
        w = -0.5 * q - sq if q >= 0.0 else -0.5 * q + sq
        u = np.cbrt(w)
        y = u - p / (3.0 * u) if u != 0.0 else 0.0
        roots[0] = y - sh
        nr = 1
    elif p == 0.0:
        roots[0] = -sh
        nr = 1
    else:
        m = 2.0 * np.sqrt(-p / 3.0)
        arg = 3.0 * q / (p * m)
        arg = min(1.0, max(-1.0, arg))
        th = np.arccos(arg) / 3.0
        for k in range(3):
            roots[k] = m * np.cos(th - 2.0 * np.pi * k / 3.0) - sh
        nr = 3
    for k in range(nr):
        g = roots[k]
        for _ in range(2):
            f = ((g + p2) * g + p1) * g + p0
            df = (3.0 * g + 2.0 * p2) * g + p1
            if df == 0.0:
                break
            g -= f / df
        roots[k] = g
    return nr


@njit(cache=True, error_model="numpy")
def line_pair(D0, normals):
    """Factor the singular symmetric ``D0`` into plane normals ``u`` with ``u.L = 0``.

    Returns (number of normals 0..2, quality in [0, 1]: the normalised
    discriminant, 0 when the conic is (nearly) a double line or not a real pair).
    """
    # Null vector: the largest cross product of two rows.
    best = -1.0
    e0 = 0.0
    e1 = 0.0
    e2 = 0.0
    for (i, j) in ((0, 1), (0, 2), (1, 2)):
        c0 = D0[i, 1] * D0[j, 2] - D0[i, 2] * D0[j, 1]
        c1 = D0[i, 2] * D0[j, 0] - D0[i, 0] * D0[j, 2]
        c2 = D0[i, 0] * D0[j, 1] - D0[i, 1] * D0[j, 0]
        nn = c0 * c0 + c1 * c1 + c2 * c2
        if nn > best:
            best = nn
            e0, e1, e2 = c0, c1, c2
    fro2 = 0.0
    for i in range(3):
        for j in range(3):
            fro2 += D0[i, j] * D0[i, j]
    if fro2 == 0.0:
        return 0, 0.0
    if best <= 1e-24 * fro2 * fro2:
        # Rank <= 1: D0 = sigma u u^T, a double plane u.L = 0 (the largest row).
        k = 0
        bn = -1.0
        for i in range(3):
            rn = D0[i, 0] ** 2 + D0[i, 1] ** 2 + D0[i, 2] ** 2
            if rn > bn:
                bn = rn
                k = i
        normals[0, 0] = D0[k, 0]
        normals[0, 1] = D0[k, 1]
        normals[0, 2] = D0[k, 2]
        return 1, 0.0
    en = np.sqrt(best)
    e0 /= en
    e1 /= en
    e2 /= en
    # Orthonormal basis (b1, b2) of e^perp: cross with the least aligned axis.
    if abs(e0) <= abs(e1) and abs(e0) <= abs(e2):
        a0, a1, a2 = 0.0, -e2, e1      # e x (1, 0, 0)
    elif abs(e1) <= abs(e2):
        a0, a1, a2 = e2, 0.0, -e0      # e x (0, 1, 0)
    else:
        a0, a1, a2 = -e1, e0, 0.0      # e x (0, 0, 1)
    an = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0 /= an
    a1 /= an
    a2 /= an
    c0 = e1 * a2 - e2 * a1
    c1 = e2 * a0 - e0 * a2
    c2 = e0 * a1 - e1 * a0
    # B = [b1 b2]^T D0 [b1 b2].
    Da0 = D0[0, 0] * a0 + D0[0, 1] * a1 + D0[0, 2] * a2
    Da1 = D0[1, 0] * a0 + D0[1, 1] * a1 + D0[1, 2] * a2
    Da2 = D0[2, 0] * a0 + D0[2, 1] * a1 + D0[2, 2] * a2
    Dc0 = D0[0, 0] * c0 + D0[0, 1] * c1 + D0[0, 2] * c2
    Dc1 = D0[1, 0] * c0 + D0[1, 1] * c1 + D0[1, 2] * c2
    Dc2 = D0[2, 0] * c0 + D0[2, 1] * c1 + D0[2, 2] * c2
    B11 = a0 * Da0 + a1 * Da1 + a2 * Da2
    B12 = a0 * Dc0 + a1 * Dc1 + a2 * Dc2
    B22 = c0 * Dc0 + c1 * Dc1 + c2 * Dc2
    bs = B11 * B11 + 2.0 * B12 * B12 + B22 * B22
    if bs == 0.0:
        return 0, 0.0
    disc = B12 * B12 - B11 * B22
    quality = disc / bs
    if disc < 0.0:
        if disc < -1e-10 * bs:
            return 0, quality   # a real point, not a real line pair
        disc = 0.0
    sq = np.sqrt(disc)
    if abs(B11) >= abs(B22):
        # p = r q:  B11 r^2 + 2 B12 r + B22 = 0;  u = b1 - r b2.
        if B11 == 0.0:
            return 0, quality
        qq = -(B12 + sq) if B12 >= 0.0 else -(B12 - sq)
        r1 = qq / B11
        r2 = B22 / qq if qq != 0.0 else r1
        for k, r in enumerate((r1, r2)):
            normals[k, 0] = a0 - r * c0
            normals[k, 1] = a1 - r * c1
            normals[k, 2] = a2 - r * c2
    else:
        # q = r p:  B22 r^2 + 2 B12 r + B11 = 0;  u = b2 - r b1.
        qq = -(B12 + sq) if B12 >= 0.0 else -(B12 - sq)
        r1 = qq / B22
        r2 = B11 / qq if qq != 0.0 else r1
        for k, r in enumerate((r1, r2)):
            normals[k, 0] = c0 - r * a0
            normals[k, 1] = c1 - r * a1
            normals[k, 2] = c2 - r * a2
    return 2, quality


@njit(cache=True, error_model="numpy")
def quad_form(D, u, w):
    """``u^T D w`` for a 3 x 3 ``D``."""
    s = 0.0
    for i in range(3):
        for j in range(3):
            s += u[i] * D[i, j] * w[j]
    return s
