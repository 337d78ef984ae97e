"""Small numba kernels for univariate polynomials (coefficients in ascending order).

``real_roots(p, n, out)`` finds every real root of a degree-``n`` polynomial by
the derivative cascade: between consecutive real roots of ``p'`` the
polynomial is monotonic, so each such interval holds at most one root, which a
safeguarded Newton iteration finds; the roots of ``p'`` come the same way from
``p''``, down to the linear ``p^(n-1)``. All real roots lie in the Cauchy bound
``|z| <= 1 + max_i |p_i / p_n|``, and by Gauss-Lucas so do those of the
derivatives.
"""

from __future__ import annotations

import numpy as np
from numba import njit

MAX_DEGREE = 8


@njit(cache=True, inline="always", error_model="numpy")
def polyval(p, n, x):
    """Horner evaluation of ``sum_i p[i] x^i`` for ``i <= n``."""
    acc = p[n]
    for i in range(n - 1, -1, -1):
        acc = acc * x + p[i]
    return acc


@njit(cache=True, inline="always", error_model="numpy")
def polyval_deriv(p, n, x):
    """Value and first derivative of the degree-``n`` polynomial at ``x``."""
    f = p[n]
    df = 0.0
    for i in range(n - 1, -1, -1):
        df = df * x + f
        f = f * x + p[i]
    return f, df


@njit(cache=True, error_model="numpy")
def _bracketed_root(p, n, a, b, fa, fb, rtol):
    """Root of a polynomial monotonic on [a, b] with ``fa * fb <= 0`` (safeguarded Newton).

    Starts from the regula-falsi point; a Newton step leaving the current
    bracket is replaced by bisection; stops at relative step ``rtol``.
    """
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    lo, hi = a, b
    flo = fa
    x = a - fa * (b - a) / (fb - fa)
    if not (x > a and x < b):
        x = 0.5 * (a + b)
    for _ in range(200):
        f, df = polyval_deriv(p, n, x)
        if f == 0.0:
            return x
        if (f < 0.0) == (flo < 0.0):
            lo = x
            flo = f
        else:
            hi = x
        xn = x - f / df if df != 0.0 else 0.5 * (lo + hi)
        if not (xn > min(lo, hi) and xn < max(lo, hi)):
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= rtol * (1.0 + abs(x)):
            return xn
        x = xn
        if abs(hi - lo) <= 1e-16 * (1.0 + abs(x)):
            return x
    return x


@njit(cache=True, error_model="numpy")
def real_roots(p, n, out):
    """Write the real roots of ``p`` (degree ``n`` <= 8, ``p[n] != 0``) into ``out``; return their count.

    Roots are sorted ascending. Double roots may be reported once or twice.
    """
    # Monic copy and the derivative cascade: lev[j] has degree j.
    lev = np.zeros((MAX_DEGREE + 1, MAX_DEGREE + 1))
    lead = p[n]
    bound = 0.0
    for i in range(n + 1):
        lev[n, i] = p[i] / lead
        if i < n:
            bound = max(bound, abs(lev[n, i]))
    bound = 1.0 + bound
    for j in range(n - 1, 0, -1):
        for i in range(j + 1):
            lev[j, i] = lev[j + 1, i + 1] * (i + 1)
    crit = np.empty(MAX_DEGREE + 2)
    roots = np.empty(MAX_DEGREE + 1)
    # Degree 1.
    nr = 1
    roots[0] = -lev[1, 0] / lev[1, 1]
    for j in range(2, n + 1):
        # Interval endpoints: -bound, previous level's roots, +bound.
        nc = 0
        crit[nc] = -bound
        nc += 1
        for k in range(nr):
            r = roots[k]
            if r > -bound and r < bound:
                crit[nc] = r
                nc += 1
        crit[nc] = bound
        nc += 1
        nr = 0
        fa = polyval(lev[j], j, crit[0])
        for k in range(nc - 1):
            a = crit[k]
            b = crit[k + 1]
            fb = polyval(lev[j], j, b)
            if fa * fb <= 0.0 and b > a:
                roots[nr] = _bracketed_root(lev[j], j, a, b, fa, fb, 1e-15 if j == n else 1e-9)
                nr += 1
            fa = fb
    for k in range(nr):
        out[k] = roots[k]
    return nr
