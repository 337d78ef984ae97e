"""Rolling-shutter camera: intrinsics (via ``pycolmap.Camera``), readout time and direction.

Time of a raw (distorted) pixel ``(x, y)`` in COLMAP's convention (top-left
corner (0, 0), first pixel centre (0.5, 0.5)), seconds after the first scanline:

    top_to_bottom  s = T * y / H          bottom_to_top  s = T * (H - y) / H
    left_to_right  s = T * x / W          right_to_left  s = T * (W - x) / W

Projection of a world point (paper Eq. 9) solves the implicit equation
``x = img_from_cam(X_cam(s))`` with ``s = time(x)`` by fixed-point iteration;
it contracts because the image moves by far less than a scanline per scanline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pycolmap

from .model import RSPose

DIRECTIONS = ("top_to_bottom", "bottom_to_top", "left_to_right", "right_to_left")
SUPPORTED_MODELS = {
    "SIMPLE_PINHOLE": 3,
    "PINHOLE": 4,
    "SIMPLE_RADIAL": 4,
    "RADIAL": 5,
    "OPENCV": 8,
    "FULL_OPENCV": 12,
}


class CameraError(ValueError):
    """Invalid camera description."""


@dataclass
class RollingShutterCamera:
    """A COLMAP camera plus the rolling shutter (``readout_time_s`` first to last scanline)."""

    camera: pycolmap.Camera
    readout_time_s: float = 0.0
    direction: str = "top_to_bottom"

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS:
            raise CameraError(f"unknown rolling-shutter direction {self.direction!r}; expected one of {DIRECTIONS}")
        if not np.isfinite(self.readout_time_s) or self.readout_time_s < 0:
            raise CameraError(f"readout_time_s must be finite and >= 0, got {self.readout_time_s}")
        self.readout_time_s = float(self.readout_time_s)

    # ----------------------------------------------------------------- creation
    @staticmethod
    def create(
        model: str,
        width: int,
        height: int,
        params: list[float] | np.ndarray,
        readout_time_s: float = 0.0,
        direction: str = "top_to_bottom",
    ) -> "RollingShutterCamera":
        """Build from a COLMAP model name, size and parameters (COLMAP's order); validates the count."""
        if model not in SUPPORTED_MODELS:
            raise CameraError(f"unknown camera model {model!r}; supported: {sorted(SUPPORTED_MODELS)}")
        params = [float(p) for p in params]
        if len(params) != SUPPORTED_MODELS[model]:
            raise CameraError(f"camera model {model} takes {SUPPORTED_MODELS[model]} parameters, got {len(params)}")
        if int(width) <= 0 or int(height) <= 0:
            raise CameraError(f"camera size must be positive, got {width}x{height}")
        cam = pycolmap.Camera(model=model, width=int(width), height=int(height), params=params)
        return RollingShutterCamera(cam, readout_time_s, direction)

    @staticmethod
    def from_dict(d: dict[str, Any], rolling_shutter: dict[str, Any] | None = None) -> "RollingShutterCamera":
        """From the ``camera`` and ``rolling_shutter`` blocks of a ``dataset.yaml``."""
        rs = rolling_shutter or {}
        return RollingShutterCamera.create(
            d["model"], d["width"], d["height"], d["params"],
            rs.get("readout_time_s", 0.0), rs.get("direction", "top_to_bottom"),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "camera": {
                "model": self.model,
                "width": self.width,
                "height": self.height,
                "params": [float(p) for p in self.camera.params],
            },
            "rolling_shutter": {"readout_time_s": self.readout_time_s, "direction": self.direction},
        }

    def with_readout(self, readout_time_s: float, direction: str | None = None) -> "RollingShutterCamera":
        return RollingShutterCamera(self.camera, readout_time_s, direction or self.direction)

    # --------------------------------------------------------------- properties
    @property
    def model(self) -> str:
        return self.camera.model.name

    @property
    def width(self) -> int:
        return int(self.camera.width)

    @property
    def height(self) -> int:
        return int(self.camera.height)

    @property
    def focal_px(self) -> float:
        """Mean focal length in pixels (converts pixel thresholds to normalised units)."""
        return float(self.camera.mean_focal_length())

    @property
    def is_global_shutter(self) -> bool:
        return self.readout_time_s == 0.0

    @property
    def n_scanlines(self) -> int:
        return self.height if self.direction in ("top_to_bottom", "bottom_to_top") else self.width

    @property
    def shutter_axis(self) -> int:
        """0 if the time depends on the column (x), 1 if on the row (y)."""
        return 1 if self.direction in ("top_to_bottom", "bottom_to_top") else 0

    # -------------------------------------------------------------- time model
    def time_of_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Seconds after the first scanline for raw pixels ``xy`` (n,2); see module docstring."""
        xy = np.asarray(xy, dtype=float)
        T = self.readout_time_s
        d = self.direction
        if d == "top_to_bottom":
            return T * xy[..., 1] / self.height
        if d == "bottom_to_top":
            return T * (self.height - xy[..., 1]) / self.height
        if d == "left_to_right":
            return T * xy[..., 0] / self.width
        return T * (self.width - xy[..., 0]) / self.width

    def scanline_times(self, n: int | None = None) -> np.ndarray:
        """Times of the centres of all scanlines (or of ``n`` evenly spaced ones), ascending."""
        N = self.n_scanlines
        centres = (np.arange(N) + 0.5) / N if n is None else (np.arange(n) + 0.5) / n
        return self.readout_time_s * centres

    # ---------------------------------------------------------- intrinsics I/O
    def undistort(self, xy: np.ndarray) -> np.ndarray:
        """Raw pixels (n,2) -> normalised undistorted image coordinates (n,2) (``cam_from_img``)."""
        xy = np.ascontiguousarray(np.asarray(xy, dtype=float).reshape(-1, 2))
        if xy.shape[0] == 0:
            return np.zeros((0, 2))
        return np.asarray(self.camera.cam_from_img(xy))

    def distort(self, xn: np.ndarray) -> np.ndarray:
        """Normalised coordinates (n,2) -> raw pixels (n,2) (``img_from_cam``)."""
        xn = np.asarray(xn, dtype=float).reshape(-1, 2)
        if xn.shape[0] == 0:
            return np.zeros((0, 2))
        return np.asarray(self.camera.img_from_cam(np.ascontiguousarray(np.c_[xn, np.ones(len(xn))]), check_cheirality=False))

    def img_from_cam(self, X_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (n,3) -> raw pixels (n,2); NaN behind the camera."""
        X_cam = np.ascontiguousarray(np.asarray(X_cam, dtype=float).reshape(-1, 3))
        if X_cam.shape[0] == 0:
            return np.zeros((0, 2))
        out = np.asarray(self.camera.img_from_cam(X_cam, check_cheirality=False), dtype=float)
        out[X_cam[:, 2] <= 0] = np.nan
        return out

    # ------------------------------------------------------------- projection
    def project(
        self, pose: RSPose, X: np.ndarray, max_iter: int = 30, tol_px: float = 1e-10
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rolling-shutter projection of world points ``X`` (n,3).

        Returns raw pixels (n,2) and observation times ``s`` (n,) that satisfy
        ``xy = img_from_cam(X_cam(s))`` and ``s = time_of_pixel(xy)`` to ``tol_px``.
        Points behind the camera (at any iterate) or whose iteration does not
        converge get NaN.
        """
        X = np.asarray(X, dtype=float).reshape(-1, 3)
        s = np.full(len(X), 0.5 * self.readout_time_s)
        xy = np.full((len(X), 2), np.nan)
        converged = np.zeros(len(X), dtype=bool)
        for _ in range(max_iter):
            new = self.img_from_cam(pose.transform(X, s))
            if self.readout_time_s == 0.0:
                return new, np.zeros(len(X))
            with np.errstate(invalid="ignore"):
                delta = np.abs(new - xy).max(axis=1)
            xy = new
            finite = np.isfinite(xy).all(axis=1)
            converged = finite & (delta < tol_px)
            s = np.where(finite, self.time_of_pixel(xy), s)
            if np.all(converged | ~finite):
                break
        xy = np.where(converged[:, None], xy, np.nan)
        s = np.where(converged, s, np.nan)
        return xy, s

    def project_trajectory(self, cam_from_world_fn, X: np.ndarray, max_iter: int = 30, tol_px: float | None = 1e-9,
                           clip_time: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rolling-shutter projection of world points ``X`` (n,3) for any trajectory
        ``cam_from_world_fn(s) -> (R (n,3,3), t (n,3))``: the fixed point of
        ``xy = img_from_cam(R(s) X + t(s))``, ``s = time_of_pixel(xy)`` from the middle scanline.

        Up to ``max_iter`` projections with an update of ``s`` after each; with ``tol_px`` it stops
        once every finite projection moved less than that (None: all ``max_iter``). ``clip_time``
        keeps ``s`` within the readout ``[0, T]`` (points projecting outside the image are then
        posed at the first or last scanline rather than extrapolated). A non-finite projection keeps
        its ``s``. Returns the last projection: raw pixels (n,2), the times ``s`` (n,) it was made at,
        and the depths (n,) in the camera frame at those times. No NaN is added for points behind
        the camera or not converged: the caller decides."""
        X = np.asarray(X, dtype=float).reshape(-1, 3)
        T = self.readout_time_s
        s = np.full(len(X), 0.5 * T)
        xy = np.full((len(X), 2), np.nan)
        depth = np.full(len(X), np.nan)
        s_used = s
        for _ in range(max_iter):
            R, t = cam_from_world_fn(s)
            Y = np.einsum("nij,nj->ni", R, X) + t
            new = self.img_from_cam(Y)
            with np.errstate(invalid="ignore"):
                delta = np.abs(new - xy).max(axis=1)
            xy, depth, s_used = new, Y[:, 2], s
            ok = np.isfinite(xy).all(axis=1)
            s_new = self.time_of_pixel(np.where(ok[:, None], xy, 0.0))
            if clip_time:
                s_new = np.clip(s_new, 0.0, T)
            s = np.where(ok, s_new, s)
            if tol_px is not None and np.all(~ok | (delta < tol_px)):
                break
        return xy, s_used, depth

    def in_image(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """True where raw pixels lie inside the image (with ``margin`` px)."""
        xy = np.asarray(xy, dtype=float)
        return (
            np.isfinite(xy).all(axis=-1)
            & (xy[..., 0] >= margin) & (xy[..., 0] <= self.width - margin)
            & (xy[..., 1] >= margin) & (xy[..., 1] <= self.height - margin)
        )
