"""The corrected calibration: a dataset's ``dataset.yaml`` with the diagnosis's named effects applied.

Which effects, at which values (:func:`named_effects`, from the report's JSON form): the entries of
``named`` when the report has that list (each ``{name, value?, magnitude, ...}``; ``theta`` is
``value`` when given, a vector effect's parameters, else ``[magnitude]``, a scalar effect's signed
parameter as :meth:`.effects.EffectModel.magnitude` defines it); otherwise the verdict alone, at its
reported value ``theta / residual_attenuation`` (the value :mod:`.correct` re-runs the estimator
with); none for a verdict ``none`` or ``unexplained``.

How (:func:`corrected_calibration`): each effect's own forward model says what the *true* camera and
motion are when the declared ones are off by ``theta`` (:mod:`.effects`: ``apply(world, theta)``
changes the true camera or the true motion of a twin world whose reported motion is the dataset's
GPS/INS). The corrected calibration is that truth, so it is the inverse of the fitted perturbation
by construction: starting from the GPS/INS world of the declared model (:func:`.twin.ins_world`), the
effects are applied in catalogue order (:data:`.registry.CATALOGUE`) and read back as

* camera parameters, readout time and direction: the world's true camera (a ``PINHOLE`` that an
  effect widened to ``OPENCV`` with zero distortion is written as the ``PINHOLE`` it is);
* ``cam_from_ins``: the true motion is ``left * cam_from_world`` with one rigid ``left = (R_l, t_l)``
  for every frame, so the true ``cam_from_ins = (R_l R_d, R_l t_d + t_l)`` for the declared
  ``(R_d, t_d)`` (boresight: ``R_l = exp([a])^T``, translation kept; lever arm: ``t_l = -d``);
* ``ins.time_offset_s``: the true motion at camera time ``t`` is the declared one at ``t + m`` for
  one shift ``m`` of every frame, so the INS clock reads ``t_ins = t_camera + o + m`` for the
  declared offset ``o`` (format ``rspose-dataset/1.1``; the format is raised to it when needed).

An effect that changes anything else (noise, blur, a shake or acceleration, a per-frame or drifting
time shift, a changed reported motion), an effect of a kind other than ``geometric`` or
``discrete``, or a name this catalogue does not hold, is not applied: it is listed, with the reason,
in the comment at the head of the file. :func:`corrected_yaml` gives the text: those comments, then
the dataset's own mapping (every other key kept as declared) with the changed blocks replaced and
the ``name`` made ``<name>-corrected``. Its file names are the dataset's, relative to a dataset
folder: ``python -m rspose.dataset corrected <dataset> <yaml> <new folder>`` makes a folder of links
to the dataset's frames, INS and images with it (:mod:`rspose.dataset.derived`).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import RollingShutterCamera
from ..dataset.reader import FORMATS, KEYS_SINCE, TIME_OFFSET_KEY, has_key, required_format
from ..dataset.writer import cam_from_ins_block, camera_blocks, dump_yaml, time_offset_value
from .registry import CATALOGUE
from .twin import TwinWorld, ins_world

CORRECTED_NAME = "corrected_dataset.yaml"
NAME_SUFFIX = "-corrected"
CALIBRATION_KINDS = ("geometric", "discrete")
SAME_TOL = 1e-12   # a left transform or time shift is "the same for every frame" within this
NO_VERDICT = ("none", "unexplained")


@dataclass
class Calibration:
    """What ``dataset.yaml`` declares about the rig: camera (with readout), ``cam_from_ins`` and the
    INS clock offset (``t_ins = t_camera + ins_time_offset_s``)."""
    camera: RollingShutterCamera
    cam_from_ins: tuple[np.ndarray, np.ndarray]
    ins_time_offset_s: float


@dataclass
class Correction:
    """The corrected calibration, the effects applied (``(name, theta, changed fields)``) and the
    ones not applied (``(name, reason)``)."""
    declared: Calibration
    corrected: Calibration
    applied: list[tuple[str, np.ndarray, list[str]]]
    not_applied: list[tuple[str, str]]


def named_effects(report: dict) -> list[tuple[str, np.ndarray]]:
    """``(name, theta)`` of every effect the report names (module docstring)."""
    named = report.get("named")
    if named is not None:
        out = []
        for e in named:
            v = e.get("value")
            out.append((str(e["name"]), np.atleast_1d(np.asarray(e["magnitude"] if v is None else v, float))))
        return out
    verdict = report.get("verdict")
    if verdict is None or verdict in NO_VERDICT:
        return []
    e = next(x for x in report["effects"] if x["name"] == verdict)
    return [(verdict, np.atleast_1d(np.asarray(e["theta"], float)) / float(e.get("residual_attenuation") or 1.0))]


def declared_calibration(ds) -> Calibration:
    return Calibration(ds.camera, (ds.cam_from_ins[0].copy(), ds.cam_from_ins[1].copy()),
                       float(getattr(ds, "ins_time_offset_s", 0.0)))


def _common(values: list, what: str):
    first = values[0]
    for v in values[1:]:
        if not np.allclose(np.asarray(v, float), np.asarray(first, float), rtol=0.0, atol=SAME_TOL):
            raise _NotDeclarable(f"{what} differs from frame to frame")
    return first


class _NotDeclarable(Exception):
    pass


def _calibration_of(world: TwinWorld, base: TwinWorld, ds) -> Calibration:
    """The calibration ``world`` holds against the GPS/INS world ``base`` of the declared model;
    raises :class:`_NotDeclarable` when the difference is not one of the declared fields."""
    for f in dataclasses.fields(TwinWorld):
        if f.name not in ("true_camera", "true_motion", "reported_motion") and getattr(world, f.name) != getattr(base, f.name):
            raise _NotDeclarable(f"it changes the twin's {f.name}")
    frames = sorted(base.true_motion)
    lefts, shifts = [], []
    for fr in frames:
        m, b = world.true_motion[fr], base.true_motion[fr]
        if world.reported_motion[fr] is not base.reported_motion[fr]:
            raise _NotDeclarable("it changes the reported motion")
        for name in ("extra_rate", "extra_accel", "angular_accel"):
            if getattr(m, name) is not None and np.any(getattr(m, name)):
                raise _NotDeclarable(f"it changes the motion within a frame ({name})")
        if m.base is not b.base or m.s_mid != b.s_mid:
            raise _NotDeclarable("it changes the motion itself")
        R, t = m.left if m.left is not None else (np.eye(3), np.zeros(3))
        lefts.append(np.concatenate([np.ravel(R), t]))
        shifts.append(m.time_shift - b.time_shift)
    left = _common(lefts, "the cam_from_ins change")
    shift = float(_common(shifts, "the time shift"))
    Rl, tl = left[:9].reshape(3, 3), left[9:]
    Rd, td = ds.cam_from_ins
    return Calibration(world.true_camera, (Rl @ Rd, Rl @ td + tl), float(getattr(ds, "ins_time_offset_s", 0.0)) + shift)


def _fields(cal: Calibration) -> dict[str, object]:
    cam, rs = camera_blocks(cal.camera)
    return {"camera": cam, "rolling_shutter": rs, "ins.cam_from_ins": cam_from_ins_block(cal.cam_from_ins),
            TIME_OFFSET_KEY: time_offset_value(cal.ins_time_offset_s)}


def corrected_calibration(ds, effects: list[tuple[str, np.ndarray]]) -> Correction:
    """Apply ``effects`` (``(name, theta)``) through their forward models (module docstring)."""
    order = {n: i for i, n in enumerate(CATALOGUE)}
    base = ins_world(ds, 0.0)
    world = base
    declared = declared_calibration(ds)
    current = declared
    applied, not_applied = [], []
    for name, theta in sorted(effects, key=lambda e: order.get(e[0], len(order))):
        model = CATALOGUE.get(name)
        if model is None:
            not_applied.append((name, "not an effect of this diagnosis's catalogue"))
            continue
        if model.kind not in CALIBRATION_KINDS:
            not_applied.append((name, f"a {model.kind.replace('_', '-')} effect, not a declared field"))
            continue
        theta = np.atleast_1d(np.asarray(theta, float))
        if len(theta) != model.n_params or not np.all(np.isfinite(theta)):
            not_applied.append((name, f"the report gives {len(theta)} value(s), the effect has {model.n_params} "
                                      "finite parameter(s)"))
            continue
        new = model.apply(world, theta, ds, np.random.default_rng(0))
        try:
            cal = _calibration_of(new, base, ds)
        except _NotDeclarable as exc:
            not_applied.append((name, f"not a declared field: {exc}"))
            continue
        before, after = _fields(current), _fields(cal)
        applied.append((name, theta, [k for k in after if after[k] != before[k]]))
        world, current = new, cal
    return Correction(declared, current, applied, not_applied)


def _plain_camera_block(block: dict, declared_model: str) -> dict:
    """An ``OPENCV`` block with zero distortion written as the declared ``PINHOLE``."""
    if declared_model == "PINHOLE" and block["model"] == "OPENCV" and not any(block["params"][4:]):
        return {**block, "model": "PINHOLE", "params": block["params"][:4]}
    return block


def _show(theta: np.ndarray) -> str:
    return ", ".join(f"{x:.6g}" for x in theta)


def corrected_yaml(report: dict, ds, report_path: str | Path | None = None) -> str:
    """The text of ``corrected_dataset.yaml`` for dataset ``ds`` (loaded) and its diagnosis report
    (JSON form; ``report_path`` only names it in the comment)."""
    corr = corrected_calibration(ds, named_effects(report))
    meta = copy.deepcopy(ds.meta)
    meta["name"] = f"{ds.name}{NAME_SUFFIX}"
    changed = {k for _, _, ks in corr.applied for k in ks}
    new = _fields(corr.corrected)
    if "camera" in changed:
        meta["camera"] = _plain_camera_block(new["camera"], ds.camera.model)
    if "rolling_shutter" in changed:
        meta["rolling_shutter"] = new["rolling_shutter"]
    if "ins.cam_from_ins" in changed:
        meta["ins"]["cam_from_ins"] = new["ins.cam_from_ins"]
    if TIME_OFFSET_KEY in changed:
        meta["ins"]["time_offset_s"] = new[TIME_OFFSET_KEY]
    present = [k for k in KEYS_SINCE if has_key(meta, k)]
    meta["format"] = FORMATS[max(FORMATS.index(meta["format"]), FORMATS.index(required_format(present)))]
    src = f" from {report_path}" if report_path else ""
    head = [f"Corrected calibration of dataset {ds.name}{src} (verdict: {report.get('verdict')}).",
            "Each named effect's fitted value applied through its forward model: the fields below are",
            "what the declared ones should have been. Use it as a new dataset folder:",
            f"  python -m rspose.dataset corrected {ds.root} <this file> <new folder>"]
    if corr.applied:
        head.append("Applied:")
        head += [f"  {n} = [{_show(th)}] {CATALOGUE[n].unit}: {', '.join(ks) or 'no field changes'}"
                 for n, th, ks in corr.applied]
    else:
        head.append("Applied: nothing (no effect named); the calibration is the declared one.")
    if corr.not_applied:
        head.append("Not applied:")
        theta = dict(named_effects(report))
        head += [f"  {n} = [{_show(theta[n])}]: {why}" for n, why in corr.not_applied]
    return "".join(f"# {line}\n" for line in head) + dump_yaml(meta)


def write_corrected(report: dict, ds, out_dir: str | Path) -> Path:
    """Write ``<out_dir>/corrected_dataset.yaml`` (:func:`corrected_yaml`); returns its path."""
    path = Path(out_dir) / CORRECTED_NAME
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(corrected_yaml(report, ds, Path(out_dir) / "diagnosis.json"))
    tmp.replace(path)
    return path
