"""Export of the map as a COLMAP model (``cameras.bin``, ``images.bin``, ``points3D.bin``, ...).

Contract
--------
:func:`write_colmap_model` writes a model that ``pycolmap.Reconstruction(path)``
reads: one camera (the dataset's intrinsics; COLMAP has no rolling-shutter
model, so each image's pose is its GPS/INS ``cam_from_world`` at the *middle*
scanline), one image per map frame with all its keypoints as 2D points, and
one 3D point per map point whose track links the observing keypoints.
pycolmap's ``Rotation3d`` takes quaternions scalar-last ``[x, y, z, w]``; we
only pass it rotation matrices. Rigs and frames are COLMAP's trivial ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pycolmap


def write_colmap_model(
    out_dir: Path,
    camera: pycolmap.Camera,
    images: list[dict],
    xyz: np.ndarray,
    obs_point: np.ndarray,
    obs_image: np.ndarray,
    obs_kp: np.ndarray,
    errors: np.ndarray | None = None,
) -> pycolmap.Reconstruction:
    """``images``: dicts with ``image_id`` (int >= 1), ``name``, ``keypoints`` (n,2 raw px), ``R``, ``t``.

    ``obs_image`` holds ``image_id`` values; ``obs_point`` indexes ``xyz``.
    """
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(model=camera.model, width=camera.width, height=camera.height,
                          params=np.asarray(camera.params), camera_id=1)
    rec.add_camera_with_trivial_rig(cam)
    for im in images:
        image = pycolmap.Image(name=str(im["name"]), keypoints=np.asarray(im["keypoints"], dtype=np.float64).reshape(-1, 2),
                               camera_id=1, image_id=int(im["image_id"]))
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(np.asarray(im["R"], float)), np.asarray(im["t"], float))
        rec.add_image_with_trivial_frame(image, pose)
    order = np.argsort(obs_point, kind="stable")
    p_sorted = obs_point[order]
    bounds = np.searchsorted(p_sorted, np.arange(len(xyz) + 1))
    for p in range(len(xyz)):
        sel = order[bounds[p]:bounds[p + 1]]
        track = pycolmap.Track()
        for i in sel:
            track.add_element(int(obs_image[i]), int(obs_kp[i]))
        pid = rec.add_point3D(np.asarray(xyz[p], float), track)
        if errors is not None:
            rec.point3D(pid).error = float(errors[p])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rec.write(str(out_dir))
    return rec
