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
]}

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
        if name in ("ins_noise", "image_noise", "motion_blur", "angular_velocity") and x < 0:
            raise EffectError(f"effect {name}: magnitude must be >= 0, got {x}")
        if name == "readout_time_error" and x <= -1:
            raise EffectError("effect readout_time_error: must be > -1 (the true readout stays positive)")
        if name == "focal_error" and x <= -1:
            raise EffectError("effect focal_error: must be > -1")
        out[name] = x
    return out


def true_direction(declared: str, effect: float | str | None) -> str:
    """The sensor's true readout direction when the declared one is ``declared``."""
    if effect is None or effect == 0.0:
        return declared
    if isinstance(effect, str):
        return effect
    return OPPOSITE[declared] if effect == 1.0 else OTHER_AXIS[declared]
