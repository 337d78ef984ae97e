"""Streetview-like rolling-shutter renderer.

Modules, one job each:

* :mod:`.textures`   photographs + procedural noise -> mip-mapped texture bank
* :mod:`.city`       procedural city (streets, facades, poles, signs, trees, ground)
* :mod:`.scene`      scene arrays and the uniform-grid acceleration structure
* :mod:`.kernels`    numba ray casting and shading (one ray per sample, own time)
* :mod:`.raster`     a frame: pixel rays through the exact lens model, edge AA, motion blur
* :mod:`.drive`      the car: route with 90-degree turns, speed profile, smooth pose
* :mod:`.rig`        camera intrinsics and ``cam_from_ins``
* :mod:`.sensor`     optics blur, shot/read noise, 8-bit quantisation
* :mod:`.effects`    the effects catalogue (``--effect NAME=MAGNITUDE``)
* :mod:`.generate`   presets -> dataset folder + truth file, workers, resume
* :mod:`.targets`    checkerboard target for geometric tests
* :mod:`.sift_check` pycolmap SIFT and matching used to measure the renders

Texture source: the sample photographs bundled *inside* the scikit-image wheel
(``skimage/data``: brick, gravel, grass, camera, coffee, astronaut, text, ...),
available offline once ``pip install scikit-image`` has run, so no Debian
package (``opencv-doc``) or download is needed. They are mixed per surface with
a second photograph at an incommensurate scale and with seeded multi-octave
noise, so no two facades are alike.

Speed: the ray caster is numba (``cache=True``); ``embreex`` was not tried —
the numba caster meets the budget within ~5% (see ``scripts/bench_render.py``)
and needs no new binary dependency.
"""
