"""Numba kernel of the rolling-shutter pose-and-velocity solver (R, t, v; w = 0).

Equations. For a normalised image point ``(u, v)`` seen at time ``s``,
``Y = R X + t - s v`` must satisfy ``u Y3 - Y1 = 0`` and ``v Y3 - Y2 = 0``
(paper Eq. 3): two rows of a linear system ``A y = 0`` in
``y = (vec R (row-major), t, v)`` (paper Eq. 4-5). The solver works on any
9 x 15 such system ``A9`` (nine of the ten rows of five points, or the nine
dominant right singular directions of the 2m rows of m points).

Elimination. ``t`` and ``v`` enter linearly: with ``N`` (3 x 9) spanning the
left null space of the t/v block, ``N A9_R vec(R) = 0``. With the Cayley
parametrisation ``R = Rc(c) / (1 + |c|^2)`` (``Rc`` quadratic in ``c``) these
are three quadrics in ``c = (x, y, z)`` with at most 2^3 = 8 solutions.

Three quadrics. Row reduction on their constant (x^2, xy, y^2) block gives
``x^2 = L0, xy = L1, y^2 = L2`` with ``L_k`` linear in (x, y, 1) and
polynomial in ``z``. The syzygies ``x L1 = y L0`` and ``y L1 = x L2`` give
two equations E1, E2 linear in (x, y, 1); with ``y E1`` (reduced the same way)
they form a 3 x 3 polynomial matrix whose determinant is a degree-8 polynomial
in ``z``; its real roots give ``z``, the matrix's null vector gives ``(x, y)``,
and Newton steps on the three quadrics polish ``c``. Then ``t, v`` follow by
least squares from the t/v block (exact for the nine rows).

Chart. The Cayley map is singular at 180-degree rotations, so the problem is
solved for ``R' = R R0^T`` with world points ``R0 X``; the first chart is the
identity and, if the reduction is ill-conditioned there, two more are tried.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .polynomial import real_roots

MAX_SOLUTIONS = 8

# Cayley matrix Rc(c) = (1 - c.c) I + 2 [c]_x + 2 c c^T as vec(Rc) = B @ m(c) with
# monomials m = [x^2, xy, y^2, xz, x, yz, y, z^2, z, 1].
_B = np.zeros((9, 10))
for (_r, _c), _entries in {
    (0, 0): [(0, 1), (2, -1), (7, -1), (9, 1)],
    (0, 1): [(1, 2), (8, -2)],
    (0, 2): [(3, 2), (6, 2)],
    (1, 0): [(1, 2), (8, 2)],
    (1, 1): [(0, -1), (2, 1), (7, -1), (9, 1)],
    (1, 2): [(5, 2), (4, -2)],
    (2, 0): [(3, 2), (6, -2)],
    (2, 1): [(5, 2), (4, 2)],
    (2, 2): [(0, -1), (2, -1), (7, 1), (9, 1)],
}.items():
    for _m, _val in _entries:
        _B[3 * _r + _c, _m] += _val
CAYLEY_B = _B

# Charts tried in order: identity, then 180 degrees about x and about y rotated
# slightly off-axis so they are generic.
_CHARTS = np.zeros((3, 3, 3))
_CHARTS[0] = np.eye(3)
_CHARTS[1] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
_CHARTS[2] = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])


@njit(cache=True, error_model="numpy")
def build_rows(x, X, s, A):
    """Fill ``A`` (2m x 15) with the two equations of each of the m points."""
    m = x.shape[0]
    for i in range(m):
        u = x[i, 0]
        w = x[i, 1]
        si = s[i]
        r = 2 * i
        for k in range(15):
            A[r, k] = 0.0
            A[r + 1, k] = 0.0
        for k in range(3):
            A[r, k] = -X[i, k]
            A[r, 6 + k] = u * X[i, k]
            A[r + 1, 3 + k] = -X[i, k]
            A[r + 1, 6 + k] = w * X[i, k]
        A[r, 9] = -1.0
        A[r, 11] = u
        A[r, 12] = si
        A[r, 14] = -u * si
        A[r + 1, 10] = -1.0
        A[r + 1, 11] = w
        A[r + 1, 13] = si
        A[r + 1, 14] = -w * si


@njit(cache=True, error_model="numpy")
def _householder_qr(M, Qfull):
    """In-place Householder QR of M (r x c, r > c); Qfull (r x r) receives Q. M becomes R (upper)."""
    r, c = M.shape
    for i in range(r):
        for j in range(r):
            Qfull[i, j] = 1.0 if i == j else 0.0
    vvec = np.empty(r)
    for k in range(c):
        norm = 0.0
        for i in range(k, r):
            norm += M[i, k] * M[i, k]
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if M[k, k] >= 0 else norm
        for i in range(r):
            vvec[i] = 0.0
        for i in range(k, r):
            vvec[i] = M[i, k]
        vvec[k] -= alpha
        vn = 0.0
        for i in range(k, r):
            vn += vvec[i] * vvec[i]
        if vn == 0.0:
            continue
        # M <- H M
        for j in range(k, c):
            d = 0.0
            for i in range(k, r):
                d += vvec[i] * M[i, j]
            f = 2.0 * d / vn
            for i in range(k, r):
                M[i, j] -= f * vvec[i]
        # Q <- Q H
        for i in range(r):
            d = 0.0
            for j in range(k, r):
                d += Qfull[i, j] * vvec[j]
            f = 2.0 * d / vn
            for j in range(k, r):
                Qfull[i, j] -= f * vvec[j]


@njit(cache=True, inline="always", error_model="numpy")
def _pmul(a, na, b, nb, out):
    """out[0..na+nb] = a * b (degrees na, nb)."""
    for i in range(na + nb + 1):
        out[i] = 0.0
    for i in range(na + 1):
        ai = a[i]
        for j in range(nb + 1):
            out[i + j] += ai * b[j]


@njit(cache=True, error_model="numpy")
def _lin_sub(cx2, cxy, cy2, cx, cy, c1, al, be, ga, deg_in, outX, outY, outC):
    """Reduce cx2 x^2 + cxy xy + cy2 y^2 + cx x + cy y + c1 (coefficients polynomials in z of
    degree <= deg_in, length-9 arrays) with x^2 = L0, xy = L1, y^2 = L2, L_k = al_k x + be_k y + ga_k."""
    tmp = np.zeros(12)
    for i in range(9):
        outX[i] = cx[i]
        outY[i] = cy[i]
        outC[i] = c1[i]
    for k in range(3):
        if k == 0:
            ck = cx2
        elif k == 1:
            ck = cxy
        else:
            ck = cy2
        _pmul(ck, deg_in, al[k], 1, tmp)
        for i in range(min(deg_in + 2, 9)):
            outX[i] += tmp[i]
        _pmul(ck, deg_in, be[k], 1, tmp)
        for i in range(min(deg_in + 2, 9)):
            outY[i] += tmp[i]
        _pmul(ck, deg_in, ga[k], 2, tmp)
        for i in range(min(deg_in + 3, 9)):
            outC[i] += tmp[i]


@njit(cache=True, error_model="numpy")
def _quadric_residual(Cp, x, y, z, F, J):
    """F = Cp @ m(c) and its Jacobian J (3x3) at c = (x, y, z)."""
    for i in range(3):
        c = Cp[i]
        F[i] = (c[0] * x * x + c[1] * x * y + c[2] * y * y + c[3] * x * z + c[4] * x
                + c[5] * y * z + c[6] * y + c[7] * z * z + c[8] * z + c[9])
        J[i, 0] = 2.0 * c[0] * x + c[1] * y + c[3] * z + c[4]
        J[i, 1] = c[1] * x + 2.0 * c[2] * y + c[5] * z + c[6]
        J[i, 2] = c[3] * x + c[5] * y + 2.0 * c[7] * z + c[8]


@njit(cache=True, inline="always", error_model="numpy")
def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


@njit(cache=True, error_model="numpy")
def _solve3(J, F, d):
    """d = J^{-1} F by Cramer's rule; returns False if singular."""
    det = _det3(J[0, 0], J[0, 1], J[0, 2], J[1, 0], J[1, 1], J[1, 2], J[2, 0], J[2, 1], J[2, 2])
    if det == 0.0 or not np.isfinite(det):
        return False
    d[0] = _det3(F[0], J[0, 1], J[0, 2], F[1], J[1, 1], J[1, 2], F[2], J[2, 1], J[2, 2]) / det
    d[1] = _det3(J[0, 0], F[0], J[0, 2], J[1, 0], F[1], J[1, 2], J[2, 0], F[2], J[2, 2]) / det
    d[2] = _det3(J[0, 0], J[0, 1], F[0], J[1, 0], J[1, 1], F[1], J[2, 0], J[2, 1], F[2]) / det
    return True


