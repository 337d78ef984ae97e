"""A rolling-shutter camera whose line time is not linear in the scanline (out-of-catalogue effect).

With ``r = s_lin / T`` in [0, 1] the linear readout coordinate of a pixel
(:meth:`rspose.camera.RollingShutterCamera.time_of_pixel` divided by the
readout time T), the pixel is exposed at

    s(r) = T (r + a r (1 - r)),   |a| < 1,

so the first and the last scanline keep their times, the middle one moves by
``a T / 4``, and ``ds/dr = T (1 + a (1 - 2 r)) > 0``. ``a = 0`` is the linear
camera. No camera model of the pipeline or of the diagnosis has this bend.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import RollingShutterCamera


def bend(r: np.ndarray, a: float) -> np.ndarray:
    """``r + a r (1 - r)``: the bent readout coordinate of the linear one ``r``."""
    return r + a * r * (1.0 - r)


@dataclass
class BentReadoutCamera(RollingShutterCamera):
    """:class:`RollingShutterCamera` with the line time ``s(r) = T (r + a r (1 - r))`` (module docstring)."""

    line_bend: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not abs(self.line_bend) < 1:
            raise ValueError(f"line_bend must satisfy |a| < 1, got {self.line_bend}")

    def time_of_pixel(self, xy: np.ndarray) -> np.ndarray:
        T = self.readout_time_s
        s_lin = super().time_of_pixel(xy)
        if T == 0.0:
            return s_lin
        return T * bend(s_lin / T, self.line_bend)

    def scanline_times(self, n: int | None = None) -> np.ndarray:
        N = self.n_scanlines if n is None else n
        return self.readout_time_s * bend((np.arange(N) + 0.5) / N, self.line_bend)

    def with_readout(self, readout_time_s: float, direction: str | None = None) -> "BentReadoutCamera":
        return BentReadoutCamera(self.camera, readout_time_s, direction or self.direction, self.line_bend)
