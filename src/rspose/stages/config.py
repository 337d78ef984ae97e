"""Pipeline configuration: typed frozen dataclasses hold every default; YAML and ``--set`` only override.

Contract
--------
:class:`PipelineConfig` has one section per stage (``features``, ``map``, ``match``, ``localize``,
``evaluate``, ``report``) and ``seed``; attribute paths are the YAML key paths
(``cfg.map.matching.ratio`` is ``map: matching: ratio:``). The dataclass defaults below (and the
option classes they compose, :class:`rspose.sfm.sift.SiftOptions`,
:class:`rspose.localize.LocalizerOptions`) are the one place a default lives.

:func:`load_config` reads a YAML file (default ``configs/pipeline.yaml``) and ``section.key=value``
overrides, all checked by :mod:`rspose.config`: an unknown key, a wrong type, a missing file or a bad
override is a one-line :class:`ConfigError` naming the key and the file.
:func:`stage_config` is what a stage's cache key hashes: ``{"seed": seed, section: to_dict(section)}``.
Executor settings (workers, scheduler) never enter a cache key: they do not change results.

CLI: ``python -m rspose.stages.config show [--config FILE] [--set KEY=VALUE ...]`` prints the full
effective configuration.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ..config import ConfigError, dump_yaml, load, to_dict
from ..localize import LocalizerOptions
from ..sfm.sift import SiftOptions

__all__ = ["ConfigError", "PipelineConfig", "load_config", "stage_config", "to_dict", "SECTIONS", "DEFAULT_CONFIG"]

SECTIONS = ("features", "map", "match", "localize", "evaluate", "report")
DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "configs" / "pipeline.yaml"

Method = Literal["rs", "rs_refined", "gs_refined", "rs_reselect", "gs_reselect"]


@dataclass(frozen=True)
class PairsConfig:
    """Image pairs of the map frames, chosen from their GPS/INS poses."""

    max_pairs_per_frame: int = 4
    max_distance_m: float = 30.0
    max_view_angle_deg: float = 60.0


@dataclass(frozen=True)
class MatchingConfig:
    """SIFT matching of a map pair: Lowe's ratio test, mutual nearest neighbours."""

    ratio: float = 0.8
    mutual: bool = True


@dataclass(frozen=True)
class VerificationConfig:
    """Geometric verification of a map pair's matches; a threshold of 0 turns that check off."""

    fundamental_px: float = 4.0   # USAC fundamental matrix on undistorted points (loose: RS bends epipolar lines)
    known_pose_px: float = 2.0    # Sampson distance with the GPS/INS poses of each match's two scanlines
    min_inliers: int = 15         # a pair with fewer verified matches contributes nothing


@dataclass(frozen=True)
class TriangulationConfig:
    """Triangulation of the map tracks (paper: reprojection error > 1 px discarded)."""

    pose: Literal["scanline", "image"] = "scanline"  # GPS/INS pose of each observation's scanline, or one per image
    image_pose_s: float = 0.0     # pose: image -- seconds after the first row
    max_reproj_px: float = 1.0
    min_angle_deg: float = 1.0
    min_track_length: int = 2


@dataclass(frozen=True)
class PhantomConfig:
    """Phantom map points (rspose.sfm.visibility): a texture repeating along the street matches between
    frames that share no view of it and triangulates behind the facade, where the frames between them
    see the facade instead. A point is a phantom when the map frames between its first and last
    observer that missed it (in front, inside the image, no keypoint with its descriptor where it
    projects) number at least its observers minus one: a two-view point with one such frame, a
    three-view point with two. ``enabled`` drops them. A miss within ``margin_frac`` x the smaller
    image side of the border is not counted (a feature that close to the border is often not detected)."""

    enabled: bool = True
    margin_frac: float = 0.02
    # A view with a keypoint this close to the projection (raw px) and a descriptor this close to the
    # point's (unit SIFT vectors) saw the point and only its match failed: not counted. 0.5 is above the
    # 99th percentile of the distance between a map track's two first observations (0.36-0.40 on the
    # side90_cols and default renders).
    radius_px: float = 4.0
    max_desc_dist: float = 0.5


@dataclass(frozen=True)
class RetrievalConfig:
    """VLAD vocabulary of the map frames (appearance retrieval in the match stage)."""

    n_words: int = 64
    max_samples: int = 100_000