@njit(cache=True, error_model="numpy")
def _solve_chart(A9, R0, Rs, ts, vs, cond_out):
    """Solve in one chart; world points are pre-rotated by R0 (R = R' R0). Returns #solutions or -1."""
    # Rotate the R-block: coefficient of R'_jk for world point R0 X is sum over the same rows.
    # A9_R vec(R) with R = R' R0  <=>  A9_R' = A9_R (I kron R0^T) in row-major vec.
    AR = np.empty((9, 9))
    for r in range(9):
        for j in range(3):
            for k in range(3):
                acc = 0.0
                for l in range(3):
                    acc += A9[r, 3 * j + l] * R0[k, l]
                AR[r, 3 * j + k] = acc
    Atv = np.empty((9, 6))
    for r in range(9):
        for k in range(6):
            Atv[r, k] = A9[r, 9 + k]
    Q = np.empty((9, 9))
    Rqr = Atv.copy()
    _householder_qr(Rqr, Q)
    # Rank check of the t/v block.
    dmax = 0.0
    dmin = np.inf
    for k in range(6):
        d = abs(Rqr[k, k])
        dmax = max(dmax, d)
        dmin = min(dmin, d)
    if not (dmin > 1e-12 * dmax) or dmax == 0.0:
        return -1
    # C = N AR B with N = Q[:, 6:9]^T.
    NAR = np.zeros((3, 9))
    for i in range(3):
        for k in range(9):
            acc = 0.0
            for r in range(9):
                acc += Q[r, 6 + i] * AR[r, k]
            NAR[i, k] = acc
    C = np.zeros((3, 10))
    for i in range(3):
        for m in range(10):
            acc = 0.0
            for k in range(9):
                acc += NAR[i, k] * CAYLEY_B[k, m]
            C[i, m] = acc
    # Row-reduce on the constant (x^2, xy, y^2) block: Cp = G^{-1} C.
    G = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            G[i, j] = C[i, j]
    gscale = 0.0
    for i in range(3):
        for j in range(3):
            gscale = max(gscale, abs(G[i, j]))
    if gscale == 0.0:
        return -1
    detG = (G[0, 0] * (G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1])
            - G[0, 1] * (G[1, 0] * G[2, 2] - G[1, 2] * G[2, 0])
            + G[0, 2] * (G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]))
    cond = abs(detG) / gscale**3
    cond_out[0] = cond
    if not (cond > 1e-14):
        return -1
    Ginv = np.empty((3, 3))
    Ginv[0, 0] = (G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1]) / detG
    Ginv[0, 1] = (G[0, 2] * G[2, 1] - G[0, 1] * G[2, 2]) / detG
    Ginv[0, 2] = (G[0, 1] * G[1, 2] - G[0, 2] * G[1, 1]) / detG
    Ginv[1, 0] = (G[1, 2] * G[2, 0] - G[1, 0] * G[2, 2]) / detG
    Ginv[1, 1] = (G[0, 0] * G[2, 2] - G[0, 2] * G[2, 0]) / detG
    Ginv[1, 2] = (G[0, 2] * G[1, 0] - G[0, 0] * G[1, 2]) / detG
    Ginv[2, 0] = (G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]) / detG
    Ginv[2, 1] = (G[0, 1] * G[2, 0] - G[0, 0] * G[2, 1]) / detG
    Ginv[2, 2] = (G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]) / detG
    Cp = np.zeros((3, 10))
    for i in range(3):
        for m in range(10):
            acc = 0.0
            for j in range(3):
                acc += Ginv[i, j] * C[j, m]
            Cp[i, m] = acc
    # L_k = al_k x + be_k y + ga_k, polynomials in z (length-9 arrays, ascending).
    al = np.zeros((3, 9))
    be = np.zeros((3, 9))
    ga = np.zeros((3, 9))
    for k in range(3):
        al[k, 0] = -Cp[k, 4]
        al[k, 1] = -Cp[k, 3]
        be[k, 0] = -Cp[k, 6]
        be[k, 1] = -Cp[k, 5]
        ga[k, 0] = -Cp[k, 9]
        ga[k, 1] = -Cp[k, 8]
        ga[k, 2] = -Cp[k, 7]
    zero = np.zeros(9)
    # E1 = x L1 - y L0 = al1 x^2 + (be1 - al0) xy - be0 y^2 + ga1 x - ga0 y
    c_xy = be[1] - al[0]
    E1x = np.zeros(9)
    E1y = np.zeros(9)
    E1c = np.zeros(9)
    _lin_sub(al[1], c_xy, -be[0], ga[1], -ga[0], zero, al, be, ga, 2, E1x, E1y, E1c)
    # E2 = y L1 - x L2 = -al2 x^2 + (al1 - be2) xy + be1 y^2 - ga2 x + ga1 y
    E2x = np.zeros(9)
    E2y = np.zeros(9)
    E2c = np.zeros(9)
    _lin_sub(-al[2], al[1] - be[2], be[1], -ga[2], ga[1], zero, al, be, ga, 2, E2x, E2y, E2c)
    # E3 = y E1 = E1x xy + E1y y^2 + E1c y   (E1x, E1y degree 2, E1c degree 3)
    E3x = np.zeros(9)
    E3y = np.zeros(9)
    E3c = np.zeros(9)
    _lin_sub(zero, E1x, E1y, zero, E1c, zero, al, be, ga, 3, E3x, E3y, E3c)
    # det [E1; E2; E3] (degree 8).
    t1 = np.zeros(12)
    t2 = np.zeros(12)
    t3 = np.zeros(12)
    det = np.zeros(12)
    # E1x (E2y E3c - E2c E3y)
    _pmul(E2y, 2, E3c, 4, t1)
    _pmul(E2c, 3, E3y, 3, t2)
    for i in range(7):
        t1[i] -= t2[i]
    _pmul(E1x, 2, t1, 6, t3)
    for i in range(9):
        det[i] += t3[i]
    # - E1y (E2x E3c - E2c E3x)
    _pmul(E2x, 2, E3c, 4, t1)
    _pmul(E2c, 3, E3x, 3, t2)
    for i in range(7):
        t1[i] -= t2[i]
    _pmul(E1y, 2, t1, 6, t3)
    for i in range(9):
        det[i] -= t3[i]
    # + E1c (E2x E3y - E2y E3x)
    _pmul(E2x, 2, E3y, 3, t1)
    _pmul(E2y, 2, E3x, 3, t2)
    for i in range(6):
        t1[i] -= t2[i]
    _pmul(E1c, 3, t1, 5, t3)
    for i in range(9):
        det[i] += t3[i]
    pscale = 0.0
    for i in range(9):
        pscale = max(pscale, abs(det[i]))
    if pscale == 0.0 or not np.isfinite(pscale):
        return -1
    deg = 8
    while deg > 0 and abs(det[deg]) <= 1e-13 * pscale:
        deg -= 1
    if deg == 0:
        return 0
    zs = np.empty(9)
    nz = real_roots(det, deg, zs)
    # Back-substitution.
    F = np.empty(3)
    J = np.empty((3, 3))
    dlt = np.empty(3)
    nsol = 0
    rowsM = np.empty((3, 3))
    polys = np.empty((9, 9))
    for i in range(9):
        polys[0, i] = E1x[i]
        polys[1, i] = E1y[i]
        polys[2, i] = E1c[i]
        polys[3, i] = E2x[i]
        polys[4, i] = E2y[i]
        polys[5, i] = E2c[i]
        polys[6, i] = E3x[i]
        polys[7, i] = E3y[i]
        polys[8, i] = E3c[i]
    Rp = np.empty((3, 3))
    rhs = np.empty(9)
    qtb = np.empty(6)
    sol = np.empty(6)
    for iz in range(nz):
        z = zs[iz]
        # Evaluate the 3x3 matrix at z.
        for q in range(9):
            acc = 0.0
            for i in range(8, -1, -1):
                acc = acc * z + polys[q, i]
            rowsM[q // 3, q % 3] = acc
        best = -1.0
        nx = 0.0
        ny = 0.0
        nw = 0.0
        for (a, b) in ((0, 1), (0, 2), (1, 2)):
            cx = rowsM[a, 1] * rowsM[b, 2] - rowsM[a, 2] * rowsM[b, 1]
            cy = rowsM[a, 2] * rowsM[b, 0] - rowsM[a, 0] * rowsM[b, 2]
            cw = rowsM[a, 0] * rowsM[b, 1] - rowsM[a, 1] * rowsM[b, 0]
            nrm = cx * cx + cy * cy + cw * cw
            if nrm > best:
                best = nrm
                nx = cx
                ny = cy
                nw = cw
        if nw == 0.0 or not np.isfinite(nw):
            continue
        x = nx / nw
        y = ny / nw
        # Newton polish on the three quadrics.
        for _ in range(3):
            _quadric_residual(Cp, x, y, z, F, J)
            if not _solve3(J, F, dlt):
                break
            x -= dlt[0]
            y -= dlt[1]
            z -= dlt[2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            continue
        # R' = Rc(c) / (1 + |c|^2), R = R' R0.
        nrm = 1.0 + x * x + y * y + z * z
        Rp[0, 0] = (1.0 + x * x - y * y - z * z) / nrm
        Rp[0, 1] = 2.0 * (x * y - z) / nrm
        Rp[0, 2] = 2.0 * (x * z + y) / nrm
        Rp[1, 0] = 2.0 * (x * y + z) / nrm
        Rp[1, 1] = (1.0 - x * x + y * y - z * z) / nrm
        Rp[1, 2] = 2.0 * (y * z - x) / nrm
        Rp[2, 0] = 2.0 * (x * z - y) / nrm
        Rp[2, 1] = 2.0 * (y * z + x) / nrm
        Rp[2, 2] = (1.0 - x * x - y * y + z * z) / nrm
        for j in range(3):
            for k in range(3):
                acc = 0.0
                for l in range(3):
                    acc += Rp[j, l] * R0[l, k]
                Rs[nsol, j, k] = acc
        # t, v: least squares Rqr [t; v] = -Q^T (A9_R vec R) (first six rows).
        for r in range(9):
            acc = 0.0
            for k in range(9):
                acc += A9[r, k] * Rs[nsol, k // 3, k % 3]
            rhs[r] = -acc
        for k in range(6):
            acc = 0.0
            for r in range(9):
                acc += Q[r, k] * rhs[r]
            qtb[k] = acc
        for k in range(5, -1, -1):
            acc = qtb[k]
            for j in range(k + 1, 6):
                acc -= Rqr[k, j] * sol[j]
            sol[k] = acc / Rqr[k, k]
        for k in range(3):
            ts[nsol, k] = sol[k]
            vs[nsol, k] = sol[3 + k]
        nsol += 1
        if nsol == MAX_SOLUTIONS:
            break
    return nsol


@njit(cache=True, error_model="numpy")
def solve_a9(A9, Rs, ts, vs):
    """All real solutions (R, t, v) of the 9x15 system ``A9 y = 0`` with R a rotation; returns the count."""
    cond = np.zeros(1)
    best_chart = -1
    best_cond = -1.0
    for ch in range(_CHARTS.shape[0]):
        n = _solve_chart(A9, _CHARTS[ch], Rs, ts, vs, cond)
        if n >= 0 and cond[0] > 1e-6:
            return n
        if n >= 0 and cond[0] > best_cond:
            best_cond = cond[0]
            best_chart = ch
    if best_chart < 0:
        return 0
    n = _solve_chart(A9, _CHARTS[best_chart], Rs, ts, vs, cond)
    return max(n, 0)


@njit(cache=True, error_model="numpy")
def degenerate_sample(x, X, rel_tol):
    """True if the world points are collinear/coincident or two correspondences repeat."""
    m = X.shape[0]
    scale = 0.0
    for i in range(1, m):
        for k in range(3):
            scale = max(scale, abs(X[i, k] - X[0, k]))
    if scale == 0.0:
        return True
    for i in range(m):
        for j in range(i + 1, m):
            dX = abs(X[i, 0] - X[j, 0]) + abs(X[i, 1] - X[j, 1]) + abs(X[i, 2] - X[j, 2])
            dx = abs(x[i, 0] - x[j, 0]) + abs(x[i, 1] - x[j, 1])
            if dX <= rel_tol * scale or dx <= 1e-12:
                return True
    # Collinear: every (X_j - X_0) x (X_k - X_0) vanishes.
    best = 0.0
    for j in range(1, m):
        a0 = X[j, 0] - X[0, 0]
        a1 = X[j, 1] - X[0, 1]
        a2 = X[j, 2] - X[0, 2]
        for k in range(j + 1, m):
            b0 = X[k, 0] - X[0, 0]
            b1 = X[k, 1] - X[0, 1]
            b2 = X[k, 2] - X[0, 2]
            c0 = a1 * b2 - a2 * b1
            c1 = a2 * b0 - a0 * b2
            c2 = a0 * b1 - a1 * b0
            best = max(best, abs(c0) + abs(c1) + abs(c2))
    return best <= rel_tol * scale * scale


@njit(cache=True, error_model="numpy")
def solve_minimal(x, X, s, Rs, ts, vs):
    """Five points: nine of their ten equations (the last is dropped, as in the paper)."""
    A = np.empty((10, 15))
    build_rows(x, X, s, A)
    return solve_a9(A[:9], Rs, ts, vs)


@njit(cache=True, error_model="numpy")
def solve_nonminimal(x, X, s, Rs, ts, vs):
    """m >= 5 points: the nine dominant right singular directions of the 2m x 15 system."""
    m = x.shape[0]
    A = np.empty((2 * m, 15))
    build_rows(x, X, s, A)
    _, S, Vt = np.linalg.svd(A, full_matrices=False)
    A9 = np.empty((9, 15))
    for r in range(9):
        for k in range(15):
            A9[r, k] = S[r] * Vt[r, k]
    return solve_a9(A9, Rs, ts, vs)


@njit(cache=True, parallel=True, error_model="numpy")
def solve_minimal_batch(x, X, s, Rs, ts, vs, counts):
    """Batched minimal solves: x (n,5,2), X (n,5,3), s (n,5) -> Rs (n,8,3,3), ts/vs (n,8,3), counts (n,)."""
    n = x.shape[0]
    for i in prange(n):
        counts[i] = solve_minimal(x[i], X[i], s[i], Rs[i], ts[i], vs[i])
