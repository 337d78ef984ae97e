"""Minimal global-shutter absolute pose (P3P) in numba, after Persson & Nordberg's
"Lambda Twist" (ECCV 2018); written from the equations below.

Problem. Three normalised image points ``x_i`` (bearings ``y_i = (x_i, 1) / |(x_i, 1)|``)
and world points ``X_i``; find every ``(R, t)`` with ``lambda_i y_i = R X_i + t``,
``lambda_i > 0``, i.e. ``x_i ~ pi(R X_i + t)``.

Depths. A rigid motion keeps distances, so with ``a_ij = |X_i - X_j|^2`` and
``b_ij = y_i . y_j`` the depths ``L = (l1, l2, l3)`` solve

    l_i^2 + l_j^2 - 2 b_ij l_i l_j = a_ij,   i.e.  L^T M_ij L = a_ij,   (ij) in {12, 13, 23}.

Eliminating the right-hand sides gives two homogeneous quadrics (conics in the
projective plane of ``L``)

    L^T D1 L = 0,  D1 = a23 M12 - a12 M23;      L^T D2 L = 0,  D2 = a23 M13 - a13 M23.

Every conic ``D0 = D1 + g D2`` of their pencil passes through their (up to four)
intersections. ``det(D1 + g D2) = 0`` is a cubic in ``g``

    det(D2) g^3 + tr(D1 adj D2) g^2 + tr(adj(D1) D2) g + det(D1) = 0,

with at least one real root; for it ``D0`` is singular, a pair of lines through
the origin: with ``e`` its null vector and ``(b1, b2)`` an orthonormal basis of
``e^perp``, ``L^T D0 L = B11 p^2 + 2 B12 p q + B22 q^2`` (``p = b1.L``,
``q = b2.L``) factors into ``(p - r1 q)(p - r2 q)`` when
``B12^2 - B11 B22 >= 0`` (a real line pair; among the real roots the one with
the best-conditioned pair is used). Each line ``u.L = 0`` lets one depth be
eliminated linearly; on the line ``D1`` and ``D2`` are proportional, so
``L^T D1 L = 0`` (or ``D2``, the larger) is a quadratic in the ratio of the
two remaining depths, and the scale follows from ``sum_ij L^T M_ij L = sum a_ij``.
Hence at most 2 x 2 = 4 solutions. Newton steps on the three distance
equations polish ``L`` (quadratic convergence).

Pose. With ``Y_i = lambda_i y_i``, ``R = [Y1-Y2, Y3-Y1, (Y1-Y2) x (Y3-Y1)]
[X1-X2, X3-X1, (X1-X2) x (X3-X1)]^{-1}`` (exactly a rotation when the
triangles are congruent; one polar Newton step ``R <- R (3 I - R^T R) / 2``
removes round-off), ``t = mean(Y) - R mean(X)``.

Degenerate samples (collinear or coincident world points, repeated rays)
give no solution.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .conics import adj3 as _adj3
from .conics import cubic_real_roots as _cubic_real_roots
from .conics import det3 as _det3
from .conics import line_pair as _line_pair
from .conics import quad_form as _quad_form

MAX_SOLUTIONS = 4
WORK_SIZE = 16 * 9 + 6 * 3 + 4 * 3 + 3   # scratch floats of p3p_solve


@njit(cache=True, error_model="numpy")
def _polish_depths(L, a12, a13, a23, b12, b13, b23, iters):
    """Newton on the three distance equations; returns the final max |residual|."""
    best = np.inf
    prev0, prev1, prev2 = L[0], L[1], L[2]
    for it in range(iters + 1):
        l1, l2, l3 = L[0], L[1], L[2]
        f0 = l1 * l1 + l2 * l2 - 2.0 * b12 * l1 * l2 - a12
        f1 = l1 * l1 + l3 * l3 - 2.0 * b13 * l1 * l3 - a13
        f2 = l2 * l2 + l3 * l3 - 2.0 * b23 * l2 * l3 - a23
        res = max(abs(f0), abs(f1), abs(f2))
        if res >= best:
            # No further progress: undo the last step.
            L[0], L[1], L[2] = prev0, prev1, prev2
            return best
        best = res
        if it == iters or res == 0.0:
            break
        # J = [[j00, j01, 0], [j10, 0, j12], [0, j21, j22]].
        j00 = 2.0 * (l1 - b12 * l2)
        j01 = 2.0 * (l2 - b12 * l1)
        j10 = 2.0 * (l1 - b13 * l3)
        j12 = 2.0 * (l3 - b13 * l1)
        j21 = 2.0 * (l2 - b23 * l3)
        j22 = 2.0 * (l3 - b23 * l2)
        det = -j00 * j12 * j21 - j01 * j10 * j22
        if det == 0.0:
            break
        # Cramer's rule for J d = f.
        d0 = (f0 * (-j12 * j21) - j01 * (f1 * j22 - j12 * f2)) / det
        d1 = (j00 * (f1 * j22 - j12 * f2) - f0 * (j10 * j22)) / det
        d2 = (-j00 * f1 * j21 - j01 * j10 * f2 + f0 * j10 * j21) / det
        prev0, prev1, prev2 = l1, l2, l3
        L[0] = l1 - d0
        L[1] = l2 - d1
        L[2] = l3 - d2
    return best


@njit(cache=True, error_model="numpy")
def p3p_kernel(x, X, Rs, ts):
    """All P3P solutions for normalised ``x`` (3,2) and world ``X`` (3,3) into ``Rs`` (4,3,3), ``ts`` (4,3).

    Returns the number of solutions (0..4). See the module docstring.
    """
    return p3p_solve(x, X, Rs, ts, np.empty(WORK_SIZE))


@njit(cache=True, error_model="numpy")
def p3p_solve(x, X, Rs, ts, work):
    """:func:`p3p_kernel` with a caller-provided scratch buffer ``work`` (``WORK_SIZE`` floats)."""
    S = work[:144].reshape((16, 3, 3))
    y = S[0]
    M12 = S[1]
    M13 = S[2]
    M23 = S[3]
    D1 = S[4]
    D2 = S[5]
    adj = S[6]
    D0 = S[7]
    Msum = S[8]
    Xm = S[9]
    Xinv = S[10]
    Ym = S[11]
    Yp = S[12]
    R = S[13]
    RtR = S[14]
    V = S[15]            # rows 0-1: the line normals of the current root
    Vb = work[144:162].reshape((6, 3))  # rows: best_normals[0..1], ea, eb, dirv, L
    Lsol = work[162:174].reshape((4, 3))
    roots = work[174:177]
    # Bearings.
    for i in range(3):
        nrm = np.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + 1.0)
        y[i, 0] = x[i, 0] / nrm
        y[i, 1] = x[i, 1] / nrm
        y[i, 2] = 1.0 / nrm
    d12_0 = X[0, 0] - X[1, 0]
    d12_1 = X[0, 1] - X[1, 1]
    d12_2 = X[0, 2] - X[1, 2]
    d13_0 = X[0, 0] - X[2, 0]
    d13_1 = X[0, 1] - X[2, 1]
    d13_2 = X[0, 2] - X[2, 2]
    d23_0 = X[1, 0] - X[2, 0]
    d23_1 = X[1, 1] - X[2, 1]
    d23_2 = X[1, 2] - X[2, 2]
    a12 = d12_0 * d12_0 + d12_1 * d12_1 + d12_2 * d12_2
    a13 = d13_0 * d13_0 + d13_1 * d13_1 + d13_2 * d13_2
    a23 = d23_0 * d23_0 + d23_1 * d23_1 + d23_2 * d23_2
    amax = max(a12, a13, a23)
    if not (amax > 0.0) or min(a12, a13, a23) <= 1e-24 * amax:
        return 0
    cr0 = d12_1 * d13_2 - d12_2 * d13_1
    cr1 = d12_2 * d13_0 - d12_0 * d13_2
    cr2 = d12_0 * d13_1 - d12_1 * d13_0
    if cr0 * cr0 + cr1 * cr1 + cr2 * cr2 <= 1e-20 * a12 * a13:
        return 0  # collinear world points
    b12 = y[0, 0] * y[1, 0] + y[0, 1] * y[1, 1] + y[0, 2] * y[1, 2]
    b13 = y[0, 0] * y[2, 0] + y[0, 1] * y[2, 1] + y[0, 2] * y[2, 2]
    b23 = y[1, 0] * y[2, 0] + y[1, 1] * y[2, 1] + y[1, 2] * y[2, 2]
    if max(b12, b13, b23) >= 1.0 - 1e-15:
        return 0  # repeated rays
    # Normalise the distances (the depths scale with sqrt(amax)).
    a12 /= amax
    a13 /= amax
    a23 /= amax
    for i in range(3):
        for j in range(3):
            M12[i, j] = 0.0
            M13[i, j] = 0.0
            M23[i, j] = 0.0
    M12[0, 0] = 1.0
    M12[1, 1] = 1.0
    M12[0, 1] = -b12
    M12[1, 0] = -b12
    M13[0, 0] = 1.0
    M13[2, 2] = 1.0
    M13[0, 2] = -b13
    M13[2, 0] = -b13
    M23[1, 1] = 1.0
    M23[2, 2] = 1.0
    M23[1, 2] = -b23
    M23[2, 1] = -b23
    n1 = 0.0
    n2 = 0.0
    for i in range(3):
        for j in range(3):
            D1[i, j] = a23 * M12[i, j] - a12 * M23[i, j]
            D2[i, j] = a23 * M13[i, j] - a13 * M23[i, j]
            Msum[i, j] = M12[i, j] + M13[i, j] + M23[i, j]
            n1 += D1[i, j] * D1[i, j]
            n2 += D2[i, j] * D2[i, j]
    if n1 == 0.0 or n2 == 0.0:
        return 0
    n1 = 1.0 / np.sqrt(n1)
    n2 = 1.0 / np.sqrt(n2)
    for i in range(3):
        for j in range(3):
            D1[i, j] *= n1
            D2[i, j] *= n2
    det1 = _det3(D1)
    det2 = _det3(D2)
    _adj3(D1, adj)
    k1 = 0.0                         # tr(adj(D1) D2)
    for i in range(3):
        for j in range(3):
            k1 += adj[i, j] * D2[j, i]
    _adj3(D2, adj)
    k2 = 0.0                         # tr(D1 adj(D2))
    for i in range(3):
        for j in range(3):
            k2 += adj[i, j] * D1[j, i]
    # D0 = alpha D1 + beta D2 with (alpha, beta) = (1, g), or (m, 1) when det(D1) dominates.
    use_g = abs(det2) >= abs(det1)
    if use_g:
        nr = _cubic_real_roots(det2, k2, k1, det1, roots)
    else:
        nr = _cubic_real_roots(det1, k1, k2, det2, roots)
    if nr == 0:
        return 0
    best_nl = 0
    best_q = -np.inf
    best_root = 0.0
    normals = V[0:2]
    best_normals = Vb[0:2]
    for k in range(nr):
        r = roots[k]
        if use_g:
            al, be = 1.0, r
        else:
            al, be = r, 1.0
        for i in range(3):
            for j in range(3):
                D0[i, j] = al * D1[i, j] + be * D2[i, j]
        nl, qual = _line_pair(D0, normals)
        if nl > 0 and qual > best_q:
            best_q = qual
            best_nl = nl
            best_root = r
            for i in range(2):
                for j in range(3):
                    best_normals[i, j] = normals[i, j]
    if best_nl == 0:
        return 0
    if use_g:
        al, be = 1.0, best_root
    else:
        al, be = best_root, 1.0
    # On a line of the pair alpha D1 = -beta D2: use the larger of the two.
    Dq = D1 if abs(be) >= abs(al) else D2
    asum = a12 + a13 + a23
    ea = Vb[2]
    eb = Vb[3]
    dirv = Vb[4]
    L = Vb[5]
    nsol = 0
    for li in range(best_nl):
        u0 = best_normals[li, 0]
        u1 = best_normals[li, 1]
        u2 = best_normals[li, 2]
        # Eliminate the depth with the largest coefficient: l_k = -(u_i l_i + u_j l_j) / u_k.
        kk = 0
        uk = u0
        if abs(u1) > abs(uk):
            kk = 1
            uk = u1
        if abs(u2) > abs(uk):
            kk = 2
            uk = u2
        if uk == 0.0:
            continue
        ii = (kk + 1) % 3
        jj = (kk + 2) % 3
        for c in range(3):
            ea[c] = 0.0
            eb[c] = 0.0
        ea[ii] = 1.0
        ea[kk] = -best_normals[li, ii] / uk
        eb[jj] = 1.0
        eb[kk] = -best_normals[li, jj] / uk
        qa = _quad_form(Dq, ea, ea)
        qab = _quad_form(Dq, ea, eb)
        qb = _quad_form(Dq, eb, eb)
        # qa s^2 + 2 qab s + qb = 0 for s = l_i / l_j (or its inverse).
        swap = abs(qa) < abs(qb)
        A2 = qb if swap else qa
        C0 = qa if swap else qb
        if A2 == 0.0:
            continue
        disc = qab * qab - A2 * C0
        if disc < 0.0:
            if disc < -1e-10 * (qa * qa + qab * qab + qb * qb):
                continue
            disc = 0.0
        sq = np.sqrt(disc)
        qq = -(qab + sq) if qab >= 0.0 else -(qab - sq)
        for ri in range(2):
            if ri == 0:
                sr = qq / A2
            else:
                sr = C0 / qq if qq != 0.0 else qq / A2
            for c in range(3):
                dirv[c] = eb[c] + sr * ea[c] if not swap else ea[c] + sr * eb[c]
            # Positive depths: all components of the same sign.
            if dirv[0] < 0.0:
                for c in range(3):
                    dirv[c] = -dirv[c]
            if not (dirv[0] > 0.0 and dirv[1] > 0.0 and dirv[2] > 0.0):
                continue
            den = _quad_form(Msum, dirv, dirv)
            if not (den > 0.0):
                continue
            sc = np.sqrt(asum / den)
            for c in range(3):
                L[c] = sc * dirv[c]
            res = _polish_depths(L, a12, a13, a23, b12, b13, b23, 5)
            if not (res < 1e-6) or L[0] <= 0.0 or L[1] <= 0.0 or L[2] <= 0.0:
                continue
            dup = False
            for q in range(nsol):
                if (abs(Lsol[q, 0] - L[0]) + abs(Lsol[q, 1] - L[1]) + abs(Lsol[q, 2] - L[2])) < 1e-12 * (L[0] + L[1] + L[2]):
                    dup = True
                    break
            if dup or nsol >= 4:
                continue
            for c in range(3):
                Lsol[nsol, c] = L[c]
            nsol += 1
    # Poses from the depths: R [X1-X2, X3-X1, (X1-X2) x (X3-X1)] = [Y1-Y2, Y3-Y1, (Y1-Y2) x (Y3-Y1)].
    sa = np.sqrt(amax)
    Xm[0, 0] = d12_0
    Xm[1, 0] = d12_1
    Xm[2, 0] = d12_2
    Xm[0, 1] = -d13_0
    Xm[1, 1] = -d13_1
    Xm[2, 1] = -d13_2
    Xm[0, 2] = -cr0          # (X1 - X2) x (X3 - X1) = -(d12 x d13)
    Xm[1, 2] = -cr1
    Xm[2, 2] = -cr2
    _adj3(Xm, Xinv)
    idet = 1.0 / _det3(Xm)
    for i in range(3):
        for j in range(3):
            Xinv[i, j] *= idet
    Xc0 = (X[0, 0] + X[1, 0] + X[2, 0]) / 3.0
    Xc1 = (X[0, 1] + X[1, 1] + X[2, 1]) / 3.0
    Xc2 = (X[0, 2] + X[1, 2] + X[2, 2]) / 3.0
    for q in range(nsol):
        for i in range(3):
            for c in range(3):
                Yp[i, c] = sa * Lsol[q, i] * y[i, c]
        for c in range(3):
            Ym[c, 0] = Yp[0, c] - Yp[1, c]
            Ym[c, 1] = Yp[2, c] - Yp[0, c]
        Ym[0, 2] = Ym[1, 0] * Ym[2, 1] - Ym[2, 0] * Ym[1, 1]
        Ym[1, 2] = Ym[2, 0] * Ym[0, 1] - Ym[0, 0] * Ym[2, 1]
        Ym[2, 2] = Ym[0, 0] * Ym[1, 1] - Ym[1, 0] * Ym[0, 1]
        for i in range(3):
            for j in range(3):
                R[i, j] = Ym[i, 0] * Xinv[0, j] + Ym[i, 1] * Xinv[1, j] + Ym[i, 2] * Xinv[2, j]
        # One polar (Newton-Schulz) step towards the nearest rotation: R <- R (3 I - R^T R) / 2.
        for i in range(3):
            for j in range(3):
                RtR[i, j] = -(R[0, i] * R[0, j] + R[1, i] * R[1, j] + R[2, i] * R[2, j])
            RtR[i, i] += 3.0
        for i in range(3):
            for j in range(3):
                Rs[q, i, j] = 0.5 * (R[i, 0] * RtR[0, j] + R[i, 1] * RtR[1, j] + R[i, 2] * RtR[2, j])
        for c in range(3):
            ts[q, c] = ((Yp[0, c] + Yp[1, c] + Yp[2, c]) / 3.0
                        - (Rs[q, c, 0] * Xc0 + Rs[q, c, 1] * Xc1 + Rs[q, c, 2] * Xc2))
    return nsol


def p3p(x, X) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every P3P solution ``(R, t)`` (up to four) with ``x_i ~ pi(R X_i + t)`` and positive depths.

    ``x`` (3,2) normalised undistorted image points, ``X`` (3,3) world points.
    Degenerate input (collinear/coincident world points, repeated rays) gives [].
    """
    x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(3, 2))
    X = np.ascontiguousarray(np.asarray(X, dtype=float).reshape(3, 3))
    if not (np.isfinite(x).all() and np.isfinite(X).all()):
        raise ValueError("non-finite value in x or X")
    Rs = np.empty((MAX_SOLUTIONS, 3, 3))
    ts = np.empty((MAX_SOLUTIONS, 3))
    n = p3p_kernel(x, X, Rs, ts)
    return [(Rs[i].copy(), ts[i].copy()) for i in range(n)]
