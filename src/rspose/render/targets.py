"""Calibration targets for testing the renderer: a checkerboard with known corners.

The board is the face ``z = z_board`` of a thin box facing a camera that looks
along +z; the inner corners (``point3D_in_world``) are returned so that tests
can compare detected corners with ``RollingShutterCamera.project``.
"""

from __future__ import annotations

import numpy as np

from . import layout as L
from .scene import Scene, material, no_ground
from .textures import default_bank


def checkerboard_scene(nu: int = 9, nv: int = 12, square_m: float = 0.25, z_board: float = 6.0,
                       margin_m: float = 0.4, centre=(0.0, 0.0)) -> tuple[Scene, np.ndarray]:
    """Scene with one checkerboard of ``nu x nv`` squares; returns (scene, inner corners (n,3))."""
    w = nu * square_m + 2 * margin_m
    h = nv * square_m + 2 * margin_m
    x0, y0 = centre[0] - w / 2, centre[1] - h / 2
    prims = np.array([[x0, x0 + w, y0, y0 + h, z_board, z_board + 0.05]])
    mats = np.array([material(L.K_CHECKER, check_size=square_m, check_u0=margin_m, check_v0=margin_m,
                              check_nu=nu, check_nv=nv)])
    scene = Scene(prims, np.array([L.BOX]), np.array([0]), mats, no_ground(), np.zeros(0), np.zeros(0),
                  default_bank(), sun=np.array([0.0, 0.0, -1.0]))
    i, j = np.meshgrid(np.arange(1, nu), np.arange(1, nv))
    X = np.c_[x0 + margin_m + i.ravel() * square_m, y0 + margin_m + j.ravel() * square_m, np.full(i.size, z_board)]
    return scene, X
