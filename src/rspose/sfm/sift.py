"""SIFT keypoints and descriptors with pycolmap (CPU, one thread per call).

Contract
--------
:func:`extract_sift` takes a grey uint8 image (H, W) and the ``features``
config section (:class:`SiftOptions`, or a dict of its fields) and returns ``(keypoints (n,4) float32 [x, y, scale,
orientation], descriptors (n,128) uint8)``. Keypoint coordinates are raw
(distorted) pixels in COLMAP's convention: the top-left image corner is
(0, 0), the centre of the first pixel (0.5, 0.5) — the convention of
:meth:`rspose.camera.RollingShutterCamera.time_of_pixel`. Descriptors are
COLMAP's L1-root normalised SIFT quantised to uint8. ``first_octave: auto``
upsamples images of up to 0.6 megapixels (octave -1: KITTI, ``tiny``) and not
larger ones (octave 0, four times cheaper: ``default``, full-resolution Streetview).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pycolmap

from .. import config as _config

_EXTRACTORS: dict[str, object] = {}

AUTO_UPSAMPLE_MAX_PIXELS = 600_000  # first_octave "auto": upsample (-1) images up to this size, else 0


@dataclass(frozen=True)
class SiftOptions:
    """The ``features`` section: pycolmap SIFT options (a field left None keeps pycolmap's default)."""

    max_num_features: int = 8192
    first_octave: int | Literal["auto"] = "auto"   # -1 up to AUTO_UPSAMPLE_MAX_PIXELS, 0 above
    peak_threshold: float = 0.006666666666666667
    max_image_size: int = 4096                    # never downscale: keypoints stay in full-resolution pixels
    num_octaves: int | None = None
    octave_resolution: int | None = None
    edge_threshold: float | None = None
    max_num_orientations: int | None = None
    upright: bool | None = None


# Options forwarded to pycolmap.SiftExtractionOptions.
SIFT_KEYS = ("max_num_features", "first_octave", "num_octaves", "octave_resolution",
             "peak_threshold", "edge_threshold", "max_num_orientations", "upright")


def sift_options(cfg: SiftOptions | dict | None) -> SiftOptions:
    """``cfg`` as :class:`SiftOptions` (a dict is checked: unknown keys and wrong types raise ConfigError)."""
    if isinstance(cfg, SiftOptions):
        return cfg
    return _config.build(SiftOptions, dict(cfg or {}), "features options")


def _resolve(opts: SiftOptions, shape: tuple[int, int]) -> dict:
    """The pycolmap settings for an image of ``shape`` (``first_octave: auto`` resolved, None dropped)."""
    cfg = {k: v for k, v in dataclasses.asdict(opts).items() if v is not None}
    if cfg["first_octave"] == "auto":
        cfg["first_octave"] = -1 if shape[0] * shape[1] <= AUTO_UPSAMPLE_MAX_PIXELS else 0
    return cfg


def _extractor(cfg: dict):
    tag = json.dumps(cfg, sort_keys=True)
    ex = _EXTRACTORS.get(tag)
    if ex is None:
        pycolmap.logging.minloglevel = max(int(pycolmap.logging.minloglevel), 1)  # no INFO line per extractor
        opts = pycolmap.FeatureExtractionOptions()
        opts.num_threads = 1
        opts.max_image_size = int(cfg["max_image_size"])
        for k in SIFT_KEYS:
            if k in cfg:
                setattr(opts.sift, k, type(getattr(opts.sift, k))(cfg[k]))
        ex = pycolmap.FeatureExtractor.create(opts, device=pycolmap.Device.cpu)
        _EXTRACTORS[tag] = ex
    return ex


def extract_sift(image: np.ndarray, cfg: SiftOptions | dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    opts = sift_options(cfg)
    img = np.ascontiguousarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"extract_sift needs a grey uint8 image (H, W), got {img.dtype} {img.shape}")
    longest = max(img.shape)
    if longest > opts.max_image_size:
        raise ValueError(f"image side {longest} px exceeds features.max_image_size; raise it (keypoints must stay at full resolution)")
    kp, desc = _extractor(_resolve(opts, img.shape)).extract_from_uint8_array(img)
    K = np.asarray(pycolmap.keypoints_to_matrix(kp), dtype=np.float32).reshape(-1, 4)
    D = np.asarray(desc.data, dtype=np.uint8).reshape(-1, 128)
    if len(K) != len(D):
        raise RuntimeError(f"pycolmap returned {len(K)} keypoints but {len(D)} descriptors")
    return K, D
