"""Minimal rolling-shutter pose with a known velocity direction: ``R``, ``t`` and the speed from 5 points.

Model. ``x_i ~ R X_i + t - s_i lam d`` (``w = 0``) with the unit direction ``d`` known (first
scanline's camera frame; for a camera on a car ``R_cam_from_ins`` times the car's forward axis,
:mod:`rspose.vehicle`) and the signed speed ``lam`` unknown: 7 degrees of freedom, ``v = lam d``.

Frame. ``Q = [e1; e2; d]`` (rows, right-handed). The ray of point ``i`` is
``h_i = Q (x_i, 1) = (p_i, q_i, r_i)`` and ``Q (R X_i + t) = (a_i, b_i, c_i)``.

Radial step. The point at its own time, ``(a_i, b_i, c_i - s_i lam)``, lies on the ray, so
``(a_i, b_i)`` is parallel to ``(p_i, q_i)`` whatever ``lam``:

    q_i a_i - p_i b_i = 0,                                                      (*)

the point lies in the plane through the camera centre spanned by ``d`` and the ray. With
``a_i = P1 . (X_i, 1)``, ``b_i = P2 . (X_i, 1)``, ``P1 = (e1^T R, e1^T t)``, ``P2 = (e2^T R, e2^T t)``,
(*) is linear and homogeneous in the 8 entries of ``(P1, P2)``; five points leave a 3-dimensional
null space ``P = sum_k b_k N_k``. Two rows of a rotation give two quadratic constraints on ``b``,

    |P1_{1:3}|^2 - |P2_{1:3}|^2 = 0,     P1_{1:3} . P2_{1:3} = 0,

two conics ``b^T C1 b = b^T C2 b = 0``, intersected through a singular member of their pencil
(:mod:`rspose.solvers.conics`): at most 4 solutions. Each is scaled to ``|P1_{1:3}| = 1``; of ``P``
and ``-P`` (the same constraints) the one that puts the sample in front (``k_i > 0`` below) is kept.

Depth step. With ``q1 = P1_{1:3}``, ``q2 = P2_{1:3}``, ``q3 = q1 x q2``, ``R = Q^T [q1; q2; q3]``; the
ray scale ``k_i = (a_i p_i + b_i q_i) / (p_i^2 + q_i^2)`` (the depth of the point at its time) and the
third coordinate give

    q3 . X_i + tau - s_i lam = k_i r_i,        tau = d^T t,

linear in ``(tau, lam)``: least squares over the sample, each equation divided by ``k_i`` (an
image-space weight). ``t = Q^T (P1_4, P2_4, tau)``, ``v = lam d``.

Planar scenes. On a plane ``n . X = c`` the null space holds the true ``P`` and the two directions
that add multiples of ``(n, -c)`` to ``P1`` or ``P2``; the two constraints still leave finitely many
solutions (as P3P does on a plane), so the solver works on a facade, where the 5-point solver of
``(R, t, v)`` (:mod:`rspose.solvers.rs`) degenerates (docs/sideways.md). World points are centred
and scaled before the null space is taken. Degenerate samples (all times equal, collinear points,
points at the image of ``d``) give no solution.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .conics import adj3, cubic_real_roots, det3, line_pair, quad_form

SAMPLE_SIZE = 5
MAX_SOLUTIONS = 4


@njit(cache=True, error_model="numpy")
def direction_frame(d, Q):
    """Rows of ``Q``: ``e1, e2, d`` with ``e1 x e2 = d`` (``d`` is normalised here)."""
    n = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    d0, d1, d2 = d[0] / n, d[1] / n, d[2] / n
    # e1 = normalise(a x d) with a the axis least aligned with d; e2 = d x e1.
    if abs(d0) <= abs(d1) and abs(d0) <= abs(d2):
        x0, x1, x2 = 0.0, -d2, d1            # (1, 0, 0) x d
    elif abs(d1) <= abs(d2):
        x0, x1, x2 = d2, 0.0, -d0            # (0, 1, 0) x d
    else:
        x0, x1, x2 = -d1, d0, 0.0            # (0, 0, 1) x d
    m = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    Q[0, 0], Q[0, 1], Q[0, 2] = x0 / m, x1 / m, x2 / m
    Q[2, 0], Q[2, 1], Q[2, 2] = d0, d1, d2
    Q[1, 0] = d1 * Q[0, 2] - d2 * Q[0, 1]
    Q[1, 1] = d2 * Q[0, 0] - d0 * Q[0, 2]
    Q[1, 2] = d0 * Q[0, 1] - d1 * Q[0, 0]


@njit(cache=True, error_model="numpy")
def _conic_points(C1, C2, B):
    """Real intersections of the conics ``b^T C1 b = b^T C2 b = 0`` into rows of ``B`` (4, 3); returns
    their number."""
    D1 = C1 / np.sqrt(np.sum(C1 * C1))
    D2 = C2 / np.sqrt(np.sum(C2 * C2))
    adj = np.empty((3, 3))
    det1 = det3(D1)
    det2 = det3(D2)
    adj3(D1, adj)
    k1 = np.sum(adj * D2.T)          # tr(adj(D1) D2)
    adj3(D2, adj)
    k2 = np.sum(adj * D1.T)          # tr(D1 adj(D2))
    roots = np.empty(3)
    use_g = abs(det2) >= abs(det1)   # D0 = D1 + g D2, or m D1 + D2 when det(D1) dominates
    if use_g:
        nr = cubic_real_roots(det2, k2, k1, det1, roots)
    else:
        nr = cubic_real_roots(det1, k1, k2, det2, roots)
    normals = np.empty((2, 3))
    best_normals = np.empty((2, 3))
    D0 = np.empty((3, 3))
    best_nl = 0
    best_q = -np.inf
    best_root = 0.0
    for k in range(nr):
        al, be = (1.0, roots[k]) if use_g else (roots[k], 1.0)
        D0[:, :] = al * D1 + be * D2
        nl, qual = line_pair(D0, normals)
        if nl > 0 and qual > best_q:
            best_q = qual
            best_nl = nl
            best_root = roots[k]
            best_normals[:, :] = normals
    if best_nl == 0:
        return 0
    # Intersect each line with the pencil member farthest from D0.
    if use_g:
        Dq = D1 if abs(best_root) >= 1.0 else D2
    else:
        Dq = D2 if abs(best_root) >= 1.0 else D1
    ea = np.empty(3)
    eb = np.empty(3)
    nb = 0
    for li in range(best_nl):
        u = best_normals[li]
        un = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        if un == 0.0:
            continue
        u0, u1, u2 = u[0] / un, u[1] / un, u[2] / un
        if abs(u0) <= abs(u1) and abs(u0) <= abs(u2):
            ea[0], ea[1], ea[2] = 0.0, -u2, u1
        elif abs(u1) <= abs(u2):
            ea[0], ea[1], ea[2] = u2, 0.0, -u0
        else:
            ea[0], ea[1], ea[2] = -u1, u0, 0.0
        ea /= np.sqrt(ea[0] * ea[0] + ea[1] * ea[1] + ea[2] * ea[2])
        eb[0] = u1 * ea[2] - u2 * ea[1]
        eb[1] = u2 * ea[0] - u0 * ea[2]
        eb[2] = u0 * ea[1] - u1 * ea[0]
        qa = quad_form(Dq, ea, ea)
        qab = quad_form(Dq, ea, eb)
        qb = quad_form(Dq, eb, eb)
        disc = qab * qab - qa * qb
        if disc < 0.0:
            continue
        sq = np.sqrt(disc)
        big_a = abs(qa) >= abs(qb)
        lead = qa if big_a else qb
        if lead == 0.0:
            continue
        qq = -(qab + sq) if qab >= 0.0 else -(qab - sq)
        rts = (qq / lead, (qb if big_a else qa) / qq if qq != 0.0 else qq / lead)
        for r in rts:
            if nb >= 4:
                break
            if big_a:      # alpha / beta = r
                B[nb] = r * ea + eb
            else:          # beta / alpha = r
                B[nb] = ea + r * eb
            nb += 1
    return nb


@njit(cache=True, error_model="numpy")
def rs_vdir_solve(xs, Xs, ss, d, Rs, ts, vs):
    """Every model ``(R, t, v = lam d)`` of 5 correspondences (module docstring) into ``Rs, ts, vs``;
    returns their number (0..4). ``xs`` (5,2) normalised, ``Xs`` (5,3) world, ``ss`` (5,) seconds,
    ``d`` (3,) the velocity direction in the camera frame."""
    m = xs.shape[0]
    Q = np.empty((3, 3))
    direction_frame(d, Q)
    dn = Q[2]
    H = np.empty((m, 3))             # rays in the Q frame
    for i in range(m):
        for r in range(3):
            H[i, r] = Q[r, 0] * xs[i, 0] + Q[r, 1] * xs[i, 1] + Q[r, 2]
    # Centre and scale the world points.
    c = np.zeros(3)
    for i in range(m):
        c += Xs[i]
    c /= m
    sc = 0.0
    for i in range(m):
        sc += np.sum((Xs[i] - c) ** 2)
    sc = np.sqrt(sc / m)
    if not sc > 0.0:
        return 0
    A = np.zeros((m, 8))
    for i in range(m):
        p, q = H[i, 0], H[i, 1]
        for k in range(3):
            xn = (Xs[i, k] - c[k]) / sc
            A[i, k] = q * xn
            A[i, 4 + k] = -p * xn
        A[i, 3] = q
        A[i, 7] = -p
    _, _, Vt = np.linalg.svd(A)
    N = Vt[5:8]                      # (3, 8) null space basis
    C1 = np.empty((3, 3))
    C2 = np.empty((3, 3))
    for k in range(3):
        for l in range(3):
            a = 0.0
            b = 0.0
            for j in range(3):
                a += N[k, j] * N[l, j] - N[k, 4 + j] * N[l, 4 + j]
                b += 0.5 * (N[k, j] * N[l, 4 + j] + N[l, j] * N[k, 4 + j])
            C1[k, l] = a
            C2[k, l] = b
    if not (np.sum(C1 * C1) > 0.0 and np.sum(C2 * C2) > 0.0):
        return 0
    Bs = np.empty((4, 3))
    nb = _conic_points(C1, C2, Bs)
    ns = 0
    Rq = np.empty((3, 3))
    kk = np.empty(m)
    for j in range(nb):
        P = Bs[j, 0] * N[0] + Bs[j, 1] * N[1] + Bs[j, 2] * N[2]
        n1 = np.sqrt(P[0] * P[0] + P[1] * P[1] + P[2] * P[2])
        if not n1 > 0.0:
            continue
        P = P / n1
        q1 = P[0:3].copy()
        q2 = P[4:7].copy()
        t1 = sc * P[3] - (q1[0] * c[0] + q1[1] * c[1] + q1[2] * c[2])
        t2 = sc * P[7] - (q2[0] * c[0] + q2[1] * c[1] + q2[2] * c[2])
        npos = 0
        for i in range(m):
            a = q1[0] * Xs[i, 0] + q1[1] * Xs[i, 1] + q1[2] * Xs[i, 2] + t1
            b = q2[0] * Xs[i, 0] + q2[1] * Xs[i, 1] + q2[2] * Xs[i, 2] + t2
            kk[i] = (a * H[i, 0] + b * H[i, 1]) / (H[i, 0] * H[i, 0] + H[i, 1] * H[i, 1])
            if kk[i] > 0.0:
                npos += 1
        if npos < m:
            if npos > 0:
                continue             # the sample straddles the camera: not a pose
            q1 = -q1
            q2 = -q2
            t1 = -t1
            t2 = -t2
            kk = -kk
        Rq[0] = q1
        Rq[1] = q2
        Rq[2, 0] = q1[1] * q2[2] - q1[2] * q2[1]
        Rq[2, 1] = q1[2] * q2[0] - q1[0] * q2[2]
        Rq[2, 2] = q1[0] * q2[1] - q1[1] * q2[0]
        for _ in range(2):           # polar Newton steps: R <- R (3 I - R^T R) / 2
            Rq = 0.5 * Rq @ (3.0 * np.eye(3) - Rq.T @ Rq)
        # (tau, lam) from  tau - s_i lam = k_i r_i - q3 . X_i, rows divided by k_i.
        h00 = 0.0
        h01 = 0.0
        h11 = 0.0
        g0 = 0.0
        g1 = 0.0
        for i in range(m):
            wgt = 1.0 / (kk[i] * kk[i])
            rhs = kk[i] * H[i, 2] - (Rq[2, 0] * Xs[i, 0] + Rq[2, 1] * Xs[i, 1] + Rq[2, 2] * Xs[i, 2])
            h00 += wgt
            h01 -= wgt * ss[i]
            h11 += wgt * ss[i] * ss[i]
            g0 += wgt * rhs
            g1 -= wgt * ss[i] * rhs
        det = h00 * h11 - h01 * h01
        if not det > 1e-12 * h00 * h11:
            continue
        tau = (h11 * g0 - h01 * g1) / det
        lam = (h00 * g1 - h01 * g0) / det
        R = Q.T @ Rq
        for r in range(3):
            Rs[ns, r, :] = R[r]
            ts[ns, r] = Q[0, r] * t1 + Q[1, r] * t2 + Q[2, r] * tau
            vs[ns, r] = lam * dn[r]
        ns += 1
    return ns


def rs_vdir(x: np.ndarray, X: np.ndarray, s: np.ndarray, d: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Python entry point: the models ``(R, t, v)`` of 5 correspondences with the velocity along ``d``."""
    x = np.ascontiguousarray(x, dtype=float).reshape(-1, 2)
    X = np.ascontiguousarray(X, dtype=float).reshape(-1, 3)
    s = np.ascontiguousarray(s, dtype=float).reshape(-1)
    d = np.ascontiguousarray(d, dtype=float).reshape(3)
    if not (len(x) == len(X) == len(s) == SAMPLE_SIZE):
        raise ValueError(f"the solver takes exactly {SAMPLE_SIZE} correspondences, got {len(x)}, {len(X)}, {len(s)}")
    if not np.linalg.norm(d) > 0:
        raise ValueError("the velocity direction d must be nonzero")
    Rs = np.empty((MAX_SOLUTIONS, 3, 3))
    ts = np.empty((MAX_SOLUTIONS, 3))
    vs = np.empty((MAX_SOLUTIONS, 3))
    n = rs_vdir_solve(x, X, s, d, Rs, ts, vs)
    return [(Rs[k].copy(), ts[k].copy(), vs[k].copy()) for k in range(n)]
