"""A car driving the city's streets: route, speed profile and continuous pose.

Quaternions (where they appear) are scalar-first. Frames: INS body ``x``
forward, ``y`` left, ``z`` up; world z up.

* Route: a walk over the street grid's intersections with 90-degree turns,
  on the right-hand lane (``lane_offset`` right of the centre line).
* Turns: curvature ``kappa(sigma) = kappa_max sin^2(pi sigma / L)`` over
  ``L = pi / kappa_max`` (exactly 90 degrees, curvature continuous).
* Speed: cruise 10-40 km/h on straights, ``turn_yaw_rate / kappa_max`` in
  turns (peak yaw rate ~0.31 rad/s), acceleration / braking limited.
* Pose: ``world_from_ins(t)`` = position on the path at ``sigma(t)``, height
  ``ins_height``; rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` with pitch from the
  longitudinal acceleration (squat/dive) plus suspension oscillations, roll
  from the lateral acceleration. Everything is smooth (cubic splines).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from ..geometry import so3_exp


@dataclass
class DriveParams:
    length_m: float = 300.0
    duration_s: float = 32.0  # the speed profile is scaled to take about this long
    lane_offset: float = 3.0
    turn_radius: float = 10.0  # 1 / kappa_max
    turn_yaw_rate: float = 0.31  # rad/s at the tightest point of a turn
    v_min_kmh: float = 10.0
    v_max_kmh: float = 40.0
    accel: float = 1.5  # m/s^2
    decel: float = 2.2
    ins_height: float = 2.0
    turn_prob: float = 0.3
    min_turns: int = 1
    max_turns: int = 2


def _turn_shape(radius: float, ds: float = 0.05):
    """Local path of a left turn starting at the origin heading +x: sigma, x, y, heading."""
    k = 1.0 / radius
    Lt = np.pi / k
    sig = np.arange(0.0, Lt + ds / 2, ds)
    kap = k * np.sin(np.pi * sig / Lt) ** 2
    th = np.concatenate([[0.0], np.cumsum(0.5 * (kap[1:] + kap[:-1]) * ds)])
    th *= (np.pi / 2) / th[-1]
    x = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(th[1:]) + np.cos(th[:-1])) * ds)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(th[1:]) + np.sin(th[:-1])) * ds)])
    return sig, x, y, th


class Drive:
    """Continuous car trajectory; ``world_from_ins(t)`` for t in [0, duration]."""

    def __init__(self, xs: np.ndarray, ys: np.ndarray, params: DriveParams, seed: int):
        self.p = params
        rng = np.random.default_rng(seed)
        self._build_route(np.asarray(xs), np.asarray(ys), rng)
        self._build_speed(rng)
        self._phase = rng.uniform(0, 2 * np.pi, 4)

    # ------------------------------------------------------------- route
    def _build_route(self, xs, ys, rng) -> None:
        p = self.p
        # start on an inner street, at an intersection, heading along a grid axis
        headings = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])
        for _attempt in range(200):
            i, j = rng.integers(1, len(xs) - 1), rng.integers(1, len(ys) - 1)
            h = int(rng.integers(0, 4))
            nodes = [(i, j)]
            dirs = []
            total = 0.0
            turns = 0
            ok = True
            while total < p.length_m + 60:
                if dirs and rng.random() < p.turn_prob:
                    h = (h + (1 if rng.random() < 0.5 else 3)) % 4
                ni, nj = nodes[-1][0] + headings[h][0], nodes[-1][1] + headings[h][1]
                if not (0 < ni < len(xs) - 1 and 0 < nj < len(ys) - 1):
                    h = (h + 1) % 4  # turn away from the city edge
                    ni, nj = nodes[-1][0] + headings[h][0], nodes[-1][1] + headings[h][1]
                    if not (0 <= ni < len(xs) and 0 <= nj < len(ys)):
                        ok = False
                        break
                if dirs and dirs[-1] != h:
                    turns += 1
                    if (dirs[-1] - h) % 4 == 2:
                        ok = False
                        break
                dirs.append(h)
                nodes.append((ni, nj))
                total += abs(xs[ni] - xs[nodes[-2][0]]) + abs(ys[nj] - ys[nodes[-2][1]])
            if ok and p.min_turns <= turns <= p.max_turns:
                break
        else:
            raise RuntimeError("could not plan a route through the city")
        # corner points of the lane line (offset to the right of the heading)
        pts = np.array([[xs[a], ys[b]] for a, b in nodes], dtype=float)
        dvec = headings[np.array(dirs)].astype(float)
        right = np.c_[dvec[:, 1], -dvec[:, 0]]
        # sample the centre line, then offset per segment; corners filleted with the turn shape
        # a turn's local shape starts at (0,0) heading +x and ends heading +y at (x_end, y_end);
        # the incoming lane line is local y = 0, the outgoing one local x = x_end, so the corner of
        # the two lane lines is local (x_end, 0): the turn starts x_end before that corner.
        _, tx, ty, tth = _turn_shape(p.turn_radius)
        xy_list = [pts[0] + right[0] * p.lane_offset]
        th_list = [np.arctan2(dvec[0, 1], dvec[0, 0])]
        path_x, path_y, path_th = [], [], []
        ds = 0.05

        def straight(P0, P1, heading):
            L = np.linalg.norm(P1 - P0)
            n = max(int(np.floor(L / ds)), 1)
            u = np.arange(n) / n
            path_x.append(P0[0] + u * (P1[0] - P0[0]))
            path_y.append(P0[1] + u * (P1[1] - P0[1]))
            path_th.append(np.full(n, heading))

        cur = xy_list[0]
        cur_th = th_list[0]
        for k in range(len(dirs)):
            lane_k = right[k] * p.lane_offset
            node_end = pts[k + 1]
            if k + 1 < len(dirs) and dirs[k + 1] != dirs[k]:
                lane_n = right[k + 1] * p.lane_offset
                # corner of the two lane lines
                Kp = node_end + lane_k + lane_n
                left = (dirs[k + 1] - dirs[k]) % 4 == 1
                ex = dvec[k]
                ey = np.array([-ex[1], ex[0]]) * (1.0 if left else -1.0)
                S = Kp - ex * tx[-1]
                straight(cur, S, cur_th)
                wx = S[0] + tx * ex[0] + ty * ey[0]
                wy = S[1] + tx * ex[1] + ty * ey[1]
                path_x.append(wx[:-1])
                path_y.append(wy[:-1])
                path_th.append(cur_th + (tth[:-1] if left else -tth[:-1]))
                cur = np.array([wx[-1], wy[-1]])
                cur_th = cur_th + (np.pi / 2 if left else -np.pi / 2)
            elif k + 1 == len(dirs):
                straight(cur, node_end + lane_k, cur_th)
                cur = node_end + lane_k
        x = np.concatenate(path_x)
        y = np.concatenate(path_y)
        th = np.unwrap(np.concatenate(path_th))
        seg = np.hypot(np.diff(x), np.diff(y))
        keep = np.r_[True, seg > 1e-6]
        x, y, th = x[keep], y[keep], th[keep]
        sig = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
        cut = sig <= p.length_m + 40
        self.sig, self.x, self.y, self.th = sig[cut], x[cut], y[cut], th[cut]
        self.kappa = np.gradient(self.th, self.sig)

    # ------------------------------------------------------------- speed
    def _build_speed(self, rng) -> None:
        p = self.p
        vmin, vmax = p.v_min_kmh / 3.6, p.v_max_kmh / 3.6
        turning = np.abs(self.kappa) > 1e-3
        v_turn = np.clip(p.turn_yaw_rate * p.turn_radius, vmin, vmax)
        # cruise speed per straight stretch, scaled so that length_m takes ~duration_s
        starts = np.flatnonzero(np.diff(np.r_[True, turning].astype(int)) != 0)
        base = rng.uniform(0.6, 1.0, len(starts) + 1)
        ds = np.diff(self.sig, prepend=self.sig[0])

        def profile(scale):
            cruise = np.empty(len(self.sig))
            seg_id = np.searchsorted(starts, np.arange(len(self.sig)), side="right")
            cruise[:] = np.clip(scale * base[seg_id], vmin, vmax)
            target = np.where(turning, np.minimum(v_turn, cruise), cruise)
            v = target.copy()
            v[0] = min(target[0], max(vmin, 0.7 * target[0]))
            for i in range(1, len(v)):
                v[i] = min(target[i], np.sqrt(v[i - 1] ** 2 + 2 * p.accel * ds[i]))
            for i in range(len(v) - 2, -1, -1):
                v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * p.decel * ds[i + 1]))
            v = np.maximum(v, vmin)
            # finite jerk: smooth the profile over ~3 m (pitch follows the acceleration)
            v = gaussian_filter1d(v, sigma=3.0 / max(np.median(ds[1:]), 1e-3), mode="nearest")
            t = np.concatenate([[0.0], np.cumsum(2 * ds[1:] / (v[1:] + v[:-1]))])
            return v, t

        lo, hi = vmin, vmax * 1.7
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            v, t = profile(mid)
            i_end = np.searchsorted(self.sig, p.length_m)
            if t[min(i_end, len(t) - 1)] > p.duration_s:
                lo = mid
            else:
                hi = mid
        self.v, self.t = profile(hi)
        self._s_of_t = CubicSpline(self.t, self.sig)
        self._x = CubicSpline(self.sig, self.x)
        self._y = CubicSpline(self.sig, self.y)
        self._th = CubicSpline(self.sig, self.th)
        self._v_of_t = CubicSpline(self.t, self.v)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def speed(self, t: np.ndarray) -> np.ndarray:
        return self._v_of_t(np.asarray(t, dtype=float))

    @property
    def path_length(self) -> float:
        return float(self.sig[-1])

    def arc_length(self, t: np.ndarray) -> np.ndarray:
        """Distance driven along the path (m) at times ``t`` (s)."""
        return self._s_of_t(np.asarray(t, dtype=float))

    def path(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, y, heading)`` of the lane line at arc lengths ``sigma`` (m), heading from world x."""
        sigma = np.asarray(sigma, dtype=float)
        return self._x(sigma), self._y(sigma), self._th(sigma)

    def world_from_ins(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R (n,3,3), position (n,3))`` at times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = self._s_of_t(t)
        x, y, th = self._x(s), self._y(s), self._th(s)
        v = self._v_of_t(t)
        a_long = self._v_of_t(t, 1)
        a_lat = v * v * self._th(s, 1)
        ph = self._phase
        pitch = 0.004 * a_long + 0.0025 * np.sin(2 * np.pi * 1.3 * t + ph[0]) + 0.0012 * np.sin(2 * np.pi * 2.9 * t + ph[1])
        roll = -0.006 * a_lat + 0.002 * np.sin(2 * np.pi * 1.1 * t + ph[2])
        z = self.p.ins_height + 0.008 * np.sin(2 * np.pi * 1.7 * t + ph[3])
        zero = np.zeros_like(t)
        R = so3_exp(np.c_[zero, zero, th]) @ so3_exp(np.c_[zero, pitch, zero]) @ so3_exp(np.c_[roll, zero, zero])
        return R, np.c_[x, y, z]
