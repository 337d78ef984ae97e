"""Rotation and rigid-transform utilities.

Conventions (used throughout rspose):

* Transforms are named ``target_from_source``: ``cam_from_world`` maps a point
  in world coordinates to camera coordinates, ``X_cam = R @ X_world + t``.
* Quaternions are **scalar-first** ``(qw, qx, qy, qz)``, Hamilton convention,
  unit norm.
* ``hat(w)`` is the skew matrix with ``hat(w) @ x == cross(w, x)``;
  ``so3_exp(w) = expm(hat(w))`` (Rodrigues' formula).
"""

from __future__ import annotations

import numpy as np

_SMALL = 1e-8


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[w]_x`` with ``[w]_x @ x = w x x``; broadcasts over leading axes."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def so3_exp(w: np.ndarray) -> np.ndarray:
    """``expm([w]_x)`` by Rodrigues' formula; ``w`` (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = hat(w)
    K2 = K @ K
    small = theta < _SMALL
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    return np.eye(3) + a * K + b * K2


def so3_log(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`so3_exp`: rotation vector of ``R`` (..., 3, 3) -> (..., 3), angle in [0, pi]."""
    R = np.asarray(R, dtype=float)
    q = rotmat_to_quat(R)
    # Same hemisphere (qw >= 0) gives the angle in [0, pi].
    q = np.where(q[..., :1] < 0, -q, q)
    vnorm = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(vnorm, q[..., 0])
    small = vnorm < 1e-12
    scale = np.where(small, 2.0 / np.maximum(q[..., 0], 1e-300), angle / np.where(small, 1.0, vnorm))
    return q[..., 1:] * scale[..., None]


def so3_right_jacobian(phi: np.ndarray) -> np.ndarray:
    """Right Jacobian ``J_r(phi)`` of SO(3): ``exp(phi + d) ~= exp(phi) exp(J_r(phi) d)``.

    Hence ``d/dphi [exp(phi) @ y] = -exp(phi) @ [y]_x @ J_r(phi)``.
    """
    phi = np.asarray(phi, dtype=float)
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = hat(phi)
    small = theta < 1e-5
    th = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    b = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (th - np.sin(th)) / th**3)
    return np.eye(3) - a * K + b * (K @ K)


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle ``theta`` of ``R`` (..., 3, 3), in [0, pi], computed stably as
    ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2) = atan2(sin theta, cos theta)``
    (exact to rounding near 0, unlike ``arccos``)."""
    R = np.asarray(R, dtype=float)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    s0 = R[..., 2, 1] - R[..., 1, 2]
    s1 = R[..., 0, 2] - R[..., 2, 0]
    s2 = R[..., 1, 0] - R[..., 0, 1]
    return np.arctan2(0.5 * np.sqrt(s0 * s0 + s1 * s1 + s2 * s2), c)


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Scalar-first unit quaternion ``(qw, qx, qy, qz)`` (..., 4) -> rotation matrix (..., 3, 3).

    The quaternion is normalised first.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> scalar-first unit quaternion (..., 4) with ``qw >= 0``.

    Uses the largest-diagonal branch for numerical stability.
    """
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    Rf = R.reshape(-1, 3, 3)
    q = np.empty((Rf.shape[0], 4))
    tr = np.trace(Rf, axis1=1, axis2=2)
    diag = np.stack([Rf[:, 0, 0], Rf[:, 1, 1], Rf[:, 2, 2]], axis=1)
    choice = np.where(tr > diag.max(axis=1), -1, diag.argmax(axis=1))
    for k in (-1, 0, 1, 2):
        m = choice == k
        if not np.any(m):
            continue
        M = Rf[m]
        if k == -1:
            s = 2.0 * np.sqrt(1.0 + tr[m])
            q[m, 0] = 0.25 * s
            q[m, 1] = (M[:, 2, 1] - M[:, 1, 2]) / s
            q[m, 2] = (M[:, 0, 2] - M[:, 2, 0]) / s
            q[m, 3] = (M[:, 1, 0] - M[:, 0, 1]) / s
        else:
            i, j, l = k, (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(np.maximum(1.0 + M[:, i, i] - M[:, j, j] - M[:, l, l], 1e-300))
            q[m, 0] = (M[:, l, j] - M[:, j, l]) / s
            q[m, 1 + i] = 0.25 * s
            q[m, 1 + j] = (M[:, j, i] + M[:, i, j]) / s
            q[m, 1 + l] = (M[:, l, i] + M[:, i, l]) / s
    q = np.where(q[:, :1] < 0, -q, q)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(shape + (4,))


def quat_slerp(q0: np.ndarray, q1: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of scalar-first quaternions; ``a`` in [0, 1], broadcasts."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    a = np.asarray(a, dtype=float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin_t = np.sin(theta)
    lin = sin_t < 1e-9
    st = np.where(lin, 1.0, sin_t)
    w0 = np.where(lin, 1.0 - a, np.sin((1.0 - a) * theta) / st)
    w1 = np.where(lin, a, np.sin(a * theta) / st)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_rotation(rng: np.random.Generator, size: int | None = None) -> np.ndarray:
    """Uniformly distributed (Haar) random rotation(s) from a normalised Gaussian quaternion."""
    n = 1 if size is None else size
    q = rng.normal(size=(n, 4))
    R = quat_to_rotmat(q)
    return R[0] if size is None else R


def invert_rigid(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``x -> R x + t``: returns ``(R^T, -R^T t)``; broadcasts."""
    Rt = np.swapaxes(R, -1, -2)
    return Rt, -np.einsum("...ij,...j->...i", Rt, t)


def compose_rigid(
    R_ab: np.ndarray, t_ab: np.ndarray, R_bc: np.ndarray, t_bc: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``a_from_c = a_from_b * b_from_c``: ``(R_ab R_bc, R_ab t_bc + t_ab)``; broadcasts."""
    return R_ab @ R_bc, np.einsum("...ij,...j->...i", R_ab, t_bc) + t_ab
