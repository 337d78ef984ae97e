"""Scene container and its uniform-grid acceleration structure.

A :class:`Scene` holds primitives (boxes, vertical cylinders, spheres; columns
in :mod:`.layout`), one material per primitive, the ground plane ``z = 0``
(streets along ``x = xs[k]`` and ``y = ys[k]``) and the texture bank. World
frame: metric, right-handed, z up. ``build_grid`` bins primitives into square
x-y cells of ``cell_m`` metres (CSR lists) for the DDA walk in :mod:`.kernels`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import layout as L
from .textures import TextureBank


@dataclass
class Grid:
    x0: float
    y0: float
    cell: float
    nx: int
    ny: int
    start: np.ndarray  # int64 (nx*ny + 1,)
    items: np.ndarray  # int64
    zmax: np.ndarray  # float64 (nx*ny,) top of the primitives in each cell (-inf if empty)


@dataclass
class Scene:
    prims: np.ndarray  # (n, 6) float64
    ptype: np.ndarray  # (n,) int64
    pmat: np.ndarray  # (n,) int64
    mats: np.ndarray  # (m, N_MAT) float64
    ground: np.ndarray  # (N_GROUND,) float64
    xs: np.ndarray  # street centre x (streets running along y)
    ys: np.ndarray  # street centre y (streets running along x)
    bank: TextureBank
    sun: np.ndarray = field(default_factory=lambda: np.array([0.45, -0.55, 0.70]) / np.linalg.norm([0.45, -0.55, 0.70]))
    grid: Grid | None = None

    def __post_init__(self) -> None:
        self.prims = np.ascontiguousarray(self.prims, dtype=np.float64).reshape(-1, 6)
        self.ptype = np.ascontiguousarray(self.ptype, dtype=np.int64)
        self.pmat = np.ascontiguousarray(self.pmat, dtype=np.int64)
        self.mats = np.ascontiguousarray(self.mats, dtype=np.float64).reshape(-1, L.N_MAT)
        self.ground = np.ascontiguousarray(self.ground, dtype=np.float64)
        self.xs = np.ascontiguousarray(self.xs, dtype=np.float64)
        self.ys = np.ascontiguousarray(self.ys, dtype=np.float64)
        if len(self.xs) == 0:
            self.xs = np.array([1e7])
        if len(self.ys) == 0:
            self.ys = np.array([1e7])
        if self.grid is None:
            self.grid = build_grid(self.prims, self.ptype)

    @property
    def zmax(self) -> float:
        """Top of the highest primitive (rays above it only meet the sky)."""
        if len(self.prims) == 0:
            return 0.0
        return float(prim_tops(self.prims, self.ptype).max()) + 0.01

    @property
    def n_prims(self) -> int:
        return len(self.prims)


def footprint_xy(prims: np.ndarray, ptype: np.ndarray) -> np.ndarray:
    """x-y bounding rectangles (n, 4): xmin, xmax, ymin, ymax."""
    out = np.empty((len(prims), 4))
    for k, (p, t) in enumerate(zip(prims, ptype)):
        if t == L.BOX:
            out[k] = p[0], p[1], p[2], p[3]
        elif t == L.CYLINDER:
            out[k] = p[0] - p[2], p[0] + p[2], p[1] - p[2], p[1] + p[2]
        else:
            out[k] = p[0] - p[3], p[0] + p[3], p[1] - p[3], p[1] + p[3]
    return out


def build_grid(prims: np.ndarray, ptype: np.ndarray, cell_m: float = 4.0) -> Grid:
    if len(prims) == 0:
        return Grid(0.0, 0.0, cell_m, 1, 1, np.zeros(2, np.int64), np.zeros(0, np.int64), np.full(1, -np.inf))
    fp = footprint_xy(prims, ptype)
    x0, y0 = fp[:, 0].min() - 1.0, fp[:, 2].min() - 1.0
    nx = max(1, int(np.ceil((fp[:, 1].max() + 1.0 - x0) / cell_m)))
    ny = max(1, int(np.ceil((fp[:, 3].max() + 1.0 - y0) / cell_m)))
    buckets: list[list[int]] = [[] for _ in range(nx * ny)]
    for k, (a, b, c, d) in enumerate(fp):
        i0, i1 = int((a - x0) // cell_m), int((b - x0) // cell_m)
        j0, j1 = int((c - y0) // cell_m), int((d - y0) // cell_m)
        for j in range(max(j0, 0), min(j1, ny - 1) + 1):
            for i in range(max(i0, 0), min(i1, nx - 1) + 1):
                buckets[j * nx + i].append(k)
    start = np.zeros(nx * ny + 1, np.int64)
    start[1:] = np.cumsum([len(b) for b in buckets])
    items = np.array([k for b in buckets for k in b], dtype=np.int64)
    top = prim_tops(prims, ptype)
    zmax = np.array([top[b].max() if b else -np.inf for b in buckets], dtype=np.float64)
    return Grid(float(x0), float(y0), float(cell_m), nx, ny, start, items, zmax)


def prim_tops(prims: np.ndarray, ptype: np.ndarray) -> np.ndarray:
    """Highest z of each primitive."""
    return np.where(ptype == L.BOX, prims[:, 5], np.where(ptype == L.CYLINDER, prims[:, 4], prims[:, 2] + prims[:, 3]))


def material(kind: int, **kw: float) -> np.ndarray:
    """One material row; keyword names are the :mod:`.layout` column names in lower case."""
    m = np.zeros(L.N_MAT)
    m[L.KIND] = kind
    m[L.BRIGHT] = 0.5
    m[L.CONTRAST] = 1.0
    for k, v in kw.items():
        m[getattr(L, k.upper())] = v
    return m


def no_ground() -> np.ndarray:
    g = np.zeros(L.N_GROUND)
    g[L.G_ENABLED] = 0.0
    return g
