"""The paper's own Streetview rows of Table I, from ``configs/paper_table_I.csv`` (their one copy).

:func:`read_paper_table` returns one row per dataset ``(a)`` .. ``(e)`` with :data:`PAPER_COLS`:
``n_cameras``, ``n_points3D`` (the map), ``length_m`` (m), ``median_dtheta_rad`` (rad, Eq. 10),
``median_dt_m`` (m, Eq. 11) and ``median_speed_err_kmh`` (km/h, NaN where the paper gives none), all
of the paper's method, RS + refinement. ``#`` lines of the file are comments (the citation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

PAPER_TABLE_CSV = Path(__file__).resolve().parents[3] / "configs" / "paper_table_I.csv"
PAPER_COLS = ["dataset", "n_cameras", "n_points3D", "length_m", "median_dtheta_rad", "median_dt_m",
              "median_speed_err_kmh"]
PAPER_METHOD = "rs_refined"
"""The paper's rows are of its own method, RS + refinement (our ``rs_refined``)."""


def read_paper_table(path: str | Path = PAPER_TABLE_CSV) -> pd.DataFrame:
    """The paper's Table I rows; ValueError naming the file if its columns are not :data:`PAPER_COLS`
    or a value other than the speed is missing."""
    path = Path(path)
    df = pd.read_csv(path, comment="#", dtype={"dataset": str})
    if list(df.columns) != PAPER_COLS:
        raise ValueError(f"{path}: columns {list(df.columns)}, expected {PAPER_COLS}")
    if df[PAPER_COLS[:-1]].isna().any().any():
        raise ValueError(f"{path}: a value is missing (only median_speed_err_kmh may be empty)")
    df["median_speed_err_kmh"] = df["median_speed_err_kmh"].astype(float)
    if not np.isfinite(df[PAPER_COLS[1:]].to_numpy(float)[:, :-1]).all():
        raise ValueError(f"{path}: a value is not a finite number")
    return df
