"""The camera's vibration on its mount (effect ``mount_vibration``), unrecorded by the INS.

The camera turns about its optical centre, relative to the INS body, by the
rotation vector (camera frame, rad)

    phi(t) = sum_j A_j a_j sin(2 pi f_j t + psi_j),   j = 1..K,

with K = :data:`~.effects.VIBRATION_MODES` seeded modes: unit axes ``a_j``,
frequencies ``f_j`` log-uniform in :data:`~.effects.VIBRATION_BAND_HZ`, phases
``psi_j`` uniform in [0, 2 pi). Each mode has the rate amplitude
``A_j 2 pi f_j = M sqrt(2 / K)``; the modes' frequencies differ, so the
time-average of ``|d phi / dt|^2`` is ``sum_j (A_j 2 pi f_j)^2 / 2 = M^2``:
M (rad/s) is the rms angular rate of the vibration. The true camera pose is
``world_from_cam(t) = world_from_ins(t) ins_from_cam (exp([phi(t)]), 0)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .effects import VIBRATION_BAND_HZ, VIBRATION_MODES


@dataclass(frozen=True)
class Vibration:
    rms_rate: float  # M, rad/s
    axes: np.ndarray  # (K, 3) unit, camera frame
    freqs_hz: np.ndarray  # (K,)
    phases: np.ndarray  # (K,)

    @staticmethod
    def draw(rms_rate: float, rng: np.random.Generator) -> "Vibration":
        """The seeded modes (module docstring) of rms rate ``rms_rate``."""
        axes = rng.normal(size=(VIBRATION_MODES, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        lo, hi = np.log(VIBRATION_BAND_HZ[0]), np.log(VIBRATION_BAND_HZ[1])
        freqs = np.exp(rng.uniform(lo, hi, VIBRATION_MODES))
        phases = rng.uniform(0.0, 2 * np.pi, VIBRATION_MODES)
        return Vibration(float(rms_rate), axes, freqs, phases)

    @property
    def amplitudes(self) -> np.ndarray:
        """``A_j`` (rad): ``M sqrt(2 / K) / (2 pi f_j)``."""
        return self.rms_rate * np.sqrt(2.0 / len(self.freqs_hz)) / (2 * np.pi * self.freqs_hz)

    def rotvec(self, t: np.ndarray) -> np.ndarray:
        """``phi(t)`` (n, 3), rad, camera frame."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = np.sin(2 * np.pi * self.freqs_hz[None] * t[:, None] + self.phases[None])
        return (self.amplitudes[None] * s) @ self.axes

    def rate(self, t: np.ndarray) -> np.ndarray:
        """``d phi / dt`` (n, 3), rad/s."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2 * np.pi * self.freqs_hz
        c = np.cos(w[None] * t[:, None] + self.phases[None])
        return (self.amplitudes[None] * w[None] * c) @ self.axes

    def to_dict(self) -> dict:
        return {"rms_rate_rad_s": self.rms_rate, "axes_cam": self.axes.tolist(), "freqs_hz": self.freqs_hz.tolist(),
                "phases_rad": self.phases.tolist(), "amplitudes_rad": self.amplitudes.tolist(),
                "model": "phi(t) = sum_j A_j a_j sin(2 pi f_j t + psi_j) (camera frame); "
                         "world_from_cam = world_from_ins ins_from_cam exp([phi])"}
