"""Numba ray-casting kernels: one ray per sample, each at its own exposure time.

For sample ``i`` with camera-frame ray ``d_c`` (from ``RollingShutterCamera.undistort``
of its raw position, so lens distortion is exact) and time ``s_i``:

    world_from_cam(s_i) = linear interpolation in a dense pose table
    origin = C(s_i),  direction = R_wc(s_i) d_c / |d_c|

The nearest hit among the primitives (found by a 2-D DDA walk through a
uniform grid over x-y), the ground plane z = 0 and the sky is shaded:
photo textures sampled trilinearly from mip maps at the ray footprint (anti-
aliasing of texture detail), procedural windows / markings / checkerboards
box-filtered analytically over the footprint, Lambert lighting by a fixed sun.
Layout of the arrays: :mod:`.layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .layout import (
    BOX, BRIGHT, CHECK_NU, CHECK_NV, CHECK_SIZE, CHECK_U0, CHECK_V0, CONTRAST, CYLINDER, FRAME_W,
    G_ASPH_BRIGHT, G_ASPH_CONTRAST, G_ASPH_SCALE, G_ROT, G_TEX2, G_TEX2_MIX, G_TEX2_SCALE, G_WALK_CONTRAST, G_ASPH_TEX, G_DASH, G_ENABLED, G_GAP, G_LINE_HALF, G_NOISE_AMP,
    G_NOISE_SCALE, G_NOISE_TEX, G_ROAD_HALF, G_WALK, G_WALK_BRIGHT, G_WALK_SCALE, G_WALK_TEX, G_ZEBRA,
    GROUND, K_CHECKER, K_FACADE, K_FOLIAGE, KIND, MIX_B, NOISE_AMP, NOISE_SCALE, NOISE_TEX,
    OFF_AU, OFF_AV, OFF_BU, OFF_BV, SCALE_A, SCALE_B, SKY, SWAP_A, T_FAR, TEX_A, TEX_B,
    WIN_BRIGHT, WIN_H, WIN_SCALE, WIN_SX, WIN_SY, WIN_TEX, WIN_TOP, WIN_U0, WIN_W, WIN_Z0,
)

EPS = 1e-6
# Compilation of the per-sample code (speed; see scripts/bench_render.py):
# * _nrt=False: no reference counting. With it, every helper call (and every array
#   view such as ``prims[k]``) did atomic NRT_incref / NRT_decref pairs, ~40 % of the
#   kernel time. None of these functions allocates.
# * inline="always" for the helpers: one straight-line function per sample.
# * a value-safe fast-math subset: FMA contraction, reassociation, reciprocal
#   division, no signed zeros change results at rounding level only; no-NaN /
#   no-Inf are left out because np.inf is a sentinel here.
FM = {"contract", "reassoc", "nsz", "arcp", "afn"}
_POW2 = np.array([0.5 ** l for l in range(16)])  # mip level -> texel scale (exact)


# ------------------------------------------------------------------ textures
@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _mirror(i, n):
    """Mirrored repeat of integer texel index ``i`` for a power-of-two size ``n``."""
    p = i & (2 * n - 1)
    if p >= n:
        p = 2 * n - 1 - p
    return p


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _bilinear(data, off, w, x, y):
    x -= 0.5
    y -= 0.5
    fx0 = math.floor(x)
    fy0 = math.floor(y)
    fx = x - fx0
    fy = y - fy0
    i0 = int(fx0)
    j0 = int(fy0)
    ix0 = _mirror(i0, w)
    ix1 = _mirror(i0 + 1, w)
    r0 = off + _mirror(j0, w) * w
    r1 = off + _mirror(j0 + 1, w) * w
    a = (1 - fy) * ((1 - fx) * data[r0 + ix0] + fx * data[r0 + ix1]) + fy * ((1 - fx) * data[r1 + ix0] + fx * data[r1 + ix1])
    return a * (1.0 / 255.0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def tex_sample(data, info, nlev, k, u, v, fp_texels):
    """Trilinear sample of square texture ``k`` at level-0 texel coords (u, v), footprint in texels."""
    maxl = nlev[k] - 1
    if fp_texels > 1.0:
        mant, e = math.frexp(fp_texels)  # fp = mant 2^e, mant in [0.5, 1)
        l0 = e - 1
        if l0 >= maxl:
            l0 = maxl
            f = 0.0
        else:
            f = math.log2(fp_texels) - l0
    else:
        l0 = 0
        f = 0.0
    sc = _POW2[l0]
    a = _bilinear(data, info[k, l0, 0], info[k, l0, 1], u * sc, v * sc)
    if f > 1e-6 and l0 < maxl:
        b = _bilinear(data, info[k, l0 + 1, 0], info[k, l0 + 1, 1], 0.5 * u * sc, 0.5 * v * sc)
        a = (1 - f) * a + f * b
    return a


# ------------------------------------------------------- analytic filtering
@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _interval_cov(x, lo, hi, fp):
    """Fraction of [x - fp/2, x + fp/2] inside [lo, hi]."""
    a = x - 0.5 * fp
    b = x + 0.5 * fp
    ov = min(b, hi) - max(a, lo)
    return _clamp01(ov / fp) if ov > 0 else 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _periodic_cov(x, period, width, fp):
    """Fraction of the footprint inside [k*period, k*period + width] for any integer k."""
    if fp >= period:
        return width / period
    k = math.floor(x / period)
    c = 0.0
    for j in range(-1, 2):
        lo = (k + j) * period
        c += _interval_cov(x, lo, lo + width, fp)
    return _clamp01(c)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _tri(x):
    """Integral of the unit square wave (+1 on [0,1), -1 on [1,2)), period 2."""
    m = x - 2.0 * math.floor(x / 2.0)
    return 1.0 - abs(m - 1.0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _square_filtered(x, fp):
    """Box-filtered square wave (+1 on even cells, -1 on odd cells), footprint fp (cells)."""
    if fp < 1e-9:
        return 1.0 if (math.floor(x) % 2) == 0 else -1.0
    return (_tri(x + 0.5 * fp) - _tri(x - 0.5 * fp)) / fp


# ---------------------------------------------------------------- shading
@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _shade_material(mats, mi, u, v, fp, data, info, nlev):
    m = mats[mi]
    kind = int(m[KIND])
    if kind == K_CHECKER:
        size = m[CHECK_SIZE]
        x = (u - m[CHECK_U0]) / size
        y = (v - m[CHECK_V0]) / size
        f = fp / size
        inside = _interval_cov(x, 0.0, m[CHECK_NU], f) * _interval_cov(y, 0.0, m[CHECK_NV], f)
        c = 0.5 + 0.5 * _square_filtered(x, f) * _square_filtered(y, f)  # 1 on (even, even)
        val = 0.1 + 0.8 * c
        return inside * val + (1.0 - inside) * 0.95
    ua = (u + m[OFF_AU]) * m[SCALE_A]
    va = (v + m[OFF_AV]) * m[SCALE_A]
    if m[SWAP_A] > 0.5:
        ua, va = va, ua
    val = tex_sample(data, info, nlev, int(m[TEX_A]), ua, va, fp * m[SCALE_A])
    if m[MIX_B] > 0:
        b = tex_sample(data, info, nlev, int(m[TEX_B]), (v + m[OFF_BV]) * m[SCALE_B], (u + m[OFF_BU]) * m[SCALE_B], fp * m[SCALE_B])
        val = val * (1.0 - m[MIX_B] + 2.0 * m[MIX_B] * b)
    if m[NOISE_AMP] > 0:
        n = tex_sample(data, info, nlev, int(m[NOISE_TEX]), u * m[NOISE_SCALE], v * m[NOISE_SCALE], fp * m[NOISE_SCALE])
        val += m[NOISE_AMP] * (n - 0.5)
    if kind == K_FACADE and m[WIN_SX] > 0 and v > m[WIN_Z0] - m[FRAME_W] and v < m[WIN_TOP]:
        sx = m[WIN_SX]
        sy = m[WIN_SY]
        fw = m[FRAME_W]
        uu = u - m[WIN_U0]
        vv = v - m[WIN_Z0]
        top = m[WIN_TOP] - m[WIN_Z0]
        vcov_in = _periodic_cov(vv, sy, m[WIN_H], fp) * _interval_cov(vv, 0.0, top, fp)
        ucov_in = _periodic_cov(uu, sx, m[WIN_W], fp)
        inner = ucov_in * vcov_in
        outer = _periodic_cov(uu + fw, sx, m[WIN_W] + 2 * fw, fp) * _periodic_cov(vv + fw, sy, m[WIN_H] + 2 * fw, fp) \
            * _interval_cov(vv, -fw, top + fw, fp)
        frame = outer - inner
        if frame < 0:
            frame = 0.0
        if inner > 0:
            g = tex_sample(data, info, nlev, int(m[WIN_TEX]), uu * m[WIN_SCALE], vv * m[WIN_SCALE], fp * m[WIN_SCALE])
            wv = m[WIN_BRIGHT] * (0.35 + 0.9 * g)
        else:
            wv = 0.0
        val = val * (1.0 - outer) + inner * wv + frame * 0.92
    if kind == K_FOLIAGE:
        val = 0.15 + 0.7 * val
    return m[BRIGHT] + m[CONTRAST] * (val - 0.5)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _shade_ground(x, y, fp, g, xs, ys, data, info, nlev, cr, sr):
    """Ground at (x, y); ``cr, sr`` = cos / sin of the texture rotation ``g[G_ROT]`` (hoisted)."""
    rh = g[G_ROAD_HALF]
    dx = 1e9
    ix = -1
    for k in range(xs.shape[0]):
        d = abs(x - xs[k])
        if d < dx:
            dx = d
            ix = k
    dy = 1e9
    iy = -1
    for k in range(ys.shape[0]):
        d = abs(y - ys[k])
        if d < dy:
            dy = d
            iy = k
    dmin = min(dx, dy)
    # road coverage (footprint-filtered edge at the curb)
    road = _interval_cov(dmin, -1e9, rh, fp)
    curb = _interval_cov(dmin, rh, rh + 0.25, fp)
    na = tex_sample(data, info, nlev, int(g[G_NOISE_TEX]), x * g[G_NOISE_SCALE], y * g[G_NOISE_SCALE], fp * g[G_NOISE_SCALE])
    ru = cr * x - sr * y
    rv = sr * x + cr * y
    # a second photograph at an incommensurate scale breaks the repetition of the first
    mod = 1.0
    if g[G_TEX2_MIX] > 0.0:
        t2 = tex_sample(data, info, nlev, int(g[G_TEX2]), rv * g[G_TEX2_SCALE], ru * g[G_TEX2_SCALE], fp * g[G_TEX2_SCALE])
        mod = 1.0 - g[G_TEX2_MIX] + 2.0 * g[G_TEX2_MIX] * t2
    asph = 0.0
    walk = 0.0
    if road > 0.0:
        asph = tex_sample(data, info, nlev, int(g[G_ASPH_TEX]), ru * g[G_ASPH_SCALE], rv * g[G_ASPH_SCALE], fp * g[G_ASPH_SCALE])
        asph = g[G_ASPH_BRIGHT] * (1.0 + g[G_ASPH_CONTRAST] * (asph - 0.5)) * mod + g[G_NOISE_AMP] * (na - 0.5)
    if road < 1.0:
        walk = tex_sample(data, info, nlev, int(g[G_WALK_TEX]), y * g[G_WALK_SCALE], x * g[G_WALK_SCALE], fp * g[G_WALK_SCALE])
        walk = g[G_WALK_BRIGHT] * (1.0 + g[G_WALK_CONTRAST] * (walk - 0.5)) * mod + g[G_NOISE_AMP] * (na - 0.5)
    # markings: dashed centre lines outside intersections, zebra crossings next to them
    lh = g[G_LINE_HALF]
    mark = 0.0
    if dx < rh and dy > rh:  # on a street running along y, outside the crossing
        along = y - ys[iy]
        line = _interval_cov(x - xs[ix], -lh, lh, fp) * _periodic_cov(along + 1000.0, g[G_DASH] + g[G_GAP], g[G_DASH], fp)
        zebra = _interval_cov(abs(along), rh + 1.0, rh + 1.0 + g[G_ZEBRA], fp) * _periodic_cov(x - xs[ix] + 1000.25, 1.0, 0.5, fp)
        mark = max(line, zebra)
    elif dy < rh and dx > rh:
        along = x - xs[ix]
        line = _interval_cov(y - ys[iy], -lh, lh, fp) * _periodic_cov(along + 1000.0, g[G_DASH] + g[G_GAP], g[G_DASH], fp)
        zebra = _interval_cov(abs(along), rh + 1.0, rh + 1.0 + g[G_ZEBRA], fp) * _periodic_cov(y - ys[iy] + 1000.25, 1.0, 0.5, fp)
        mark = max(line, zebra)
    road_val = asph * (1.0 - mark) + mark * (0.85 + 0.1 * na)
    side_val = walk * (1.0 - curb) + curb * 0.75
    return road * road_val + (1.0 - road) * side_val


# ------------------------------------------------------------ intersection
@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _hit_box(p, ox, oy, oz, dx, dy, dz, idx, idy, idz):
    """Entry distance and entry axis (0,1,2) of a ray into a box; (inf, -1) if missed."""
    t0 = (p[0] - ox) * idx
    t1 = (p[1] - ox) * idx
    if t0 > t1:
        t0, t1 = t1, t0
    tmin, tmax, ax = t0, t1, 0
    t0 = (p[2] - oy) * idy
    t1 = (p[3] - oy) * idy
    if t0 > t1:
        t0, t1 = t1, t0
    if t0 > tmin:
        tmin, ax = t0, 1
    if t1 < tmax:
        tmax = t1
    t0 = (p[4] - oz) * idz
    t1 = (p[5] - oz) * idz
    if t0 > t1:
        t0, t1 = t1, t0
    if t0 > tmin:
        tmin, ax = t0, 2
    if t1 < tmax:
        tmax = t1
    if tmax < tmin or tmin <= EPS:
        return np.inf, -1
    return tmin, ax


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _hit_cylinder(p, ox, oy, oz, dx, dy, dz):
    a = dx * dx + dy * dy
    if a < 1e-14:
        return np.inf
    fx = ox - p[0]
    fy = oy - p[1]
    b = 2.0 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - p[2] * p[2]
    disc = b * b - 4 * a * c
    if disc < 0:
        return np.inf
    t = (-b - math.sqrt(disc)) / (2 * a)
    if t <= EPS:
        return np.inf
    z = oz + t * dz
    if z < p[3] or z > p[4]:
        return np.inf
    return t


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _hit_sphere(p, ox, oy, oz, dx, dy, dz):
    fx = ox - p[0]
    fy = oy - p[1]
    fz = oz - p[2]
    b = fx * dx + fy * dy + fz * dz
    c = fx * fx + fy * fy + fz * fz - p[3] * p[3]
    disc = b * b - c
    if disc < 0:
        return np.inf
    t = -b - math.sqrt(disc)
    if t <= EPS:
        return np.inf
    return t


@njit(cache=True, inline="always", error_model="numpy", fastmath=FM, _nrt=False)
def _cast(ox, oy, oz, dx, dy, dz, prims, ptype, gx0, gy0, cs, nx, ny, cstart, citems, czmax, ground_on, zmax):
    """Nearest hit: (t, prim index or GROUND / SKY, box axis); ``zmax`` = top of all primitives."""
    best = T_FAR
    hit = SKY
    hax = -1
    if ground_on and dz < -1e-12:
        tg = -oz / dz
        if tg > EPS and tg < best:
            best = tg
            hit = GROUND
    idx = 1.0 / dx if abs(dx) > 1e-15 else 1e30
    idy = 1.0 / dy if abs(dy) > 1e-15 else 1e30
    idz = 1.0 / dz if abs(dz) > 1e-15 else 1e30
    # clip to the grid rectangle
    gx1 = gx0 + nx * cs
    gy1 = gy0 + ny * cs
    t0 = (gx0 - ox) * idx
    t1 = (gx1 - ox) * idx
    if t0 > t1:
        t0, t1 = t1, t0
    s0 = (gy0 - oy) * idy
    s1 = (gy1 - oy) * idy
    if s0 > s1:
        s0, s1 = s1, s0
    tin = max(t0, s0, 0.0)
    tout = min(t1, s1, best)
    if dz > 1e-12:  # above every primitive the ray can only meet the sky
        tout = min(tout, (zmax - oz) / dz)
    elif oz > zmax:
        if dz > -1e-12:
            return best, hit, hax
        tin = max(tin, (zmax - oz) / dz)
    if tin > tout:
        return best, hit, hax
    px = ox + tin * dx
    py = oy + tin * dy
    ix = min(max(int((px - gx0) / cs), 0), nx - 1)
    iy = min(max(int((py - gy0) / cs), 0), ny - 1)
    stx = 1 if dx > 0 else -1
    sty = 1 if dy > 0 else -1
    tnx = ((gx0 + (ix + (1 if dx > 0 else 0)) * cs) - ox) * idx if abs(dx) > 1e-15 else np.inf
    tny = ((gy0 + (iy + (1 if dy > 0 else 0)) * cs) - oy) * idy if abs(dy) > 1e-15 else np.inf
    tdx = cs * abs(idx) if abs(dx) > 1e-15 else np.inf
    tdy = cs * abs(idy) if abs(dy) > 1e-15 else np.inf
    tcell = tin
    while True:
        c = iy * nx + ix
        texit = min(tnx, tny)
        zlo = oz + (tcell if dz > 0 else min(texit, tout)) * dz
        jstart = cstart[c] if zlo <= czmax[c] else cstart[c + 1]  # ray passes above the cell's contents
        for j in range(jstart, cstart[c + 1]):
            k = citems[j]
            if k == hit:  # already the nearest hit (found in an earlier cell)
                continue
            pt = ptype[k]
            if pt == BOX:
                t, ax = _hit_box(prims[k], ox, oy, oz, dx, dy, dz, idx, idy, idz)
            elif pt == CYLINDER:
                t = _hit_cylinder(prims[k], ox, oy, oz, dx, dy, dz)
                ax = -1
            else:
                t = _hit_sphere(prims[k], ox, oy, oz, dx, dy, dz)
                ax = -1
            if t < best:
                best = t
                hit = k
                hax = ax
        if best <= texit or texit >= tout:
            break
        tcell = texit
        if tnx < tny:
            ix += stx
            tnx += tdx
            if ix < 0 or ix >= nx:
                break
        else:
            iy += sty
            tny += tdy
            if iy < 0 or iy >= ny:
                break
        if tcell > best:
            break
    return best, hit, hax


@njit(cache=True, error_model="numpy", fastmath=FM, _nrt=False)
def trace_samples(ray_c, s_time, pose_R, pose_C, t0, dt, pix_ang,
                  prims, ptype, pmat, gx0, gy0, cs, nx, ny, cstart, citems, czmax,
                  mats, ground, xs, ys, data, info, nlev, sun, zmax,
                  out_val, out_id, out_dist):
    """Trace ``n`` samples (see module docstring); ``pose_R``/``pose_C`` = world_from_cam table at t0 + j dt.

    ``out_id``: ``8 * prim + face`` for primitives, -1 ground, -2 sky (edge detection for AA).
    """
    n = ray_c.shape[0]
    m = pose_R.shape[0]
    ground_on = ground[G_ENABLED] > 0.5
    g_cr = math.cos(ground[G_ROT])
    g_sr = math.sin(ground[G_ROT])
    for i in range(n):
        fj = (s_time[i] - t0) / dt
        j = int(math.floor(fj))
        if j < 0:
            j = 0
        if j > m - 2:
            j = m - 2
        a = fj - j
        # interpolated world_from_cam
        cx = (1 - a) * pose_C[j, 0] + a * pose_C[j + 1, 0]
        cy = (1 - a) * pose_C[j, 1] + a * pose_C[j + 1, 1]
        cz = (1 - a) * pose_C[j, 2] + a * pose_C[j + 1, 2]
        rx = ray_c[i, 0]
        ry = ray_c[i, 1]
        rz = ray_c[i, 2]
        dx = ((1 - a) * pose_R[j, 0, 0] + a * pose_R[j + 1, 0, 0]) * rx + ((1 - a) * pose_R[j, 0, 1] + a * pose_R[j + 1, 0, 1]) * ry + ((1 - a) * pose_R[j, 0, 2] + a * pose_R[j + 1, 0, 2]) * rz
        dy = ((1 - a) * pose_R[j, 1, 0] + a * pose_R[j + 1, 1, 0]) * rx + ((1 - a) * pose_R[j, 1, 1] + a * pose_R[j + 1, 1, 1]) * ry + ((1 - a) * pose_R[j, 1, 2] + a * pose_R[j + 1, 1, 2]) * rz
        dz = ((1 - a) * pose_R[j, 2, 0] + a * pose_R[j + 1, 2, 0]) * rx + ((1 - a) * pose_R[j, 2, 1] + a * pose_R[j + 1, 2, 1]) * ry + ((1 - a) * pose_R[j, 2, 2] + a * pose_R[j + 1, 2, 2]) * rz
        nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
        dx /= nrm
        dy /= nrm
        dz /= nrm
        # the ray's angular footprint grows with the ray's off-axis angle (|d_c| / d_c.z)
        rn = math.sqrt(rx * rx + ry * ry + rz * rz)
        ang = pix_ang * (rz / rn) if rz > 0 else pix_ang
        t, hit, ax = _cast(cx, cy, cz, dx, dy, dz, prims, ptype, gx0, gy0, cs, nx, ny, cstart, citems, czmax, ground_on, zmax)
        out_dist[i] = t
        if hit == SKY:
            out_val[i] = 0.93 - 0.22 * max(dz, 0.0)
            out_id[i] = SKY
            continue
        px = cx + t * dx
        py = cy + t * dy
        pz = cz + t * dz
        if hit == GROUND:
            cosi = abs(dz)
            fp = t * ang / math.sqrt(max(cosi, 0.03))
            val = _shade_ground(px, py, fp, ground, xs, ys, data, info, nlev, g_cr, g_sr)
            out_val[i] = val * (0.62 + 0.45 * max(sun[2], 0.0))
            out_id[i] = GROUND
            continue
        p = prims[hit]
        pt = ptype[hit]
        if pt == BOX:
            if ax == 0:
                nxv, nyv, nzv = (-1.0 if dx > 0 else 1.0), 0.0, 0.0
                u = py - p[2]
                v = pz - p[4]
                face = 0 if dx > 0 else 1
            elif ax == 1:
                nxv, nyv, nzv = 0.0, (-1.0 if dy > 0 else 1.0), 0.0
                u = px - p[0]
                v = pz - p[4]
                face = 2 if dy > 0 else 3
            else:
                nxv, nyv, nzv = 0.0, 0.0, (-1.0 if dz > 0 else 1.0)
                u = px - p[0]
                v = py - p[2]
                face = 4 if dz > 0 else 5
        elif pt == CYLINDER:
            nxv = (px - p[0]) / p[2]
            nyv = (py - p[1]) / p[2]
            nzv = 0.0
            u = math.atan2(nyv, nxv) * p[2]
            v = pz - p[3]
            face = 0
        else:
            nxv = (px - p[0]) / p[3]
            nyv = (py - p[1]) / p[3]
            nzv = (pz - p[2]) / p[3]
            u = math.atan2(nyv, nxv) * p[3]
            v = math.acos(max(-1.0, min(1.0, nzv))) * p[3]
            face = 0
        cosi = abs(dx * nxv + dy * nyv + dz * nzv)
        fp = t * ang / math.sqrt(max(cosi, 0.03))
        val = _shade_material(mats, pmat[hit], u, v, fp, data, info, nlev)
        lam = nxv * sun[0] + nyv * sun[1] + nzv * sun[2]
        out_val[i] = val * (0.62 + 0.45 * max(lam, 0.0))
        out_id[i] = 8 * hit + face


@njit(cache=True, error_model="numpy")
def edge_mask(ids, val, thr, out):
    """``out[y, x]``: a 4-neighbour sees another id and differs in value by more than ``thr``.

    Differences in float64 (as ``numpy`` on float64 images).
    """
    h, w = ids.shape
    for y in range(h):
        for x in range(w):
            out[y, x] = False
    for y in range(h):
        for x in range(w):
            a = np.float64(val[y, x])
            if x + 1 < w and ids[y, x] != ids[y, x + 1] and abs(np.float64(val[y, x + 1]) - a) > thr:
                out[y, x] = True
                out[y, x + 1] = True
            if y + 1 < h and ids[y, x] != ids[y + 1, x] and abs(np.float64(val[y + 1, x]) - a) > thr:
                out[y, x] = True
                out[y + 1, x] = True