@dataclass(frozen=True)
class MapConfig:
    pairs: PairsConfig = field(default_factory=PairsConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    verification: VerificationConfig = field(default_factory=VerificationConfig)
    triangulation: TriangulationConfig = field(default_factory=TriangulationConfig)
    phantoms: PhantomConfig = field(default_factory=PhantomConfig)
    retrieval: RetrievalConfig = field(default_factory=RetrievalConfig)


@dataclass(frozen=True)
class MatchConfig:
    """2D-3D matching of the query frames against the map (no ground truth, no temporal neighbours)."""

    ratio: float = 0.7
    mutual: bool = False
    retrieval_top_k: int = 10                  # map frames searched per query, chosen by appearance ...
    retrieval_min_descriptors: int = 50_000    # ... when the map has more observations than this


PIPELINE_LOCALIZER = {"threshold_px": 2.0, "max_speed_mps": 250.0 / 3.6, "max_angular_rate_rad_s": 2.0,
                      "max_crb_dtheta_rad": 5e-3, "max_crb_dt_m": 0.1, "max_crb_speed_kmh": 5.0}
"""The pipeline's settings of :class:`~rspose.localize.LocalizerOptions` (reasons in :class:`LocalizeConfig`)."""


@dataclass(frozen=True)
class LocalizeConfig:
    """Localisation of the query frames. ``min_matches`` (paper: 20) is the one used: it replaces
    ``localizer.min_matches`` (see :meth:`options`). The pipeline's RANSAC threshold is 2 px (raw
    pixels); the library default of :class:`~rspose.localize.LocalizerOptions` is 3 px."""

    # The paper's three, then ours (rspose.reselect: refinement with the inliers re-selected under the full
    # model until the set is stable); the diagnosis's twin runs the paper's three only (diagnosis.rundata).
    methods: tuple[Method, ...] = ("rs", "rs_refined", "gs_refined", "rs_reselect", "gs_reselect")
    min_matches: int = LocalizerOptions.min_matches
    # A road vehicle: at most 250 km/h (above any car's top speed on public roads) and 2 rad/s of
    # angular rate (a sharp turn is < 1 rad/s; the margin is vibration and shake of the mount).
    # A frame is ill_conditioned when its per-frame bound exceeds 5 mrad, 0.1 m or 5 km/h: 10-20x
    # the errors of a well-determined frame (kitti-seq1 ~0.3 mrad, ~5 mm), i.e. the observations
    # do not determine the pose to the accuracy the method is used for. The RANSAC's speed model
    # check (ransac_max_speed_mps) stays off: at 250 km/h it changes the sampling path of 4 of the
    # default dataset's 20 queries (docs/pipeline.md), and the paper's methods are kept as they were.
    localizer: LocalizerOptions = field(default_factory=lambda: LocalizerOptions(**PIPELINE_LOCALIZER))
    # The vehicle-motion constraint (rspose.vehicle) when the dataset declares `platform: car`:
    # every method then estimates v = lam d + w x o (d the car's forward axis in the camera frame from
    # the declared cam_from_ins, o the INS origin), with the RANSAC's speed check at max_speed_mps.
    # false: the paper's free v, to compare. A dataset without a platform never gets it.
    vehicle_motion: bool = True
    # Side slip of the constraint (m/s per axis across the forward axis; 0 = hard constraint): the
    # rendered cars' INS origin leaves its forward axis by 0.05 m/s median, 0.18 m/s at most (body
    # pitch and bounce on the suspension, presets a and side90_rows); a real car also slips in turns.
    vehicle_slip_sigma_mps: float = 0.1
    # The attitude check (rspose.attitude) when the dataset declares `platform: car` with an up axis:
    # the RANSACs discard, and the status marks implausible, a pose that tilts the car more than this
    # from the map frames' mean vertical. 0.5 rad = 29 deg: the steepest public streets are about
    # 35 % (19 deg), body roll and pitch add a few degrees and the mean vertical of a hilly route is
    # off some more; the estimates it exists for are upside down (near pi) or tipped (0.9 rad and
    # more on the sideways renders). It is not part of the vehicle-motion constraint
    # (vehicle_motion: false keeps it); inf switches it off.
    vehicle_max_tilt_rad: float = 0.5

    def __post_init__(self) -> None:
        if not self.vehicle_max_tilt_rad > 0:
            raise ConfigError(f"localize.vehicle_max_tilt_rad: must be > 0 rad (inf switches the check off), "
                              f"got {self.vehicle_max_tilt_rad}")

    def options(self) -> LocalizerOptions:
        """The options passed to :func:`rspose.localize.localize_frame`."""
        return dataclasses.replace(self.localizer, min_matches=self.min_matches)


@dataclass(frozen=True)
class EvaluateConfig:
    n_scanlines: int = 0             # scanlines averaged in Eq. 10/11; 0 = every scanline
    motion_check_samples: int = 33   # scanlines sampled for the Figure-2 motion-model check


@dataclass(frozen=True)
class ReportConfig:
    hist_bins: int = 20
    rot_hist_max_rad: float = 0.002  # the last histogram bin is open to infinity (paper Figure 6)
    trans_hist_max_m: float = 0.05
    speed_hist_max_kmh: float = 5.0
    example_method: Method = "rs_refined"


@dataclass(frozen=True)
class PipelineConfig:
    seed: int = 0
    features: SiftOptions = field(default_factory=SiftOptions)
    map: MapConfig = field(default_factory=MapConfig)
    match: MatchConfig = field(default_factory=MatchConfig)
    localize: LocalizeConfig = field(default_factory=LocalizeConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    report: ReportConfig = field(default_factory=ReportConfig)


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] | None = ()) -> PipelineConfig:
    """The configuration of ``path`` (None: ``configs/pipeline.yaml``) with ``overrides`` applied."""
    return load(PipelineConfig, Path(path) if path else DEFAULT_CONFIG, tuple(overrides or ()))


def stage_config(cfg: PipelineConfig, section: str) -> dict:
    """What the cache key of stage ``section`` depends on: its section and the seed, as plain data."""
    return {"seed": cfg.seed, section: to_dict(getattr(cfg, section))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rspose.stages.config",
                                description="Print the full effective pipeline configuration (every default).")
    p.add_argument("command", choices=["show"])
    p.add_argument("--config", default=None, help="pipeline YAML (default: configs/pipeline.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    a = p.parse_args(argv)
    try:
        print(dump_yaml(load_config(a.config, a.overrides)), end="")
    except ConfigError as e:
        raise SystemExit(f"error: {e}") from None
    return 0


if __name__ == "__main__":
    main()
