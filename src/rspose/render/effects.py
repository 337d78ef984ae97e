"""The effects catalogue: unmodelled effects the renderer can inject, each off unless asked.

``--effect NAME=MAGNITUDE`` (repeatable). The dataset folder only ever declares
the *nominal* values (those of the preset, as a real calibration would); the
effects change the *true* values, which go to ``--truth-out`` only. Groups:

Motion (true motion of the car, recorded by the INS, so the ground truth has
it; they violate the constant-velocity model of the paper):

* ``angular_velocity`` rad/s: extra rotational shake. During every frame's
  readout the body turns at an extra constant rate MAGNITUDE about a random
  axis (seeded per frame); the extra rotation ``exp([a] M h(t - t_mid))`` with
  ``h(tau) = tau`` over the readout (+-10 ms) and a cosine taper to zero within
  60 ms after it.
* ``acceleration`` m/s^2: speed change during the readout. Extra forward
  displacement ``M h2(t - t_mid)`` with ``h2(tau) = tau^2 / 2`` over the
  readout (same taper), i.e. an extra acceleration M along the body x axis.

Calibration (declared value differs from the true one):

* ``readout_time_error`` relative: true readout = declared * (1 + M).
* ``lens_distortion``: true radial k1 = declared k1 + M (not declared).
* ``focal_error`` relative: declared focal length = true * (1 + M).
* ``lever_arm`` m: declared ``cam_from_ins`` translation = true + M u (u a seeded random unit vector).
* ``boresight`` rad: declared ``cam_from_ins`` rotation = exp(M [a]) * true (a seeded random unit axis).
* ``rs_direction``: the declared readout direction is wrong: the sensor truly
  reads 1 = the opposite way (top_to_bottom <-> bottom_to_top), 2 = along the
  other axis (top_to_bottom -> left_to_right); a direction name sets the true
  direction directly.

Ground-truth and sensor errors:

* ``ins_noise`` m: GPS/INS error, a first-order Gauss-Markov process (correlation
  time 2 s) per axis with stationary sigma M on the position and sigma
  ``M / 100`` rad on the orientation (0.1 m -> 1 mrad = 0.057 deg), added to the
  rows of ``ins.csv``.
* ``ins_time_offset`` s: the INS clock runs ahead: the true pose at time t is
  written with timestamp ``t + M``.
* ``image_noise`` grey levels: extra zero-mean Gaussian sensor noise of sigma M
  on top of the nominal sensor noise (its own random stream).
* ``motion_blur`` s: exposure time; every row integrates over [s - M/2, s + M/2].

Calibration, camera-grade (the declared camera stays the preset's ``SIMPLE_RADIAL`` with
the principal point at the image centre; when ``k2``, ``tangential`` or ``aspect`` is on,
the *true* camera is COLMAP ``OPENCV`` ``[fx, fy, cx, cy, k1, k2, p1, p2]``, which the
declared model cannot express: a dataset declaring ``SIMPLE_RADIAL`` implies k2 = p1 = p2 = 0
and fx = fy):

* ``principal_point`` px: declared principal point = true + M u (u a seeded random unit
  2-vector in the image, :func:`rspose.render.generate.calibration_axes`; a negative M flips u).
* ``k2``: true second radial coefficient = declared (0) + M (OPENCV's
  ``r' = r (1 + k1 r^2 + k2 r^4)`` in normalised coordinates).
* ``tangential``: true (p1, p2) = declared (0, 0) + M v (v a seeded random unit 2-vector),
  OPENCV's decentring terms ``du = 2 p1 u v + p2 (r^2 + 2 u^2)``, ``dv = p1 (r^2 + 2 v^2) + 2 p2 u v``.
* ``aspect`` relative: true fy / fx = 1 + M (true fx = the declared focal length / (1 + focal_error);
  declared fy = fx).

Timing (the clocks of the rig):

* ``timestamp_jitter`` s: every frame's declared ``t_first_row_s`` = true + e_k, e_k independent
  ``N(0, M^2)`` per frame (seeded; the images are exposed at the true times, ``frames.csv``
  declares the nominal 4 Hz grid).
* ``ins_clock_drift`` relative: the INS clock runs at (1 + M) times the camera clock around the
  middle of the sequence ``t_ref`` (halfway between the first and the last frame's first row): the
  true pose at time t is written with timestamp ``t + ins_time_offset + M (t - t_ref)``, so the
  drift alone leaves the INS clock exact at ``t_ref`` and off by ``M (t - t_ref)`` elsewhere.
* ``mount_vibration`` rad/s: the camera rotates on its mount about its optical centre, relative to
  the INS body, which records only the body: ``world_from_cam(t) = world_from_ins(t) ins_from_cam
  (exp([phi(t)]), 0)`` with ``phi(t) = sum_j A_j a_j sin(2 pi f_j t + psi_j)`` over
  ``VIBRATION_MODES`` modes (seeded: unit axes a_j in the camera frame, frequencies log-uniform in
  ``VIBRATION_BAND_HZ``, phases uniform); every mode has the rate amplitude
  ``A_j 2 pi f_j = M sqrt(2 / VIBRATION_MODES)``, so the time-rms of the vibration's angular rate
  |d phi / dt| is M.

Out of the catalogue (:data:`OUT_OF_CATALOGUE`): the renderer can inject them, the diagnosis
must never model them (they test that it answers ``unexplained`` instead of a catalogued name):

* ``nonlinear_line_timing``: the readout's line time is not linear in the scanline: scanline
  coordinate r = (linear time) / T in [0, 1] is exposed at ``T (r + M r (1 - r))`` (|M| < 1; the
  first and last scanline keep their times, the middle one is off by ``M T / 4``).
* ``moving_cars`` (a count): M cars (4.2 x 1.8 x 1.5 m textured boxes) drive towards the camera in
  the oncoming lane (``CAR_LANE_OFFSET_M`` left of the ego car's path), each at a seeded constant
  speed in ``CAR_SPEED_MPS``, level with the ego car at a seeded time in [first frame, last frame
  + 1 s] (:mod:`.traffic`); recorded nowhere but in the truth file.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..camera import DIRECTIONS


@dataclass(frozen=True)
class Effect:
    name: str
    unit: str
    summary: str


CATALOGUE = {e.name: e for e in [
    Effect("angular_velocity", "rad/s", "extra rotational shake during readout"),
    Effect("readout_time_error", "relative", "true readout differs from the declared one"),
    Effect("lens_distortion", "k1", "true radial k1 not declared"),
    Effect("ins_noise", "m", "GPS/INS noise (position sigma; orientation sigma = M/100 rad)"),
    Effect("ins_time_offset", "s", "INS clock offset"),
    Effect("lever_arm", "m", "error of the declared cam_from_ins translation"),
    Effect("boresight", "rad", "error of the declared cam_from_ins rotation"),
    Effect("focal_error", "relative", "declared focal length off"),
    Effect("acceleration", "m/s^2", "speed change during the readout"),
    Effect("image_noise", "grey levels", "extra sensor noise sigma"),
    Effect("motion_blur", "s", "exposure time"),
    Effect("rs_direction", "1|2|name", "declared readout direction wrong"),
    Effect("principal_point", "px", "declared principal point off by M along a seeded image direction"),
    Effect("k2", "k2", "true second radial term k2 not declared"),
    Effect("tangential", "(p1, p2)", "true tangential distortion M along a seeded (p1, p2) direction"),
    Effect("aspect", "relative", "true fy / fx - 1 (declared 0)"),
    Effect("timestamp_jitter", "s", "per-frame random error of t_first_row_s (sigma)"),
    Effect("ins_clock_drift", "relative", "INS clock rate - 1, about the sequence middle"),
    Effect("mount_vibration", "rad/s", "rms rate of the camera's vibration on its mount, unrecorded"),
    Effect("nonlinear_line_timing", "relative", "OUT OF CATALOGUE: line time T (r + M r (1 - r))"),
    Effect("moving_cars", "count", "OUT OF CATALOGUE: oncoming cars driving through the scene"),
]}

OUT_OF_CATALOGUE = ("nonlinear_line_timing", "moving_cars")
"""Effects the renderer injects that no diagnosis may model (never in its catalogue)."""

VIBRATION_MODES = 6
VIBRATION_BAND_HZ = (6.0, 30.0)
CAR_LANE_OFFSET_M = 6.0
CAR_SPEED_MPS = (6.0, 12.0)
CAR_SIZE_M = (4.2, 1.8, 1.5)  # length, width, height
NONNEGATIVE = ("ins_noise", "image_noise", "motion_blur", "angular_velocity", "timestamp_jitter", "mount_vibration",
               "moving_cars")

OPPOSITE = {"top_to_bottom": "bottom_to_top", "bottom_to_top": "top_to_bottom",
            "left_to_right": "right_to_left", "right_to_left": "left_to_right"}
OTHER_AXIS = {"top_to_bottom": "left_to_right", "bottom_to_top": "right_to_left",
              "left_to_right": "top_to_bottom", "right_to_left": "bottom_to_top"}


class EffectError(ValueError):
    pass


def parse_effects(items: list[str] | None) -> dict[str, float | str]:
    """``["NAME=MAGNITUDE", ...]`` -> ``{name: value}``; validates names and values."""
    out: dict[str, float | str] = {}
    for item in items or []:
        if "=" not in item:
            raise EffectError(f"--effect expects NAME=MAGNITUDE, got {item!r}")
        name, _, val = item.partition("=")
        name = name.strip()
        if name not in CATALOGUE:
            raise EffectError(f"unknown effect {name!r}; the catalogue: {', '.join(CATALOGUE)}")
        if name in out:
            raise EffectError(f"effect {name} given twice")
        val = val.strip()
        if name == "rs_direction" and val in DIRECTIONS:
            out[name] = val
            continue
        try:
            x = float(val)
        except ValueError:
            raise EffectError(f"effect {name}: magnitude must be a number ({CATALOGUE[name].unit}), got {val!r}") from None
        if name == "rs_direction" and x not in (0.0, 1.0, 2.0):
            raise EffectError("effect rs_direction: 1 (opposite), 2 (other axis) or a direction name")
        if name in NONNEGATIVE and x < 0:
            raise EffectError(f"effect {name}: magnitude must be >= 0, got {x}")
        if name in ("readout_time_error", "focal_error", "aspect") and x <= -1:
            raise EffectError(f"effect {name}: must be > -1 (the true value stays positive)")
        if name == "nonlinear_line_timing" and abs(x) >= 1:
            raise EffectError("effect nonlinear_line_timing: |M| must be < 1 (the line times stay increasing)")
        if name == "moving_cars" and x != int(x):
            raise EffectError(f"effect moving_cars: a whole number of cars, got {x}")
        out[name] = x
    return out


def true_direction(declared: str, effect: float | str | None) -> str:
    """The sensor's true readout direction when the declared one is ``declared``."""
    if effect is None or effect == 0.0:
        return declared
    if isinstance(effect, str):
        return effect
    return OPPOSITE[declared] if effect == 1.0 else OTHER_AXIS[declared]
