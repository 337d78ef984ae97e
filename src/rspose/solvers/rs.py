"""Python entry points of the rolling-shutter solver (kernel: :mod:`._rs_kernel`).

Inputs: ``x`` (m,2) normalised undistorted image points, ``X`` (m,3)
``point3D_in_world``, ``s`` (m,) observation times in seconds after the first
scanline. Each returned :class:`~rspose.model.RSPose` satisfies, for the
equations it was built from, ``x_i ~ R X_i + t - s_i v`` with ``w = 0``.

Malformed input (wrong shapes, non-finite values, too few points, all times
zero) raises :class:`RSSolverInputError`; geometrically degenerate input
(collinear or repeated points, equal times: see :func:`degenerate_points`)
gives an empty list.
"""

from __future__ import annotations

import numpy as np

from ..model import RSPose
from . import _rs_kernel as K

MAX_SOLUTIONS = K.MAX_SOLUTIONS


class RSSolverInputError(ValueError):
    """The solver's input is malformed (not merely degenerate)."""


def _check(x, X, s, m_min: int, m_exact: int | None = None):
    x = np.ascontiguousarray(x, dtype=float)
    X = np.ascontiguousarray(X, dtype=float)
    s = np.ascontiguousarray(s, dtype=float).reshape(-1)
    if x.ndim != 2 or x.shape[1] != 2:
        raise RSSolverInputError(f"x must have shape (m, 2), got {x.shape}")
    if X.ndim != 2 or X.shape[1] != 3:
        raise RSSolverInputError(f"X must have shape (m, 3), got {X.shape}")
    m = x.shape[0]
    if X.shape[0] != m or s.shape[0] != m:
        raise RSSolverInputError(f"x, X and s must have the same length, got {m}, {X.shape[0]}, {s.shape[0]}")
    if m < m_min:
        raise RSSolverInputError(f"need at least {m_min} correspondences, got {m}")
    if m_exact is not None and m != m_exact:
        raise RSSolverInputError(f"the minimal solver takes exactly {m_exact} correspondences, got {m}")
    if not (np.isfinite(x.sum()) and np.isfinite(X.sum()) and np.isfinite(s.sum())):
        raise RSSolverInputError("non-finite value (NaN or inf) in x, X or s")
    if not s.any():
        raise RSSolverInputError(
            "all observation times are zero (global shutter or readout time 0): the velocity is "
            "unobservable; use a global-shutter PnP solver"
        )
    return x, X, s


def degenerate_points(x: np.ndarray, X: np.ndarray, rel_tol: float = 1e-9) -> str | None:
    """Why the correspondences cannot determine a pose, or None.

    Collinear (or coincident) world points, or two correspondences sharing a
    world point or an image point, make the minimal problem degenerate. (For
    large sets only collinearity is checked: repeats there do no harm.)
    """
    if len(X) <= 12:
        return "collinear, coincident or repeated points" if K.degenerate_sample(x, X, rel_tol) else None
    Xc = X - X.mean(axis=0)
    sv = np.linalg.svd(Xc, compute_uv=False)
    if sv[1] <= rel_tol * max(float(sv[0]), 1e-300):
        return "world points are collinear or coincident"
    return None


def _to_poses(Rs, ts, vs, n) -> list[RSPose]:
    return [RSPose(Rs[i], ts[i], vs[i], np.zeros(3)) for i in range(n)]


def rs5p(x, X, s) -> list[RSPose]:
    """Minimal solver: 5 correspondences -> every real solution (up to 8), ``w = 0``.

    Uses nine of the ten equations (the last point's second one is left out, as
    in the paper), so every solution satisfies those nine exactly.
    """
    x, X, s = _check(x, X, s, 5, 5)
    if degenerate_points(x, X):
        return []
    Rs = np.empty((MAX_SOLUTIONS, 3, 3))
    ts = np.empty((MAX_SOLUTIONS, 3))
    vs = np.empty((MAX_SOLUTIONS, 3))
    n = K.solve_minimal(x, X, s, Rs, ts, vs)
    return _to_poses(Rs, ts, vs, n)


def rs_mpoint(x, X, s) -> list[RSPose]:
    """m >= 5 correspondences: solutions from the six smallest singular vectors of the 2m x 15 system."""
    x, X, s = _check(x, X, s, 5)
    if degenerate_points(x, X):
        return []
    Rs = np.empty((MAX_SOLUTIONS, 3, 3))
    ts = np.empty((MAX_SOLUTIONS, 3))
    vs = np.empty((MAX_SOLUTIONS, 3))
    n = K.solve_nonminimal(x, X, s, Rs, ts, vs)
    return _to_poses(Rs, ts, vs, n)


def rs5p_batch(x, X, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Many minimal problems: x (n,5,2), X (n,5,3), s (n,5).

    Returns ``R`` (n,8,3,3), ``t`` (n,8,3), ``v`` (n,8,3) and ``counts`` (n,);
    solution ``j < counts[i]`` of problem ``i`` is valid. Parallel over problems.
    """
    x = np.ascontiguousarray(np.asarray(x, dtype=float))
    X = np.ascontiguousarray(np.asarray(X, dtype=float))
    s = np.ascontiguousarray(np.asarray(s, dtype=float))
    if x.ndim != 3 or x.shape[1:] != (5, 2) or X.shape != x.shape[:1] + (5, 3) or s.shape != x.shape[:2]:
        raise RSSolverInputError(f"batch shapes must be (n,5,2), (n,5,3), (n,5); got {x.shape}, {X.shape}, {s.shape}")
    if not (np.isfinite(x).all() and np.isfinite(X).all() and np.isfinite(s).all()):
        raise RSSolverInputError("non-finite value (NaN or inf) in the batch")
    n = x.shape[0]
    Rs = np.zeros((n, MAX_SOLUTIONS, 3, 3))
    ts = np.zeros((n, MAX_SOLUTIONS, 3))
    vs = np.zeros((n, MAX_SOLUTIONS, 3))
    counts = np.zeros(n, dtype=np.int64)
    K.solve_minimal_batch(x, X, s, Rs, ts, vs, counts)
    return Rs, ts, vs, counts
