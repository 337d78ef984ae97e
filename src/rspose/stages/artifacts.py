"""Every stage output of the pipeline: folder layout, file names, column lists, readers and writers.

Contract
--------
Stages (in order) and their inputs: :data:`STAGES`, :data:`INPUTS`; :data:`SCHEMA` is the version
of each stage's output format (it enters the cache key). :func:`stage_dirs` is the layout:
``<build>/<dataset name>/<stage>/`` and, for the report, ``<reports>/<dataset name>/``.

Files (relative to the stage folder; arrays are numpy, tables CSV):

* features: ``frames/<frame_id>.npz`` (``keypoints`` (n,4) float32 ``[x, y, scale, orientation]``
  raw px, ``descriptors`` (n,128) uint8); ``features.csv`` :data:`FEATURES_COLS`.
* map: ``map.npz`` :data:`MAP_KEYS` (``frame_ids``, ``xyz`` point3D_in_world (P,3), ``error_px``
  (P,), per observation ``obs_point``, ``obs_frame``, ``obs_kp``, ``obs_desc`` uint8);
  ``retrieval.npz`` (``words``, ``map_vectors``, ``frame_ids``); ``pairs.csv`` :data:`PAIRS_COLS`;
  ``colmap/`` (a COLMAP model).
* match: ``frames/<frame_id>.npz`` :data:`MATCH_KEYS` (``retrieved`` map frame ids searched, empty
  = whole map; ``kp`` keypoint indices; ``point`` map point indices; ``xy`` raw px (n,2);
  ``x_norm`` (n,2); ``s`` (n,) s; ``X`` point3D_in_world (n,3)); ``matches.csv`` :data:`MATCHES_COLS`.
* localize: ``results.csv`` :data:`RESULT_COLS` (pose ``cam_from_world`` of the first scanline as
  ``R00..R22, t0..t2``, ``v``, ``w`` in that scanline's camera frame, and the per-frame bound
  :data:`CRB_COLS` with its noise estimate ``crb_sigma_px``; NaN without an estimate, i.e. for a
  status not in :data:`ESTIMATED`);
  ``inliers/<frame_id>.npz`` (one bool array per method).
* evaluate: ``errors.csv`` :data:`ERROR_COLS` (with :data:`VELOCITY_COLS`: ``v`` m/s and ``w``
  rad/s in the first scanline's camera frame, NaN where the method does not estimate them);
  ``motion.csv`` :data:`MOTION_COLS`.
* report: ``frames.csv`` :data:`FRAMES_COLS`; ``table_I.csv`` :data:`TABLE_COLS`;
  ``trajectory_<method>.txt`` (TUM: ``timestamp tx ty tz qx qy qz qw``, ``world_from_cam``,
  scalar-last quaternion as TUM/evo expect; rspose elsewhere is scalar-first) and
  ``trajectory_gt.txt`` (the GPS/INS pose of every query's first scanline, same timestamps);
  ``report.pdf`` and one PNG per figure :data:`REPORT_PNGS`.
* every stage: ``summary.json`` (a JSON object, top-level ``"schema"``) and ``manifest.json``
  (:mod:`.cache`).

Schema versions: :data:`FILE_SCHEMA` holds the version of every file of every stage (a glob
pattern relative to the stage folder), :data:`GENERAL_SCHEMA` those of the files every stage or
build folder has; :func:`schema_id` names them ``rspose.<stage>.<name>/<n>`` (``rspose.<name>/<n>``
for the general ones). A JSON file carries its id as the top-level ``"schema"``, a TUM trajectory
in its comment header; every file of a stage folder has its id in the folder's ``manifest.json``
(``files.<path>.schema``), so CSV files keep a plain header that every reader takes as it is.
Changing a file's version changes its stage's :data:`SCHEMA` too (the cache key).
"""

from __future__ import annotations

from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np
import pandas as pd

