"""Cars driving through the scene (out-of-catalogue effect ``moving_cars``), recorded nowhere.

Car k is a box of :data:`~.effects.CAR_SIZE_M` (length along its travel,
width, height; standing on the ground z = 0) in the oncoming lane, centred
:data:`~.effects.CAR_LANE_OFFSET_M` left of the ego car's lane line. It drives
against the ego car's direction at a constant seeded speed ``v_k`` (uniform in
:data:`~.effects.CAR_SPEED_MPS`) and is level with the ego car at a seeded time
``t_k`` (uniform over [first frame, last frame + 1 s]): its arc length along the
ego path is ``sigma_k(t) = sigma_ego(t_k) - v_k (t - t_k)``, and it exists
while that lies on the path. Every ray sample sees the cars at its own time
(so they show the rolling shutter too); a car hides what lies behind it.
Faces are shaded by the sun (Lambert, ambient 0.35) with a smooth texture
``1 + 0.25 sin(2 pi u / 0.7 m) sin(2 pi v / 0.45 m)`` and dark windows (0.9-1.35 m
high on the sides, front and back) so that feature detectors find them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .drive import Drive
from .effects import CAR_LANE_OFFSET_M, CAR_SIZE_M, CAR_SPEED_MPS

WINDOW_Z_M = (0.9, 1.35)
WINDOW_VALUE = 0.12
AMBIENT = 0.35
CHUNK = 1 << 17
ID_BASE = -10  # ids of car faces: ID_BASE - (8 k + 2 axis + window); the static scene uses >= -2


@dataclass(frozen=True)
class Traffic:
    drive: Drive
    t_meet: np.ndarray  # (K,) s
    speed: np.ndarray  # (K,) m/s
    albedo: np.ndarray  # (K,)

    @staticmethod
    def draw(n_cars: int, drive: Drive, t_first: float, t_last: float, rng: np.random.Generator) -> "Traffic":
        t_meet = rng.uniform(t_first, t_last + 1.0, n_cars)
        speed = rng.uniform(*CAR_SPEED_MPS, n_cars)
        albedo = rng.uniform(0.3, 0.85, n_cars)
        return Traffic(drive, t_meet, speed, albedo)

    @property
    def n_cars(self) -> int:
        return len(self.t_meet)

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Car centres at ground level ``x, y`` (n, K), headings (n, K) and existence (n, K) at times ``t`` (n,)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        sig = self.drive.arc_length(self.t_meet)[None] - self.speed[None] * (t[:, None] - self.t_meet[None])
        valid = (sig >= 0) & (sig <= self.drive.path_length)
        x, y, th = self.drive.path(np.clip(sig, 0.0, self.drive.path_length))
        x = x - np.sin(th) * CAR_LANE_OFFSET_M
        y = y + np.cos(th) * CAR_LANE_OFFSET_M
        return x, y, th + np.pi, valid

    def to_dict(self) -> dict:
        return {"t_meet_s": self.t_meet.tolist(), "speed_mps": self.speed.tolist(), "albedo": self.albedo.tolist(),
                "size_m": list(CAR_SIZE_M), "lane_offset_m": CAR_LANE_OFFSET_M,
                "model": "sigma_k(t) = sigma_ego(t_meet_k) - speed_k (t - t_meet_k), oncoming lane"}


def _pose_at(s: np.ndarray, table) -> tuple[np.ndarray, np.ndarray]:
    """World_from_cam centres (n, 3) and (unnormalised) rotations (n, 3, 3) at times ``s``, linearly
    interpolated in the pose ``table`` as the kernels do."""
    R, C, t0, dt = table
    m = len(R)
    fj = (s - t0) / dt
    j = np.clip(np.floor(fj).astype(np.int64), 0, m - 2)
    a = (fj - j)[:, None]
    o = (1 - a) * C[j] + a * C[j + 1]
    Ra = (1 - a)[:, :, None] * R[j] + a[:, :, None] * R[j + 1]
    return o, Ra


def overlay_cars(traffic: Traffic, t_frame: float, sun: np.ndarray, rays: np.ndarray, s: np.ndarray, table,
                 val: np.ndarray, ids: np.ndarray, dist: np.ndarray) -> None:
    """Draw the cars over the traced samples (in place): where a car is nearer than the static hit
    (or the sky), the sample takes the car's value, id and distance. Works in chunks of
    :data:`CHUNK` samples (bounded memory at full resolution)."""
    for a in range(0, len(rays), CHUNK):
        b = slice(a, a + CHUNK)
        _overlay_chunk(traffic, t_frame, sun, rays[b], s[b], table, val[b], ids[b], dist[b])


def _overlay_chunk(traffic, t_frame, sun, rays, s, table, val, ids, dist) -> None:
    if traffic.n_cars == 0 or len(rays) == 0:
        return
    # a scanline's samples share their time: poses and car positions once per distinct time
    su, inv = np.unique(s, return_inverse=True)
    o_u, R_u = _pose_at(su, table)
    o = o_u[inv]
    d = np.einsum("nij,nj->ni", R_u[inv], rays)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    best = np.where(ids == -2, np.inf, dist.astype(np.float64))
    x_u, y_u, th_u, valid_u = traffic.poses(t_frame + su)
    half = 0.5 * np.array(CAR_SIZE_M)
    radius = float(np.linalg.norm(half))
    for k in range(traffic.n_cars):
        x, y, th, valid = x_u[inv, k], y_u[inv, k], th_u[inv, k], valid_u[inv, k]
        # bounding-sphere cull (conservative): only rays passing within `radius` of the box centre
        wx, wy, wz = x - o[:, 0], y - o[:, 1], half[2] - o[:, 2]
        proj = wx * d[:, 0] + wy * d[:, 1] + wz * d[:, 2]
        cand = valid & (proj > -radius) & (wx * wx + wy * wy + wz * wz - proj * proj <= radius * radius) \
            & (proj - radius < best)
        if not cand.any():
            continue
        i = np.nonzero(cand)[0]
        c, sn = np.cos(th[i]), np.sin(th[i])
        ox, oy = o[i, 0] - x[i], o[i, 1] - y[i]
        lo = np.c_[c * ox + sn * oy, -sn * ox + c * oy, o[i, 2] - half[2]]  # car frame, origin at the box centre
        ld = np.c_[c * d[i, 0] + sn * d[i, 1], -sn * d[i, 0] + c * d[i, 1], d[i, 2]]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_d = 1.0 / ld
            t1 = (-half[None] - lo) * inv_d
            t2 = (half[None] - lo) * inv_d
        tmin = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2))
        tmax = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2))
        axis = np.argmax(tmin, axis=1)
        t_near = tmin.max(axis=1)
        t_far = tmax.min(axis=1)
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < best[i])
        if not hit.any():
            continue
        i, c, sn, lo, ld, ax, t_near = i[hit], c[hit], sn[hit], lo[hit], ld[hit], axis[hit], t_near[hit]
        h = lo + t_near[:, None] * ld
        sgn = np.sign(h[np.arange(len(i)), ax])
        n_car = np.zeros((len(i), 3))
        n_car[np.arange(len(i)), ax] = sgn
        n_world = np.c_[c * n_car[:, 0] - sn * n_car[:, 1], sn * n_car[:, 0] + c * n_car[:, 1], n_car[:, 2]]
        shade = AMBIENT + (1 - AMBIENT) * np.maximum(n_world @ sun, 0.0)
        u = np.where(ax == 1, h[:, 0], h[:, 1])
        v = np.where(ax == 2, h[:, 0], h[:, 2] + half[2])
        tex = 1.0 + 0.25 * np.sin(2 * np.pi * u / 0.7) * np.sin(2 * np.pi * v / 0.45)
        z = h[:, 2] + half[2]
        edge = np.where(ax == 1, half[0] - 0.3, half[1] - 0.2)
        window = (ax != 2) & (z >= WINDOW_Z_M[0]) & (z <= WINDOW_Z_M[1]) & (np.abs(u) <= edge)
        value = np.where(window, WINDOW_VALUE, traffic.albedo[k] * tex) * shade
        val[i] = value.astype(val.dtype)
        ids[i] = ID_BASE - (8 * k + 2 * ax + window.astype(np.int64))
        dist[i] = t_near.astype(dist.dtype)
        best[i] = t_near
