"""Per-frame motion effects (``angular_velocity``, ``acceleration``), read off the GPS/INS.

Per frame, the rate (or acceleration) over the readout minus the constant-velocity rate of a
+-window fit; the magnitude is their RMS, the interval a bootstrap over frames. Their held-out test
asks whether the images agree with that recording: the robust cost of the query observations under
the twin's constant-velocity motion against the cost under the constant-velocity motion plus each
frame's recorded excess (:func:`motion_frame_costs`), every query frame held out (nothing is fitted
to the images).
"""

from __future__ import annotations

import numpy as np

from ..twin import TwinWorld, nominal_world, per_frame_excess_vectors
from .base import Fit, FitContext
from .geometric import ConsistencyProblem, problem_frame_costs

def per_frame_excess(ds, frames: list[int], window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: |angular rate over the readout - window rate| and the forward acceleration excess
    (:func:`per_frame_excess_vectors`)."""
    rates, accels = per_frame_excess_vectors(ds, frames, window_s)
    return np.linalg.norm(rates, axis=1), accels



def recorded_motion_world(ds, name: str, noise_px: float, window_s: float, noise_dof: float = float("inf")) -> TwinWorld:
    """The hypothesis "the motion the GPS/INS records beyond constant velocity is real", for one
    per-frame effect: every frame's true (and reported) motion is the twin's constant-velocity
    motion plus that frame's recorded excess (:func:`per_frame_excess_vectors`): for
    ``angular_velocity`` an extra rate ``w_f`` about the GPS/INS origin (a shake turns the vehicle),
    for ``acceleration`` an extra ``0.5 a_f tau^2`` along the body x axis."""
    base = nominal_world(ds, noise_px, window_s, noise_dof)
    frames = [int(f) for f in ds.frame_ids]
    rates, accels = per_frame_excess_vectors(ds, frames, window_s)
    centre = np.asarray(ds.cam_from_ins[1], float)
    R_ci = np.asarray(ds.cam_from_ins[0], float)
    motion = {}
    for f, w, a in zip(frames, rates, accels):
        m = base.true_motion[f]
        if name == "angular_velocity":
            motion[f] = m.shifted(extra_rate=w, rate_centre=centre)
        elif name == "acceleration":
            motion[f] = m.shifted(extra_accel=R_ci @ np.array([a, 0.0, 0.0]))
        else:
            raise ValueError(f"{name!r} is not a per-frame motion effect")
    return base.with_changes(true_motion=motion, reported_motion=dict(motion), label=f"recorded {name}")



def motion_frame_costs(problem: "ConsistencyProblem", names, ds, noise_px: float, window_s: float,
                       loss_scale_px: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per frame of ``problem``: the robust cost of its query observations under the twin's
    constant-velocity motion (``C_f(0)``, computed once) and, for each per-frame effect of ``names``,
    under the motion the GPS/INS records for it (``C_f(1)``, :func:`recorded_motion_world`), the
    map re-triangulated in each."""
    c0 = problem_frame_costs(problem, nominal_world(ds, noise_px, window_s), loss_scale_px)
    return c0, {n: problem_frame_costs(problem, recorded_motion_world(ds, n, noise_px, window_s), loss_scale_px)
                for n in names}



def _bootstrap_rms(x: np.ndarray, rng: np.random.Generator, n: int = 400) -> tuple[float, tuple[float, float]]:
    x = np.asarray(x, float)
    rms = float(np.sqrt(np.mean(x**2))) if len(x) else 0.0
    if len(x) < 2:
        return rms, (rms, rms)
    bs = np.sqrt(np.mean(rng.choice(x, size=(n, len(x))) ** 2, axis=1))
    return rms, (float(np.quantile(bs, 0.05)), float(np.quantile(bs, 0.95)))



def fit_per_frame(name: str, ds, frames: list[int], window_s: float, seed: int = 0) -> Fit:
    rates, accels = per_frame_excess(ds, frames, window_s)
    rng = np.random.default_rng(seed)
    x = rates if name == "angular_velocity" else accels
    mag, iv = _bootstrap_rms(x, rng)
    return Fit(name, np.array([mag]), mag, iv)


def fit_recorded_motion(ctx: FitContext, effect) -> Fit:
    """The registry's fitter of a per-frame motion effect: :func:`fit_per_frame` on the fit frames."""
    return fit_per_frame(effect.name, ctx.run.dataset, ctx.frames, ctx.cfg.motion_window_s)
