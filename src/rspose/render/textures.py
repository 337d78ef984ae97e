"""Texture bank: real photographs (scikit-image's bundled samples) plus procedural noise.

Source photographs ship offline inside the ``scikit-image`` wheel
(``skimage/data/*.png``); they are read as grey, contrast-equalised (CLAHE) and
scaled to [0, 1]. Procedural textures are seeded, tileable multi-octave value
noise. Every texture is stored with its mip pyramid (2x2 box averages) in one
flat uint8 array (value * 255) so that the numba kernels can sample it:

    info[k, level] = (offset, width, height)      level 0 = full size

Sampling (:mod:`.kernels`) is trilinear with mirrored repeat, so photographs
tile without seams; all textures are square with a power-of-two side so that
wrapping is a bit mask.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

# Photographs used for surfaces, by role. All ship in scikit-image's wheel.
# Only images that scikit-image documents as CC0 / public domain / without copyright
# restrictions (see skimage/data/_fetchers.py docstrings).
FACADE_PHOTOS = (
    "brick.png", "gravel.png", "camera.png", "coffee.png", "chelsea.png", "astronaut.png",
    "coins.png", "moon.png", "rocket.jpg", "hubble_deep_field.jpg", "retina.jpg", "ihc.png",
    "cell.png", "grass.png",
)
SIGN_PHOTOS = ("text.png", "page.png", "coins.png", "horse.png", "clock_motion.png")
GROUND_PHOTOS = ("gravel.png", "brick.png", "grass.png")
MAX_LEVELS = 12
TEX_SIZE = 512  # every texture is TEX_SIZE x TEX_SIZE (a power of two)


class TextureError(RuntimeError):
    pass


def photo_dir() -> Path:
    spec = importlib.util.find_spec("skimage")
    if spec is None or spec.origin is None:
        raise TextureError("scikit-image is not installed; its bundled photographs texture the city (pip install scikit-image)")
    d = Path(spec.origin).parent / "data"
    if not (d / "brick.png").is_file():
        raise TextureError(f"scikit-image sample photographs not found in {d}")
    return d


@lru_cache(maxsize=None)
def load_photo(name: str) -> np.ndarray:
    """Grey float32 [0, 1], CLAHE-equalised, from scikit-image's data folder."""
    try:  # Pillow: quiet about the ICC profiles of some samples
        with Image.open(photo_dir() / name) as im:
            img = np.asarray(im.convert("L"), dtype=np.uint8)
    except OSError as exc:
        raise TextureError(f"cannot read photograph {name}: {exc}") from None
    if min(img.shape) > 900:  # big scans: keep the central part
        h, w = img.shape
        img = img[h // 2 - 450:h // 2 + 450, w // 2 - 450:w // 2 + 450]
    img = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8)).apply(img)
    img = cv2.resize(img, (TEX_SIZE, TEX_SIZE), interpolation=cv2.INTER_AREA)  # power of two: cheap wrapping
    f = img.astype(np.float32) / 255.0
    lo, hi = np.percentile(f, [1, 99])
    return np.clip((f - lo) / max(hi - lo, 1e-3), 0, 1).astype(np.float32)


def value_noise(size: int, seed: int, octaves: int = 6, base_cells: int = 4, persistence: float = 0.6) -> np.ndarray:
    """Tileable fractal value noise (size x size), float32 in [0, 1]."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size, size), np.float64)
    amp, total = 1.0, 0.0
    cells = base_cells
    for _ in range(octaves):
        if cells > size:
            break
        g = rng.random((cells, cells))
        # periodic bicubic upsampling: tile 3x3, resize, crop the middle
        big = cv2.resize(np.tile(g, (3, 3)), (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
        out += amp * big[size:2 * size, size:2 * size]
        total += amp
        amp *= persistence
        cells *= 2
    out /= total
    lo, hi = np.percentile(out, [0.5, 99.5])
    return np.clip((out - lo) / (hi - lo), 0, 1).astype(np.float32)


def mip_pyramid(img: np.ndarray) -> list[np.ndarray]:
    levels = [img.astype(np.float32)]
    while min(levels[-1].shape) >= 2 and len(levels) < MAX_LEVELS:
        a = levels[-1]
        h, w = (a.shape[0] // 2) * 2, (a.shape[1] // 2) * 2
        a = a[:h, :w]
        levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    return levels


@dataclass
class TextureBank:
    """Flat storage of textures with mip levels (see module docstring)."""

    data: np.ndarray  # uint8 flat (value / 255)
    info: np.ndarray  # int64 (n_tex, MAX_LEVELS, 3): offset, width, height
    n_levels: np.ndarray  # int64 (n_tex,)
    names: list[str]
    width0: np.ndarray  # float64 (n_tex,) level-0 width in texels

    def index(self, name: str) -> int:
        return self.names.index(name)

    def ids_with_prefix(self, prefix: str) -> list[int]:
        return [i for i, n in enumerate(self.names) if n.startswith(prefix)]


def build_bank(images: dict[str, np.ndarray]) -> TextureBank:
    """Pack square power-of-two textures with their mip maps."""
    names = list(images)
    for n, a in images.items():
        if a.shape[0] != a.shape[1] or a.shape[0] & (a.shape[0] - 1):
            raise TextureError(f"texture {n} must be square with a power-of-two side, got {a.shape}")
    info = np.zeros((len(names), MAX_LEVELS, 3), np.int64)
    n_levels = np.zeros(len(names), np.int64)
    chunks, off = [], 0
    for k, name in enumerate(names):
        levels = mip_pyramid(images[name])
        n_levels[k] = len(levels)
        for l, a in enumerate(levels):
            info[k, l] = (off, a.shape[1], a.shape[0])
            chunks.append(np.ascontiguousarray(a).ravel())
            off += a.size
    # 8-bit storage: a quarter of the memory traffic of float32 (the photographs are 8-bit anyway)
    data = np.clip(np.rint(np.concatenate(chunks) * 255.0), 0, 255).astype(np.uint8)
    return TextureBank(data, info, n_levels, names, info[:, 0, 1].astype(np.float64))


@lru_cache(maxsize=4)
def default_bank(noise_seed: int = 0) -> TextureBank:
    """Photographs (``photo:<file>``) and six noise textures (``noise:<k>``)."""
    images: dict[str, np.ndarray] = {}
    for name in dict.fromkeys(FACADE_PHOTOS + SIGN_PHOTOS + GROUND_PHOTOS):
        images[f"photo:{name}"] = load_photo(name)
    for k in range(6):
        images[f"noise:{k}"] = value_noise(TEX_SIZE, seed=1000 * noise_seed + k, octaves=7, base_cells=2 + 2 * (k % 3))
    return build_bank(images)
