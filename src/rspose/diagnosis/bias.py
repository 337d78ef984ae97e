"""Parametric-bootstrap bias correction of a geometric fit.

The consistency fit (:func:`.fitters.geometric.fit_geometric`) is attenuated: the map it
re-triangulates is made from noisy observations, so part of an effect is
absorbed by the map (errors in variables), by 2-5 % on the rendered data.
The attenuation is a property of the estimator, so the twin measures it:
``B`` complete runs are synthesised in the world with the effect at the
fitted value ``theta_hat`` (:func:`.twin.synthesize_run`: the real tracks and
matches re-observed, the map triangulated, the queries localised), the
effect is re-fitted on each (with Gaussian keypoint noise of the nominal RMS,
``bootstrap_noise_dof``: on rendered trials with a known truth it reproduced
the attenuation measured against the truth -- INS time offset 0.976 measured
vs 0.982 bootstrapped, k1 0.960 vs 0.961 -- whereas the twin's heavy-tailed
t3 noise gave 1.04 for k1), and with the mean attenuation
``r = mean(theta*_b) / theta_hat``

    theta_corrected = theta_hat / r

(the estimator maps theta to ~ r theta near theta_hat). The 90 % interval
combines three standard deviations in quadrature: the statistical one of the
fit (scaled by ``1 / r``), the replicates' spread, and a systematic term
equal to the correction itself, ``|theta_corrected - theta_hat|``: the twin's
noise model is not the real detector's (real keypoint errors are heavy-tailed, and
their effect on the attenuation is not modelled), so the correction is trusted to
within its own size. Vector effects (lever arm, boresight) are corrected the
same way along the fitted direction ``u = theta_hat / |theta_hat|``: each
refit counts by its projection ``theta*_b . u``, not its norm (the norm of a
noisy 3-vector is biased *up* by the noise, the projection is not), and
``theta_corrected = theta_hat / r`` scales the whole vector. The boresight
fits of the rendered rounds were 6-24 % low before this.

GPS/INS noise (:func:`bootstrap_ins_noise`) is attenuated far more: the map is
triangulated with the same noisy poses, and the Gauss-Markov error (2 s
correlation) is nearly the same for a query and the map frames around it, so
the localisation follows most of it and the centre scatter about the GPS/INS
shows 34-59 % of sigma on the rendered trials. The attenuation also depends on
sigma itself (the twin's own scatter is subtracted, and at small sigma it
dominates): measured on 12 rendered trials (mean refit of 4 realisations), the
response ``g(sigma)`` was 0.27-0.67 sigma at half the truth (once 0.03),
0.35-0.57 sigma at the truth and 0.37-0.99 sigma at twice it (once each 3.5
and 3.0: a replicate with a failed localisation; hence medians below). A ratio
measured at the (attenuated) fit itself is therefore too small and
over-corrects (the rendered protocol rounds fitted up to 2.9x the truth that
way). So the bootstrap solves ``g(sigma) = theta_hat`` instead
(:func:`inverse_response`: ``g`` piecewise linear through the origin and the
evaluated medians). ``ins_noise_response: quadratic`` fits the model
``g^2 = A sigma^2 + C`` to the squared medians at every evaluated sigma instead
(:func:`quadratic_response`; ``A`` the share of the error the map leaves, ``C``
the keypoint scatter net of the twin's), so that two noisy medians do not set
the slope the interval's upper end is extrapolated with (the default is
``piecewise``: docs/diagnosis_constants.md says why).
``g`` is evaluated at ``theta_hat``, at ``theta_hat / r``
and then at the current root, up to ``evaluations`` times, every evaluation with
the same ``replicates`` error realisations (scaled to its sigma) and keypoint
noise (common random numbers: the estimator's response varies from one
realisation to the next as much as the attenuation itself, the curve through
the medians does not). The 90 % interval inverts the response too: it is
``[g^-1(theta_hat - q sd), g^-1(theta_hat + q sd)]``, where ``sd`` is the spread
of a fit at the root, measured by the replicates at the evaluated sigma nearest
it, times ``sqrt(1 + pi / (2 B))`` for the uncertainty of ``g`` itself (a median
of ``B`` refits), and ``q`` the 95 % Student-t quantile with ``B - 1`` degrees
of freedom (``sd`` is estimated from ``B`` refits: 1.89 for the B = 8 in use). The fit's
own chi-square interval (``n / 4`` effective frames) is not used here: on 26
rendered trials the raw fit's spread about its attenuated truth was 0.19 of
it, where that interval assumes 0.5, and adding it in quadrature made the
intervals +-75-90 % wide while the errors were 17-20 % (median).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.stats import t as student_t

from .effects import EffectModel
from .fitters.base import Z90, Fit
from .fitters.geometric import ConsistencyProblem, fit_geometric
from .fitters.noise import fit_ins_noise
from .rundata import RunData
from .twin import TwinWorld, ins_world
from .twin_run import synthesize_run

RESPONSES = ("quadratic", "piecewise")   # models of the ins_noise response g(sigma) (bootstrap_ins_noise)
MAX_CORRECTION = 0.25   # an attenuation outside [1 - this, 1 + this] is a model mismatch: keep the fit
INS_NOISE_ATTENUATION = (0.15, 1.25)   # plausible ins_noise attenuations: bound the root (else keep the fit)


def bootstrap_correct(fit: Fit, run: RunData, effect: EffectModel, base: TwinWorld, fit_frames: list[int],
                      loss_scale_px: float, map_cfg: dict | None = None, replicates: int = 2,
                      seed: int = 0) -> Fit:
    """``fit`` with its attenuation removed and its interval widened (see the module docstring)."""
    if effect.kind != "geometric" or fit.magnitude == 0 or replicates < 1:
        return fit
    ds = run.dataset
    world = effect.apply(base, fit.theta, ds, np.random.default_rng(seed + 7))
    theta = np.atleast_1d(np.asarray(fit.theta, float))
    # Scalar: the signed refit. Vector: its projection on the fitted direction, so that r = refit / fit
    # is the attenuation along theta (fit.magnitude = |theta| then).
    u = theta / np.linalg.norm(theta) if effect.n_params > 1 else np.ones(1)
    refits = []
    for b in range(replicates):
        syn = synthesize_run(run, world, seed=int(seed) + 5000 + 97 * b, map_cfg=map_cfg)
        refit = fit_geometric(ConsistencyProblem(syn, fit_frames, seed=seed), effect, base, ds, loss_scale_px)
        refits.append(float(np.atleast_1d(refit.theta) @ u) if effect.n_params > 1 else refit.magnitude)
    return _corrected(fit, np.asarray(refits, float), nonnegative=effect.n_params > 1)


def bootstrap_ins_noise(fit: Fit, run: RunData, effect: EffectModel, base: TwinWorld, fit_frames: list[int],
                        twin_scatter_m: float, map_cfg: dict | None = None, replicates: int = 8,
                        seed: int = 0, evaluations: int = 4, response: str = "piecewise") -> Fit:
    """The ``ins_noise`` fit with its attenuation removed: the sigma whose median refit equals the
    fit, and its interval by inverting the response (see the module docstring)."""
    if effect.name != "ins_noise" or fit.magnitude <= 0 or replicates < 2:
        return fit
    if response not in RESPONSES:
        raise ValueError(f"unknown ins_noise response model {response!r}; expected one of {RESPONSES}")
    inverse = inverse_response if response == "piecewise" else inverse_quadratic_response
    theta_hat = fit.magnitude
    lo_r, hi_r = INS_NOISE_ATTENUATION
    upper = theta_hat / lo_r

    def refits_at(sigma: float) -> np.ndarray:
        return ins_noise_refits(run, effect, base, fit_frames, twin_scatter_m, sigma, replicates, seed, map_cfg)

    curve = {theta_hat: refits_at(theta_hat)}
    r0 = float(np.median(curve[theta_hat]) / theta_hat)
    nxt = theta_hat / float(np.clip(r0, lo_r, hi_r)) if np.isfinite(r0) else upper
    for _ in range(max(int(evaluations), 2) - 1):
        if min(abs(nxt / s - 1.0) for s in curve) < 0.02:
            break
        curve[nxt] = refits_at(nxt)
        nxt = float(inverse(curve, theta_hat, upper))
    note = (fit.note + "; " if fit.note else "") + "bootstrap median refits " + ", ".join(
        f"{np.median(y):.6g} at {s:.6g}" for s, y in sorted(curve.items()))
    sigma = float(inverse(curve, theta_hat, upper))
    if not theta_hat / hi_r <= sigma < upper:
        return replace(fit, note=note + ": attenuation out of range, kept")
    near = curve[min(curve, key=lambda s: abs(s - sigma))]
    b = len(near)
    sd = float(np.std(near, ddof=1) * np.sqrt(1.0 + np.pi / (2 * b)))
    q = float(student_t.ppf(0.95, b - 1))
    lo, hi = (float(inverse(curve, theta_hat + k * q * sd, np.inf)) for k in (-1, 1))
    r = theta_hat / sigma
    return replace(fit, theta=np.array([sigma]), magnitude=sigma, interval=(max(0.0, lo), hi),
                   note=note + f": attenuation {r:.4f}, corrected", attenuation=r,
                   detection_interval=tuple(fit.interval))


def ins_noise_refits(run: RunData, effect: EffectModel, base: TwinWorld, fit_frames: list[int], twin_scatter_m: float,
                     sigma: float, replicates: int = 4, seed: int = 0, map_cfg: dict | None = None) -> np.ndarray:
    """The ``ins_noise`` fits of ``replicates`` runs synthesised with GPS/INS noise ``sigma``: replicate
    ``b`` has the same error pattern (scaled to sigma) and keypoint noise at every sigma (common
    random numbers, so that the response to sigma is smooth)."""
    out = []
    for b in range(replicates):
        world = effect.apply(base, np.array([sigma]), run.dataset, np.random.default_rng(seed + 7 + 31 * b))
        syn = synthesize_run(run, world, seed=int(seed) + 6000 + 97 * b, map_cfg=map_cfg)
        out.append(fit_ins_noise(syn, fit_frames, twin_scatter_m).magnitude)
    return np.asarray(out, float)


def inverse_response(curve: dict[float, np.ndarray], target: float, upper: float) -> float:
    """The sigma at which the median refit ``g(sigma)`` of ``curve`` ({sigma: refits}) equals ``target``.

    ``g`` is piecewise linear through ``(0, 0)`` and the evaluated medians, made non-decreasing
    (running maximum); above the largest evaluated sigma it continues with its last rising segment.
    The result is at most ``upper`` (and 0 for a target <= 0)."""
    s = np.concatenate([[0.0], sorted(curve)])
    g = np.maximum.accumulate(np.concatenate([[0.0], [float(np.median(curve[k])) for k in sorted(curve)]]))
    if target <= 0:
        return 0.0
    if target <= g[-1]:
        i = int(np.searchsorted(g, target))          # first g >= target (g[0] = 0 < target)
        return float(s[i - 1] + (target - g[i - 1]) * (s[i] - s[i - 1]) / (g[i] - g[i - 1]))
    rising = np.flatnonzero(np.diff(g) > 0)
    if len(rising) == 0:
        return float(upper)
    j = rising[-1]
    slope = (g[j + 1] - g[j]) / (s[j + 1] - s[j])
    return float(min(s[-1] + (target - g[-1]) / slope, upper))


def quadratic_response(curve: dict[float, np.ndarray]) -> tuple[float, float] | None:
    """``(A, C)`` of the model ``g(sigma)^2 = A sigma^2 + C`` fitted by least squares to the squared
    median refits of ``curve`` ({sigma: refits}) against ``sigma^2``; None when it is not a rising
    response (``A <= 0``, or no sigma with a positive median).

    The model is the fit's own: the refit is ``sqrt(s^2 - s_twin^2)`` with the localised centres'
    scatter ``s^2 = a^2 sigma^2 + s_0^2`` (the part ``a`` of the GPS/INS error the map does not absorb,
    and the keypoint noise's scatter ``s_0``, independent of it), so ``A = a^2`` and
    ``C = s_0^2 - s_twin^2``. With one evaluated sigma, ``C = 0`` (the line through the origin)."""
    s = np.array(sorted(curve), float)
    g = np.array([float(np.median(curve[k])) for k in sorted(curve)])
    ok = np.isfinite(g) & (g > 0)
    if not ok.any():
        return None
    s, g = s[ok], g[ok]
    if len(s) == 1 or np.ptp(s) <= 1e-9 * s.max():
        A, C = float(np.mean(g**2 / s**2)), 0.0
    else:
        A, C = (float(x) for x in np.polyfit(s**2, g**2, 1))
    return (A, C) if A > 0 else None


def inverse_quadratic_response(curve: dict[float, np.ndarray], target: float, upper: float) -> float:
    """The sigma at which the model of :func:`quadratic_response` reaches ``target``:
    ``sqrt(max(target^2 - C, 0) / A)``, at most ``upper`` (0 for a target <= 0). Unlike the curve
    through the medians (:func:`inverse_response`), one median's sampling noise does not set the slope
    that the interval's upper end is extrapolated with: both parameters come from every evaluated
    sigma. Falls back to :func:`inverse_response` when the model does not rise."""
    if target <= 0:
        return 0.0
    model = quadratic_response(curve)
    if model is None:
        return inverse_response(curve, target, upper)
    A, C = model
    return float(min(np.sqrt(max(target**2 - C, 0.0) / A), upper))


def _corrected(fit: Fit, refits: np.ndarray, nonnegative: bool) -> Fit:
    """``fit`` divided by its attenuation ``r = mean(refits) / fit``, kept as is (with a note) when
    ``r`` is off 1 by more than ``MAX_CORRECTION``. The interval's sd combines the statistical one
    (scaled by ``1 / r``), the replicates' spread and the size of the correction."""
    r = float(np.mean(refits) / fit.magnitude)
    note = (fit.note + "; " if fit.note else "") + f"bootstrap refits {np.round(refits, 6).tolist()} " \
        f"at {fit.magnitude:.6g}"
    if not np.isfinite(r) or not 1.0 - MAX_CORRECTION <= r <= 1.0 + MAX_CORRECTION:
        return replace(fit, note=note + ": attenuation out of range, kept")
    corrected = fit.magnitude / r
    sd_stat = (fit.interval[1] - fit.interval[0]) / (2 * Z90) / r
    sd_rep = float(np.std(refits, ddof=1)) / r if len(refits) > 1 else 0.0
    sd_corr = corrected - fit.magnitude
    sd = float(np.sqrt(sd_stat**2 + sd_rep**2 + sd_corr**2))
    lo = corrected - Z90 * sd
    return replace(fit, theta=np.atleast_1d(np.asarray(fit.theta, float)) / r, magnitude=float(corrected),
                   interval=(max(0.0, lo) if nonnegative else lo, corrected + Z90 * sd),
                   note=note + f": attenuation {r:.4f}, corrected", attenuation=r)


def correct_attenuation(fits: dict[str, Fit], run: RunData, cfg, fit_frames: list[int], twin_scatter_m: float,
                        map_cfg: dict | None = None, say=None) -> dict[str, Fit]:
    """The fits freed of their attenuation, in place (also returned): every geometric fit the
    held-out test confirms (significant, not at its bound) by :func:`bootstrap_correct`; a
    significant ``ins_noise`` fit at or above its reporting floor by :func:`bootstrap_ins_noise`
    (under it, it is no candidate whatever its correction, so the runs are saved). ``cfg`` is a
    :class:`.config.DiagnosisConfig`."""
    from .registry import CATALOGUE

    say = say or (lambda msg: None)
    base = ins_world(run.dataset, cfg.nominal_noise_px, cfg.bootstrap_noise_dof)
    for name, fit in fits.items():
        confirmed = bool(np.isfinite(fit.held_z) and fit.held_z >= cfg.z_consistency
                         and fit.held_gain >= cfg.min_consistency_gain)
        if confirmed and fit.significant() and not fit.at_bound:
            say(f"bootstrap bias of {name}")
            fits[name] = bootstrap_correct(fit, run, CATALOGUE[name], base, fit_frames, cfg.loss_scale_px,
                                           map_cfg=map_cfg, replicates=cfg.bootstrap_replicates, seed=cfg.seed)
        elif name == "ins_noise" and fit.significant() and cfg.ins_noise_bootstrap_replicates >= 2:
            if fit.magnitude < float(cfg.min_magnitude.get(name, 0.0)):
                fits[name] = replace(fit, note=(fit.note + "; " if fit.note else "")
                                     + "raw fit under the reporting floor: not bias-corrected")
                continue
            say("bootstrap attenuation of ins_noise")
            fits[name] = bootstrap_ins_noise(fit, run, CATALOGUE[name], base, fit_frames, twin_scatter_m,
                                             map_cfg=map_cfg, replicates=cfg.ins_noise_bootstrap_replicates,
                                             seed=cfg.seed, response=cfg.ins_noise_response)
    return fits
