"""Procedural city: a grid of streets lined with facades, street furniture, textured ground.

Streets run along x (at ``y = ys[j]``) and along y (at ``x = xs[i]``); blocks
between them carry buildings along their four edges (random width, depth,
height 6-32 m, setback 0-4 m) and a lower core that closes the view through
gaps. Along the sidewalks stand poles (some with signs) and trees (cylinder
trunk, sphere crown). Every building gets its own material: one of the
photographs of :mod:`.textures` at a random scale and offset, modulated by a
second photograph and by multi-octave noise, with a random window grid. All
randomness comes from ``numpy.random.default_rng(seed)``. World: z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout as L
from .scene import Scene, material
from .textures import FACADE_PHOTOS, SIGN_PHOTOS, TextureBank, default_bank


@dataclass
class CityParams:
    n_x: int = 6  # streets along y (count of x positions)
    n_y: int = 6
    block_min: float = 55.0
    block_max: float = 95.0
    road_half: float = 6.0  # half width of the carriageway
    walk: float = 3.5  # sidewalk width
    height_min: float = 6.0
    height_max: float = 32.0
    tree_prob: float = 0.6  # probability a street side has trees
    pole_spacing: float = 22.0
    ground_contrast: float = 0.7  # contrast of the asphalt photograph
    ground_mix: float = 0.0  # weight of a second photograph on the ground (0: off, saves a texture fetch)
    facade_scale: tuple[float, ...] = (45.0, 160.0)  # texels per metre of the main facade photograph
    facade_mix: tuple[float, ...] = (0.3, 0.6)  # weight of the second photograph
    facade_contrast: tuple[float, ...] = (0.9, 1.3)


def _photo_ids(bank: TextureBank, names) -> list[int]:
    return [bank.index(f"photo:{n}") for n in names]


def _facade_material(rng, bank: TextureBank, height: float, p: "CityParams") -> np.ndarray:
    photos = _photo_ids(bank, FACADE_PHOTOS)
    noises = bank.ids_with_prefix("noise:")
    a = int(rng.choice(photos))
    b = int(rng.choice(photos))
    floor_h = rng.uniform(2.9, 3.8)
    sx = rng.uniform(2.4, 4.5)
    win_w = sx * rng.uniform(0.35, 0.7)
    win_h = floor_h * rng.uniform(0.4, 0.65)
    windows = rng.random() < 0.85
    return material(
        L.K_FACADE,
        tex_a=a, scale_a=rng.uniform(p.facade_scale[0], p.facade_scale[1]), off_au=rng.uniform(0, 50), off_av=rng.uniform(0, 50),
        swap_a=float(rng.random() < 0.3),
        tex_b=b, scale_b=rng.uniform(8, 30), off_bu=rng.uniform(0, 50), off_bv=rng.uniform(0, 50),
        mix_b=rng.uniform(p.facade_mix[0], p.facade_mix[1]),
        noise_tex=int(rng.choice(noises)), noise_scale=rng.uniform(25, 90), noise_amp=rng.uniform(0.15, 0.4),
        bright=rng.uniform(0.38, 0.68), contrast=rng.uniform(p.facade_contrast[0], p.facade_contrast[1]),
        win_sx=sx if windows else 0.0, win_sy=floor_h, win_w=win_w, win_h=win_h,
        win_z0=rng.uniform(0.8, 1.6) + (floor_h if rng.random() < 0.5 else 0.0),
        win_tex=int(rng.choice(photos)), win_scale=rng.uniform(60, 200), win_bright=rng.uniform(0.25, 0.6),
        frame_w=rng.uniform(0.06, 0.18), win_u0=rng.uniform(0.3, 1.5), win_top=height - rng.uniform(0.4, 1.2),
    )


def _surface_material(rng, bank: TextureBank, names, bright, contrast, scale) -> np.ndarray:
    photos = _photo_ids(bank, names)
    noises = bank.ids_with_prefix("noise:")
    return material(
        L.K_SURFACE, tex_a=int(rng.choice(photos)), scale_a=scale, off_au=rng.uniform(0, 20), off_av=rng.uniform(0, 20),
        noise_tex=int(rng.choice(noises)), noise_scale=rng.uniform(30, 90), noise_amp=0.2,
        bright=bright, contrast=contrast,
    )


_CACHE: dict[tuple, Scene] = {}


def build_city(seed: int, params: CityParams | None = None, bank: TextureBank | None = None) -> Scene:
    """The city for ``seed`` (memoised per process when the default texture bank is used)."""
    key = (int(seed), tuple(sorted(vars(params or CityParams()).items())))
    if bank is None and key in _CACHE:
        return _CACHE[key]
    scene = _build_city(seed, params, bank)
    if bank is None:
        _CACHE.clear()
        _CACHE[key] = scene
    return scene


def _build_city(seed: int, params: CityParams | None, bank: TextureBank | None) -> Scene:
    p = params or CityParams()
    bank = bank or default_bank()
    rng = np.random.default_rng(seed)
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(p.block_min, p.block_max, p.n_x - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(p.block_min, p.block_max, p.n_y - 1))])
    hw = p.road_half + p.walk
    prims: list[list[float]] = []
    ptype: list[int] = []
    pmat: list[int] = []
    mats: list[np.ndarray] = []

    def add(kind: int, geom, mat_row: np.ndarray | int) -> None:
        if isinstance(mat_row, np.ndarray):
            mats.append(mat_row)
            mi = len(mats) - 1
        else:
            mi = mat_row
        g = list(geom) + [0.0] * (6 - len(geom))
        prims.append(g)
        ptype.append(kind)
        pmat.append(mi)

    roof = _surface_material(rng, bank, ("gravel.png", "moon.png"), 0.45, 0.6, 60.0)
    mats.append(roof)
    roof_id = 0

    # blocks (including an outer ring of blocks beyond the outermost streets)
    ex = np.concatenate([[xs[0] - p.block_max], xs, [xs[-1] + p.block_max]])
    ey = np.concatenate([[ys[0] - p.block_max], ys, [ys[-1] + p.block_max]])
    for i in range(len(ex) - 1):
        for j in range(len(ey) - 1):
            bx0, bx1 = ex[i] + hw, ex[i + 1] - hw
            by0, by1 = ey[j] + hw, ey[j + 1] - hw
            if bx1 - bx0 < 10 or by1 - by0 < 10:
                continue
            core_h = rng.uniform(5, 12)
            add(L.BOX, [bx0 + 12, bx1 - 12, by0 + 12, by1 - 12, 0.0, core_h], roof_id)
            for side in range(4):
                along0, along1 = (bx0, bx1) if side < 2 else (by0, by1)
                pos = along0
                while pos < along1 - 4:
                    w = min(rng.uniform(8, 26), along1 - pos)
                    depth = rng.uniform(10, 18)
                    setback = rng.uniform(0, 4) if rng.random() < 0.6 else 0.0
                    h = rng.uniform(p.height_min, p.height_max)
                    m = _facade_material(rng, bank, h, p)
                    if side == 0:  # south edge, facade faces -y
                        g = [pos, pos + w, by0 + setback, by0 + setback + depth, 0.0, h]
                    elif side == 1:  # north edge, faces +y
                        g = [pos, pos + w, by1 - setback - depth, by1 - setback, 0.0, h]
                    elif side == 2:  # west edge, faces -x
                        g = [bx0 + setback, bx0 + setback + depth, pos, pos + w, 0.0, h]
                    else:
                        g = [bx1 - setback - depth, bx1 - setback, pos, pos + w, 0.0, h]
                    add(L.BOX, g, m)
                    pos += w + (rng.uniform(0.5, 4) if rng.random() < 0.25 else 0.0)

    # street furniture along both sides of every street segment
    pole_mat = _surface_material(rng, bank, ("gravel.png", "moon.png"), 0.42, 0.5, 200.0)
    mats.append(pole_mat)
    pole_id = len(mats) - 1
    bark = _surface_material(rng, bank, ("gravel.png", "grass.png"), 0.3, 0.7, 260.0)
    mats.append(bark)
    bark_id = len(mats) - 1
    sign_ids = _photo_ids(bank, SIGN_PHOTOS)
    noises = bank.ids_with_prefix("noise:")

    def furnish(line_c: float, a0: float, a1: float, along_x: bool) -> None:
        for side in (-1.0, 1.0):
            off = line_c + side * (p.road_half + 0.7)
            trees = rng.random() < p.tree_prob
            s = a0 + rng.uniform(2, 8)
            while s < a1 - 2:
                if trees:
                    r = rng.uniform(0.12, 0.25)
                    th = rng.uniform(2.5, 4.0)
                    toff = off + side * 1.0
                    cx, cy = (s, toff) if along_x else (toff, s)
                    add(L.CYLINDER, [cx, cy, r, 0.0, th + 0.5], bark_id)
                    cr = rng.uniform(1.4, 2.6)
                    foli = material(L.K_FOLIAGE, tex_a=bank.index("photo:grass.png"), scale_a=rng.uniform(150, 400),
                                    off_au=rng.uniform(0, 9), off_av=rng.uniform(0, 9),
                                    noise_tex=int(rng.choice(noises)), noise_scale=rng.uniform(20, 60), noise_amp=0.35,
                                    bright=rng.uniform(0.3, 0.45), contrast=0.9)
                    add(L.SPHERE, [cx, cy, th + cr * 0.8, cr], foli)
                    s += rng.uniform(7, 13)
                else:
                    s += rng.uniform(0.6, 1.4) * p.pole_spacing
                if rng.random() < 0.55:
                    ps = s - rng.uniform(2, 4)
                    cx, cy = (ps, off) if along_x else (off, ps)
                    ph = rng.uniform(3.5, 8.0)
                    add(L.CYLINDER, [cx, cy, rng.uniform(0.05, 0.11), 0.0, ph], pole_id)
                    if rng.random() < 0.6:
                        sw, sh = rng.uniform(0.5, 1.0), rng.uniform(0.5, 1.2)
                        z0 = rng.uniform(2.2, min(3.2, ph - sh))
                        sm = material(L.K_SIGN, tex_a=int(rng.choice(sign_ids)), scale_a=rng.uniform(250, 600),
                                      off_au=rng.uniform(0, 5), off_av=rng.uniform(0, 5), bright=rng.uniform(0.45, 0.7),
                                      contrast=1.2)
                        # a plate facing along the street, just beside the pole
                        if along_x:
                            g = [cx - 0.02, cx + 0.02, cy - sw / 2, cy + sw / 2, z0, z0 + sh]
                        else:
                            g = [cx - sw / 2, cx + sw / 2, cy - 0.02, cy + 0.02, z0, z0 + sh]
                        add(L.BOX, g, sm)

    for k in range(len(ys)):  # streets along x at y = ys[k]
        for i in range(len(xs) - 1):
            furnish(ys[k], xs[i] + hw, xs[i + 1] - hw, True)
    for k in range(len(xs)):
        for j in range(len(ys) - 1):
            furnish(xs[k], ys[j] + hw, ys[j + 1] - hw, False)

    g = np.zeros(L.N_GROUND)
    g[L.G_ENABLED] = 1.0
    g[L.G_ROAD_HALF] = p.road_half
    g[L.G_WALK] = p.walk
    g[L.G_ASPH_TEX] = bank.index("photo:gravel.png")
    g[L.G_ASPH_SCALE] = rng.uniform(180, 260)
    g[L.G_WALK_TEX] = bank.index("photo:brick.png")
    g[L.G_WALK_SCALE] = rng.uniform(120, 200)
    g[L.G_NOISE_TEX] = bank.index("noise:1")
    g[L.G_NOISE_SCALE] = 20.0
    g[L.G_NOISE_AMP] = 0.25
    g[L.G_DASH], g[L.G_GAP], g[L.G_LINE_HALF], g[L.G_ZEBRA] = 3.0, 3.0, 0.08, 3.0
    g[L.G_ASPH_BRIGHT], g[L.G_WALK_BRIGHT] = 0.42, 0.6
    g[L.G_ASPH_CONTRAST], g[L.G_WALK_CONTRAST] = p.ground_contrast, 0.9
    g[L.G_ROT] = rng.uniform(0.3, 1.2)
    g[L.G_TEX2] = bank.index("photo:moon.png")
    g[L.G_TEX2_SCALE] = rng.uniform(9.0, 14.0)
    g[L.G_TEX2_MIX] = p.ground_mix
    return Scene(np.array(prims), np.array(ptype), np.array(pmat), np.array(mats), g, xs, ys, bank)