from .. import localize as _localize
from ..geometry import rotmat_to_quat
from ..model import RSPose

STAGES = ("features", "map", "match", "localize", "evaluate", "report")
INPUTS: dict[str, tuple[str, ...]] = {
    "features": (),
    "map": ("features",),
    "match": ("features", "map"),
    "localize": ("match",),
    "evaluate": ("localize",),
    "report": ("map", "match", "localize", "evaluate"),
}
SCHEMA = {"features": 2, "map": 3, "match": 2, "localize": 6, "evaluate": 4, "report": 7}
"""Version of each stage's output as a whole (enters the cache key); see :data:`FILE_SCHEMA`."""
SUMMARY_JSON = "summary.json"


def stage_dirs(dataset_name: str, build_root: str | Path = "build", reports_root: str | Path = "reports") -> dict[str, Path]:
    """``{stage: folder}`` of one dataset."""
    b = Path(build_root) / dataset_name
    d = {s: b / s for s in STAGES}
    d["report"] = Path(reports_root) / dataset_name
    return d


def _frame_npz(stage_dir: Path, frame_id: int) -> Path:
    return Path(stage_dir) / "frames" / f"{int(frame_id)}.npz"


def _npz_dict(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _ok_ids(table: pd.DataFrame) -> set[int]:
    return set(table.frame_id[table.status == "ok"].astype(int))


# ------------------------------------------------------------------ features
FEATURES_CSV = "features.csv"
FEATURES_COLS = ["frame_id", "status", "n_keypoints"]


def write_features(stage_dir: Path, frame_id: int, keypoints: np.ndarray, descriptors: np.ndarray) -> None:
    p = _frame_npz(stage_dir, frame_id)
    p.parent.mkdir(exist_ok=True)
    np.savez(p, keypoints=keypoints, descriptors=descriptors)


def load_features(stage_dir: Path, frame_id: int) -> tuple[np.ndarray, np.ndarray]:
    """(keypoints (n,4) float32, descriptors (n,128) uint8) of one frame; FileNotFoundError if it failed."""
    with np.load(_frame_npz(stage_dir, frame_id)) as z:
        return z["keypoints"], z["descriptors"]


def load_keypoints(stage_dir: Path, frame_id: int) -> np.ndarray:
    """keypoints (n,4) float32 ``[x, y, scale, orientation]`` of one frame."""
    with np.load(_frame_npz(stage_dir, frame_id)) as z:
        return z["keypoints"]


def has_features(stage_dir: Path, frame_id: int) -> bool:
    return _frame_npz(stage_dir, frame_id).exists()


def write_features_table(stage_dir: Path, rows: list[tuple]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=FEATURES_COLS)
    df.to_csv(Path(stage_dir) / FEATURES_CSV, index=False)
    return df


def feature_frame_ids(stage_dir: Path) -> set[int]:
    """Ids of the frames whose extraction succeeded."""
    return _ok_ids(pd.read_csv(Path(stage_dir) / FEATURES_CSV))


# ------------------------------------------------------------------ map
MAP_NPZ = "map.npz"
MAP_KEYS = ("frame_ids", "xyz", "error_px", "obs_point", "obs_frame", "obs_kp", "obs_desc")
RETRIEVAL_NPZ = "retrieval.npz"
RETRIEVAL_KEYS = ("words", "map_vectors", "frame_ids")
PAIRS_CSV = "pairs.csv"
PAIRS_COLS = ["frame_a", "frame_b", "status", "n_matches", "n_fundamental", "n_verified", "n_kept"]
COLMAP_DIR = "colmap"


def write_map(stage_dir: Path, **arrays: np.ndarray) -> None:
    if set(arrays) != set(MAP_KEYS):
        raise ValueError(f"map.npz needs exactly {MAP_KEYS}, got {sorted(arrays)}")
    np.savez(Path(stage_dir) / MAP_NPZ, **arrays)


def load_map(stage_dir: Path) -> dict[str, np.ndarray]:
    return _npz_dict(Path(stage_dir) / MAP_NPZ)


def write_retrieval(stage_dir: Path, words: np.ndarray, map_vectors: np.ndarray, frame_ids: np.ndarray) -> None:
    np.savez(Path(stage_dir) / RETRIEVAL_NPZ, words=words, map_vectors=map_vectors, frame_ids=frame_ids)


def load_retrieval(stage_dir: Path) -> dict[str, np.ndarray]:
    return _npz_dict(Path(stage_dir) / RETRIEVAL_NPZ)


def write_pairs(stage_dir: Path, rows: list[tuple]) -> None:
    pd.DataFrame(rows, columns=PAIRS_COLS).to_csv(Path(stage_dir) / PAIRS_CSV, index=False)


# ------------------------------------------------------------------ match
MATCHES_CSV = "matches.csv"
MATCHES_COLS = ["frame_id", "status", "n_matches"]
MATCH_KEYS = ("retrieved", "kp", "point", "xy", "x_norm", "s", "X")


def write_matches(stage_dir: Path, frame_id: int, **arrays: np.ndarray) -> None:
    if set(arrays) != set(MATCH_KEYS):
        raise ValueError(f"match npz needs exactly {MATCH_KEYS}, got {sorted(arrays)}")
    p = _frame_npz(stage_dir, frame_id)
    p.parent.mkdir(exist_ok=True)
    np.savez(p, **arrays)


def load_matches(stage_dir: Path, frame_id: int) -> dict[str, np.ndarray]:
    return _npz_dict(_frame_npz(stage_dir, frame_id))


def has_matches(stage_dir: Path, frame_id: int) -> bool:
    return _frame_npz(stage_dir, frame_id).exists()


def write_matches_table(stage_dir: Path, rows: list[tuple]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=MATCHES_COLS)
    df.to_csv(Path(stage_dir) / MATCHES_CSV, index=False)
    return df


def read_matches_table(stage_dir: Path) -> pd.DataFrame:
    return pd.read_csv(Path(stage_dir) / MATCHES_CSV)


# ------------------------------------------------------------------ localize
RESULTS_CSV = "results.csv"
INLIERS_DIR = "inliers"
POSE_COLS = [f"R{i}{j}" for i in range(3) for j in range(3)] + [f"{k}{i}" for k in "tvw" for i in range(3)]
CRB_COLS = ["crb_dtheta_rad", "crb_dt_m", "crb_speed_kmh"]
"""Per-frame Cramer-Rao bound at the estimate (:func:`rspose.bound.frame_bound`): Eq. 10/11 and speed
medians; NaN where not localised (speed also with a global-shutter model), inf when singular."""
RESULT_COLS = (["frame_id", "method", "status", "n_matches", "n_inliers", "runtime_s", "gs_model", "vehicle_motion"]
               + POSE_COLS + CRB_COLS + ["crb_sigma_px", "reselect_rounds", "tilt_rad"])
"""``vehicle_motion``: the estimate used the vehicle-motion constraint (:mod:`rspose.vehicle`);
``reselect_rounds``: refinements run by a re-selecting method (:mod:`rspose.reselect`), NaN for the others;
``tilt_rad``: the car's tilt from the vertical at the estimate (:mod:`rspose.attitude`), NaN without
an attitude check or an estimate."""
ESTIMATED = _localize.ESTIMATED
"""Statuses whose row holds an estimate (:mod:`rspose.localize`); every other status has none."""


def pose_to_row(pose: RSPose) -> dict[str, float]:
    """The :data:`POSE_COLS` values of a pose."""
    return dict(zip(POSE_COLS, np.concatenate([pose.R.ravel(), pose.t, pose.v, pose.w])))


def pose_from_row(row) -> RSPose | None:
    """The :class:`rspose.model.RSPose` of one ``results.csv`` row (status in :data:`ESTIMATED`), or None."""
    vals = np.array([row[c] for c in POSE_COLS], float)
    if row["status"] not in ESTIMATED or not np.isfinite(vals).all():
        return None
    return RSPose(vals[:9].reshape(3, 3), vals[9:12], vals[12:15], vals[15:18])


def write_results(stage_dir: Path, rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    for c in POSE_COLS + CRB_COLS + ["crb_sigma_px", "reselect_rounds", "tilt_rad"]:
        if c not in df:
            df[c] = np.nan
    df["vehicle_motion"] = df["vehicle_motion"].fillna(False).astype(bool) if "vehicle_motion" in df else False
    df = df[RESULT_COLS]
    df.to_csv(Path(stage_dir) / RESULTS_CSV, index=False, float_format="%.17g")
    return df


def read_results(stage_dir: Path) -> pd.DataFrame:
    return pd.read_csv(Path(stage_dir) / RESULTS_CSV)


def write_inliers(stage_dir: Path, frame_id: int, masks: dict[str, np.ndarray]) -> None:
    p = Path(stage_dir) / INLIERS_DIR / f"{int(frame_id)}.npz"
    p.parent.mkdir(exist_ok=True)
    np.savez(p, **masks)


def load_inliers(stage_dir: Path, frame_id: int) -> dict[str, np.ndarray]:
    """``{method: bool mask}`` of one frame ({} when the frame was not localised)."""
    p = Path(stage_dir) / INLIERS_DIR / f"{int(frame_id)}.npz"
    return {k: np.asarray(v, bool) for k, v in _npz_dict(p).items()} if p.exists() else {}


# ------------------------------------------------------------------ evaluate
ERRORS_CSV = "errors.csv"
MOTION_CSV = "motion.csv"
VELOCITY_COLS = ["vx", "vy", "vz", "wx", "wy", "wz"]
"""Estimated ``v`` (m/s) and ``w`` (rad/s) in the first scanline's camera frame (:mod:`rspose.model`);
NaN where the method does not estimate them: both with a global-shutter model, ``w`` for ``rs``
(fixed to 0 by its model), both for a frame without an estimate."""
ERROR_COLS = ["frame_id", "method", "status", "n_matches", "n_inliers", "dtheta_rad", "dt_m", "speed_est_kmh",
              "speed_gt_kmh", "speed_err_kmh", "runtime_s", "gs_model", "vehicle_motion"] + CRB_COLS + VELOCITY_COLS
MOTION_COLS = ["frame_id", "readout_s", "speed_gt_kmh", "angular_speed_gt_rad_s", "rot_err_max_rad", "pos_err_max_m"]


def write_errors(stage_dir: Path, rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)[ERROR_COLS]
    df.to_csv(Path(stage_dir) / ERRORS_CSV, index=False, float_format="%.17g")
    return df


def read_errors(stage_dir: Path) -> pd.DataFrame:
    return pd.read_csv(Path(stage_dir) / ERRORS_CSV)


def write_motion(stage_dir: Path, rows: list[dict]) -> None:
    pd.DataFrame(rows).to_csv(Path(stage_dir) / MOTION_CSV, index=False, float_format="%.17g")


def read_motion(stage_dir: Path) -> pd.DataFrame:
    return pd.read_csv(Path(stage_dir) / MOTION_CSV)


# ------------------------------------------------------------------ report
FRAMES_CSV = "frames.csv"
TABLE_CSV = "table_I.csv"
NOTES_TXT = "notes.txt"
REPORT_PDF = "report.pdf"
FIG6_PNG = "fig6_errors.png"
FIG7_PNG = "fig7_speed.png"
FIG2_PNG = "fig2_motion.png"
TABLE_PNG = "table_I.png"
MAP3D_PNG = "map_3d.png"
REPORT_PNGS = (TABLE_PNG, FIG6_PNG, FIG7_PNG, FIG2_PNG, MAP3D_PNG)
"""One PNG per page of ``report.pdf`` but the example frame (:mod:`.report_figures`), in page order."""
FRAMES_COLS = (["frame_id", "method", "status", "n_matches", "n_inliers", "dtheta_rad", "dt_m", "speed_est_kmh",
                "speed_gt_kmh", "runtime_s"] + CRB_COLS + VELOCITY_COLS + ["speed_err_kmh", "vehicle_motion"])
"""The first 13 columns (``frame_id`` .. ``crb_speed_kmh``) keep the order and meaning of version 1;
later versions only append columns, so a reader by position keeps working."""
TABLE_COLS = ["dataset", "method", "n_cameras", "n_points3D", "length_m", "n_queries", "n_localized",
              "median_dtheta_rad", "median_dt_m", "median_speed_err_kmh", "n_ill_conditioned", "n_implausible",
              "n_failed", "median_ratio_dtheta", "median_ratio_dt", "median_ratio_speed", "vehicle_motion",
              "n_not_converged"]
"""``n_localized`` counts status ``ok`` (the medians are over those), ``n_ill_conditioned`` and
``n_implausible`` the estimates flagged, ``n_failed`` the rest; ``median_ratio_*`` the median over
``ok`` frames of error / per-frame bound; ``vehicle_motion`` whether the method ran with the
vehicle-motion constraint; ``n_not_converged`` the estimates of a re-selecting method whose inlier
set was still changing at its cap (not counted in ``n_failed``)."""


def write_frames(stage_dir: Path, errors: pd.DataFrame) -> None:
    errors[FRAMES_COLS].to_csv(Path(stage_dir) / FRAMES_CSV, index=False, float_format="%.10g")


def write_table(path: Path, table: pd.DataFrame) -> None:
    """Table I rows (:data:`TABLE_COLS`) to the CSV file ``path``."""
    table[TABLE_COLS].to_csv(path, index=False, float_format="%.10g")


def read_table(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)


TABLE_MANIFEST = "table_I.manifest.json"


def write_table_manifest(out_dir: Path, datasets: list[str],
                         files: tuple[str, ...] = (TABLE_CSV, "table_I.pdf")) -> Path:
    """``<out_dir>/table_I.manifest.json``: ``schema``, ``datasets`` (in order) and per file of ``files``
    its ``size`` (bytes), ``sha256`` and ``schema`` (the id of a report-stage file of that name)."""
    import json

    from .cache import file_sha256

    out_dir = Path(out_dir)
    listed = {f: {"size": (out_dir / f).stat().st_size, "sha256": file_sha256(out_dir / f),
                  **({"schema": schema_id("report", f)} if schema_id("report", f) else {})} for f in files}
    doc = {"schema": schema_id(None, TABLE_MANIFEST), "datasets": [str(d) for d in datasets], "files": listed}
    path = out_dir / TABLE_MANIFEST
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)
    return path


GT_TRAJECTORY = "gt"  # trajectory_gt.txt: the GPS/INS poses at the estimates' timestamps


def trajectory_path(stage_dir: Path, method: str) -> Path:
    return Path(stage_dir) / f"trajectory_{method}.txt"


def write_tum(path: Path, stamps: np.ndarray, R_cam_from_world: np.ndarray, t_cam_from_world: np.ndarray) -> int:
    """Write poses given as ``cam_from_world`` as TUM ``world_from_cam`` lines; returns the number written.

    Line: ``timestamp tx ty tz qx qy qz qw`` (scalar-last); lines with a non-finite pose are skipped.
    """
    stamps = np.asarray(stamps, float).reshape(-1)
    R = np.asarray(R_cam_from_world, float).reshape(-1, 3, 3)
    t = np.asarray(t_cam_from_world, float).reshape(-1, 3)
    lines = [f"# {schema_id('report', Path(path).name)}",
             "# timestamp tx ty tz qx qy qz qw  (world_from_cam; TUM quaternion order is scalar-last)"]
    n = 0
    for s, Ri, ti in zip(stamps, R, t):
        if not (np.isfinite(s) and np.isfinite(Ri).all() and np.isfinite(ti).all()):
            continue
        Rw = Ri.T
        c = -Rw @ ti
        qw, qx, qy, qz = rotmat_to_quat(Rw)  # rspose: scalar-first
        lines.append(f"{s:.6f} {c[0]:.9f} {c[1]:.9f} {c[2]:.9f} {qx:.12f} {qy:.12f} {qz:.12f} {qw:.12f}")
        n += 1
    Path(path).write_text("\n".join(lines) + "\n")
    return n


def read_tum(path: Path) -> np.ndarray:
    """(n, 8) array ``timestamp tx ty tz qx qy qz qw`` (scalar-last, as in the file)."""
    rows = [list(map(float, l.split())) for l in Path(path).read_text().splitlines() if l.strip() and not l.startswith("#")]
    return np.asarray(rows, float).reshape(-1, 8)



# ------------------------------------------------------------------ schema versions
FILE_SCHEMA: dict[str, dict[str, int]] = {
    "features": {FEATURES_CSV: 1, "frames/*.npz": 1, SUMMARY_JSON: 1},
    "map": {MAP_NPZ: 1, RETRIEVAL_NPZ: 1, PAIRS_CSV: 1, f"{COLMAP_DIR}/*": 1, SUMMARY_JSON: 2},
    "match": {MATCHES_CSV: 1, "frames/*.npz": 1, SUMMARY_JSON: 1},
    "localize": {RESULTS_CSV: 3, f"{INLIERS_DIR}/*.npz": 1, SUMMARY_JSON: 1},
    "evaluate": {ERRORS_CSV: 2, MOTION_CSV: 1, SUMMARY_JSON: 1},
    "report": {FRAMES_CSV: 2, TABLE_CSV: 2, NOTES_TXT: 1, REPORT_PDF: 2, "trajectory_*.txt": 1, SUMMARY_JSON: 1,
               **{png: 1 for png in REPORT_PNGS}},
}
"""``{stage: {file pattern: version}}``; a version is raised when the file's content changes meaning
(columns added, renamed, reinterpreted)."""
GENERAL_SCHEMA: dict[str, int] = {"manifest.json": 1, "dataset_source.json": 1, "table_I.manifest.json": 1,
                                  "diagnosis.json": 1}
"""Files outside one stage's formats: every stage folder's ``manifest.json`` (:mod:`.cache`),
``<build>/<name>/dataset_source.json`` (:mod:`.entry`), the manifest beside the multi-dataset
``<reports>/table_I.csv`` (:func:`write_table_manifest`) and ``<reports>/<name>/diagnosis.json``
(``pipeline.diagnose``; its content is :mod:`rspose.diagnosis.report`'s)."""


def _schema_name(pattern: str) -> str:
    """The name in a schema id: the first path component without its last extension and ``_*``; a
    PNG keeps its extension (``table_I.png`` is not ``table_I.csv``)."""
    head = pattern.split("/")[0]
    if head.endswith(".png"):
        return head
    return (head.rsplit(".", 1)[0] if "." in head else head).rstrip("_*")


def schema_id(stage: str | None, rel: str) -> str | None:
    """``rspose.<stage>.<name>/<n>`` of the file ``rel`` (relative to the stage folder), or
    ``rspose.<name>/<n>`` of a :data:`GENERAL_SCHEMA` file with ``stage`` None; None if unversioned."""
    if stage is None:
        n = GENERAL_SCHEMA.get(rel)
        return None if n is None else f"rspose.{_schema_name(rel)}/{n}"
    for pattern, n in FILE_SCHEMA[stage].items():
        if fnmatchcase(rel, pattern):
            return f"rspose.{stage}.{_schema_name(pattern)}/{n}"
    return None
