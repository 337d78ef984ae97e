"""Render one rolling-shutter frame by ray casting, every sample at its own time.

For a sample at raw pixel position ``(x, y)`` (COLMAP convention, pixel
centres at +0.5) the exposure time is ``s = camera.time_of_pixel(x, y)``
(plus an offset inside the exposure window when motion blur is on), the ray
is ``camera.undistort(x, y)`` in the camera frame (exact lens model through
``pycolmap``) and the pose is ``world_from_cam(s)`` given by ``pose_fn``.

Anti-aliasing: texture detail is pre-filtered at the ray footprint by the
kernels; geometric edges (pixels whose 4-neighbours see another primitive or
face) and a value step above ``EDGE_CONTRAST`` are re-rendered with
``edge_aa x edge_aa`` stratified samples. With
``supersample = k > 1`` every pixel gets ``k x k`` samples instead.

Moving objects (``movers = (traffic, t_frame)``, :mod:`.traffic`) are drawn
over every traced sample at its own absolute time ``t_frame + s``; without
them the static scene is all there is.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np

from ..camera import RollingShutterCamera
from .kernels import edge_mask, trace_samples
from .scene import Scene
from .traffic import Traffic, overlay_cars

# world_from_cam at times s (n,) seconds after the first row -> (R (n,3,3), C (n,3))
PoseFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
POSE_STEPS_PER_LINE = 4
EDGE_CONTRAST = 0.03  # edges between primitives whose values differ less are left alone


@dataclass
class FrameBuffers:
    value: np.ndarray  # float32 (H, W), linear grey in ~[0, 1]
    ids: np.ndarray  # int32 (H, W) primitive*8+face, -1 ground, -2 sky (pixel centres)
    dist: np.ndarray  # float32 (H, W) ray length to the hit at the pixel centre, m


def _cam_key(camera: RollingShutterCamera) -> tuple:
    return (camera.model, camera.width, camera.height, tuple(float(p) for p in camera.camera.params))


@lru_cache(maxsize=4)
def _centre_rays_cached(key: tuple) -> np.ndarray:
    model, w, h, params = key
    cam = RollingShutterCamera.create(model, w, h, list(params))
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    xy = np.c_[xs.ravel(), ys.ravel()]
    return _rays(cam, xy)


@lru_cache(maxsize=4)
def _centre_times_cached(key: tuple, readout: float, direction: str) -> np.ndarray:
    model, w, h, params = key
    cam = RollingShutterCamera.create(model, w, h, list(params), readout, direction)
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    s = np.ascontiguousarray(cam.time_of_pixel(np.c_[xs.ravel(), ys.ravel()]), dtype=np.float64)
    s.flags.writeable = False
    return s


def _centre_times(camera: RollingShutterCamera) -> np.ndarray:
    """Exposure times of the pixel centres: cached for the linear readout, computed for any other."""
    if type(camera) is RollingShutterCamera:
        return _centre_times_cached(_cam_key(camera), float(camera.readout_time_s), camera.direction)
    xs, ys = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    return np.ascontiguousarray(camera.time_of_pixel(np.c_[xs.ravel(), ys.ravel()]), dtype=np.float64)


def _rays(camera: RollingShutterCamera, xy: np.ndarray) -> np.ndarray:
    xn = camera.undistort(xy)
    return np.ascontiguousarray(np.c_[xn, np.ones(len(xn))])


def pose_table(pose_fn: PoseFn, s_min: float, s_max: float, n_lines: int, readout: float):
    """World_from_cam sampled every 1/POSE_STEPS_PER_LINE scanline over [s_min, s_max]."""
    dt = readout / (n_lines * POSE_STEPS_PER_LINE) if readout > 0 else max(s_max - s_min, 1e-3) / 64
    n = int(np.ceil((s_max - s_min) / dt)) + 2
    s = s_min + dt * np.arange(n)
    R, C = pose_fn(s)
    return np.ascontiguousarray(R, dtype=np.float64), np.ascontiguousarray(C, dtype=np.float64), float(s_min), float(dt)


def _trace(scene: Scene, rays: np.ndarray, s: np.ndarray, table, pix_ang: float,
           movers: tuple[Traffic, float] | None = None):
    R, C, t0, dt = table
    n = len(rays)
    val = np.empty(n, np.float32)
    ids = np.empty(n, np.int32)
    dist = np.empty(n, np.float32)
    g = scene.grid
    b = scene.bank
    trace_samples(np.ascontiguousarray(rays), np.ascontiguousarray(s, dtype=np.float64), R, C, t0, dt, float(pix_ang),
                  scene.prims, scene.ptype, scene.pmat, g.x0, g.y0, g.cell, g.nx, g.ny, g.start, g.items, g.zmax,
                  scene.mats, scene.ground, scene.xs, scene.ys, b.data, b.info, b.n_levels, scene.sun, scene.zmax,
                  val, ids, dist)
    if movers is not None:
        overlay_cars(movers[0], movers[1], scene.sun, rays, s, table, val, ids, dist)
    return val, ids, dist


def _subpixel_offsets(k: int) -> np.ndarray:
    g = (np.arange(k) + 0.5) / k - 0.5
    ox, oy = np.meshgrid(g, g)
    return np.c_[ox.ravel(), oy.ravel()]


def render_frame(scene: Scene, camera: RollingShutterCamera, pose_fn: PoseFn, *, supersample: int = 1,
                 edge_aa: int = 2, exposure_s: float = 0.0, blur_samples: int = 6,
                 movers: tuple[Traffic, float] | None = None) -> FrameBuffers:
    """Render the frame seen by ``camera`` (the *true* camera) moving along ``pose_fn``; ``movers``
    (traffic, absolute time of the frame's first row) adds moving cars (module docstring)."""
    W, H = camera.width, camera.height
    T = camera.readout_time_s
    pix_ang = 1.0 / camera.focal_px
    nb = blur_samples if exposure_s > 0 else 1
    blur = (np.arange(nb) + 0.5) / nb - 0.5 if nb > 1 else np.zeros(1)
    blur = blur * exposure_s
    table = pose_table(pose_fn, -0.5 * exposure_s - 1e-6, T + 0.5 * exposure_s + 1e-6, camera.n_scanlines, T)

    s_centre = _centre_times(camera)

    if supersample > 1:
        xs, ys = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        centres = np.c_[xs.ravel(), ys.ravel()]
        offs = _subpixel_offsets(supersample)
        acc = np.zeros(W * H, np.float64)
        ids = dist = None
        for o in offs:
            xy = centres + o
            rays = _rays(camera, xy)
            s = camera.time_of_pixel(xy)
            for b in blur:
                v, i_, d_ = _trace(scene, rays, s + b, table, pix_ang / supersample, movers)
                acc += v
        acc /= len(offs) * nb
        v0, ids, dist = _trace(scene, _centre_rays_cached(_cam_key(camera)), s_centre, table, pix_ang, movers)
        return FrameBuffers(acc.reshape(H, W).astype(np.float32), ids.reshape(H, W), dist.reshape(H, W))

    rays = _centre_rays_cached(_cam_key(camera))
    if nb == 1:  # the float32 values as they are (the mean of one sample)
        img, ids, dist = _trace(scene, rays, s_centre, table, pix_ang, movers)
    else:
        acc = np.zeros(W * H, np.float64)
        ids = dist = None
        for k, b in enumerate(blur):
            v, i_, d_ = _trace(scene, rays, s_centre + b, table, pix_ang, movers)
            acc += v
            if k == len(blur) // 2 or ids is None:
                ids, dist = i_, d_
        acc /= nb
        img = acc
    img = img.reshape(H, W)
    idimg = ids.reshape(H, W)
    if edge_aa > 1:
        # geometric edges (another primitive or face next door) with visible contrast
        e = np.empty((H, W), np.bool_)
        edge_mask(idimg, img, EDGE_CONTRAST, e)
        py, px = np.nonzero(e)
        if len(py):
            offs = _subpixel_offsets(edge_aa)
            base = np.c_[px + 0.5, py + 0.5]
            xy = (base[:, None, :] + offs[None]).reshape(-1, 2)
            rays_e = _rays(camera, xy)
            s_e = camera.time_of_pixel(xy)
            sub = np.zeros(len(xy))
            for b in blur:
                v, _, _ = _trace(scene, rays_e, s_e + b, table, pix_ang / edge_aa, movers)
                sub += v
            sub /= nb
            img[py, px] = sub.reshape(-1, len(offs)).mean(axis=1)
    return FrameBuffers(img.astype(np.float32, copy=False), idimg, dist.reshape(H, W))


def cast_points(scene: Scene, camera: RollingShutterCamera, pose_fn: PoseFn, xy: np.ndarray):
    """3-D world points seen at raw pixels ``xy`` (n,2) at their own times; NaN for sky."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    s = camera.time_of_pixel(xy)
    T = camera.readout_time_s
    table = pose_table(pose_fn, -1e-6, T + 1e-6, camera.n_scanlines, T)
    rays = _rays(camera, xy)
    _, ids, dist = _trace(scene, rays, s, table, 1.0 / camera.focal_px)
    R, C = pose_fn(s)
    d = np.einsum("nij,nj->ni", R, rays)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    X = C + dist[:, None].astype(np.float64) * d
    X[ids == -2] = np.nan
    return X, ids


def project_rs(camera: RollingShutterCamera, cam_from_world_fn: PoseFn, X: np.ndarray, iters: int = 30):
    """Exact rolling-shutter projection of world points ``X`` (n,3) for any trajectory
    (:meth:`rspose.camera.RollingShutterCamera.project_trajectory`, iterated to 1e-9 px);
    ``cam_from_world_fn(s)`` gives ``(R (n,3,3), t (n,3))``. Returns raw pixels (n,2), NaN where
    the camera model gives none (behind the camera)."""
    return camera.project_trajectory(cam_from_world_fn, X, max_iter=iters, tol_px=1e-9)[0]
