"""Measurements of the detector's response to an effect, each regenerating constants the diagnosis ships.

One module a measurement; each returns tables (``pandas.DataFrame``) and fitted parameters, and its
thin CLI in ``scripts/`` prints and writes them (docs/diagnosis_constants.md lists which constant
each regenerates):

- :mod:`.detector_noise`: keypoint noise added by sensor noise, ``f(g) = k (g / 10)^p``
  (``scripts/measure_detector_noise.py``);
- :mod:`.shake_warp`: keypoint noise of a rolling-shutter shake's shear, ``k_w shear / (shear + s_w)``
  (``scripts/measure_shake_warp_noise.py``);
- :mod:`.blur_response`: keypoint noise of motion blur, ``k_b max(L - L_0, 0)`` along the image motion,
  ``r_b`` times that across it (``scripts/measure_blur_response.py``);
- :mod:`.ins_noise_response`: the GPS/INS-noise fit's response to sigma on saved validation trials, and
  the control trials' scatter (``scripts/ins_noise_response.py``).
"""
