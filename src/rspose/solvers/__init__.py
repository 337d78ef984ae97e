"""Minimal and non-minimal solvers for rolling-shutter absolute pose and velocity.

``rs5p(x, X, s)``: five 2D-3D correspondences -> every real solution
``(R, t, v)`` of ``x ~ R X + t - s v`` (w = 0), up to eight (paper III-B).
``rs_mpoint(x, X, s)``: the same from m >= 5 correspondences (least squares on
the linear system, then the same polynomial step).
``rs5p_batch``: many minimal problems at once (parallel over samples).
Also here, one solver a module: :mod:`.p3p` (global-shutter P3P),
:mod:`.refit_rs` / :mod:`.refit_gs` (Gauss-Newton refits of ``(R, t, v)`` /
``(R, t)`` over inliers, the local optimisation of the RANSACs; their shared
step in :mod:`.gauss_newton`) and
:mod:`.polynomial` (real roots).
"""

from .rs import RSSolverInputError, degenerate_points, rs5p, rs5p_batch, rs_mpoint

__all__ = ["RSSolverInputError", "degenerate_points", "rs5p", "rs5p_batch", "rs_mpoint"]
