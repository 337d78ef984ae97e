"""TUM trajectory files (readable by the ``evo`` tools).

Contract
--------
One line per pose: ``timestamp tx ty tz qx qy qz qw`` — note the TUM format
is **scalar-last** (rspose elsewhere uses scalar-first ``(qw, qx, qy, qz)``).
The pose written is ``world_from_cam`` (camera centre and orientation in the
world frame), as evo expects. Lines with a non-finite pose are skipped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry import rotmat_to_quat


def write_tum(path: Path, stamps: np.ndarray, R_cam_from_world: np.ndarray, t_cam_from_world: np.ndarray) -> int:
    """Write poses given as ``cam_from_world``; returns the number of lines written."""
    stamps = np.asarray(stamps, float).reshape(-1)
    R = np.asarray(R_cam_from_world, float).reshape(-1, 3, 3)
    t = np.asarray(t_cam_from_world, float).reshape(-1, 3)
    lines = ["# timestamp tx ty tz qx qy qz qw  (world_from_cam; TUM quaternion order is scalar-last)"]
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
