"""Continuous ``world_from_ins`` trajectory interpolated from INS samples.

Quaternions are scalar-first ``(qw, qx, qy, qz)`` (Hamilton), as in ``ins.csv``.
Between samples ``i`` and ``i+1`` with ``a = (t - t_i) / (t_{i+1} - t_i)``:

    position(t) = (1 - a) p_i + a p_{i+1}
    rotation(t) = slerp(q_i, q_{i+1}, a)

(``rspose-dataset/1``, "Ground-truth pose of a scanline"). Times outside
``[t_0, t_last]`` are an error unless ``clamp=True``.
"""

from __future__ import annotations

import numpy as np

from ..geometry import quat_slerp, quat_to_rotmat

TIME_TOL_S = 1e-9


class InsTrajectory:
    """Piecewise linear / slerp interpolation of ``world_from_ins`` samples."""

    def __init__(self, times: np.ndarray, positions: np.ndarray, quats: np.ndarray):
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        self.quats = np.asarray(quats, dtype=float).reshape(-1, 4)
        if len(self.times) < 1 or len(self.positions) != len(self.times) or len(self.quats) != len(self.times):
            raise ValueError("InsTrajectory needs equally many times, positions and quaternions (>= 1)")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("INS times must be strictly increasing")

    @property
    def t_min(self) -> float:
        return float(self.times[0])

    @property
    def t_max(self) -> float:
        return float(self.times[-1])

    def contains(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return (t >= self.t_min - TIME_TOL_S) & (t <= self.t_max + TIME_TOL_S)

    def _segments(self, t: np.ndarray, clamp: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not clamp and not np.all(self.contains(t)):
            bad = t[~self.contains(t)]
            raise ValueError(
                f"time {bad[0]:.9f} s outside the INS time range [{self.t_min:.9f}, {self.t_max:.9f}] s"
            )
        t = np.clip(t, self.t_min, self.t_max)
        if len(self.times) == 1:
            z = np.zeros(len(t), dtype=int)
            return t, z, np.zeros(len(t))
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        a = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        return t, i, np.clip(a, 0.0, 1.0)

    def _positions(self, i: np.ndarray, a: np.ndarray) -> np.ndarray:
        if len(self.times) == 1:
            return np.repeat(self.positions[:1], len(a), axis=0)
        return (1.0 - a)[:, None] * self.positions[i] + a[:, None] * self.positions[i + 1]

    def _quats(self, i: np.ndarray, a: np.ndarray) -> np.ndarray:
        if len(self.times) == 1:
            return np.repeat(self.quats[:1], len(a), axis=0)
        return quat_slerp(self.quats[i], self.quats[i + 1], a)

    def positions_at(self, t: np.ndarray, clamp: bool = False) -> np.ndarray:
        """Interpolated INS origin in world coordinates, (n, 3)."""
        _, i, a = self._segments(t, clamp)
        return self._positions(i, a)

    def quats_at(self, t: np.ndarray, clamp: bool = False) -> np.ndarray:
        """Interpolated scalar-first unit quaternions of ``world_from_ins``, (n, 4)."""
        _, i, a = self._segments(t, clamp)
        return self._quats(i, a)

    def world_from_ins(self, t: np.ndarray, clamp: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(R (n,3,3), t (n,3))`` of ``world_from_ins`` at absolute times ``t`` (the segments found once)."""
        _, i, a = self._segments(t, clamp)
        return quat_to_rotmat(self._quats(i, a)), self._positions(i, a)

    def length_m(self) -> float:
        """Length of the polyline through the INS positions, metres."""
        if len(self.positions) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())
