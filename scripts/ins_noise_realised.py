#!/usr/bin/env python3
"""Does the twin reproduce a rendered trial's GPS/INS-noise scatter when it is given the very error
the renderer drew?

The measurement behind "GPS/INS noise is the least precise fit" (README). For
every saved ``ins_noise`` trial of the given validation runs (``OUT:WORK`` as
for ``validate_diagnosis.py --rediagnose``) it rebuilds the renderer's world
from the trial's preset and seed (:class:`rspose.render.generate.Rendering`: no
image is rendered) and synthesises runs (:func:`rspose.diagnosis.twin.synthesize_run`,
the real tracks and matches re-observed) in two worlds whose reported poses
are the trial's GPS/INS and whose true poses are

* ``continuous``: the renderer's true trajectory itself, scanline by
  scanline (the error varies over the readout as the renderer's 100 Hz
  Gauss-Markov error does);
* ``constant``: the GPS/INS corrected by the renderer's error at each frame's
  mid-readout, held over the frame (how the diagnosis's ``ins_noise`` twin
  applies its error);

and prints, per trial, the raw ``ins_noise`` fit (the centre scatter over the
GPS/INS, net of the nominal twin's) of the real run and of ``--replicates``
synthesised runs of each world (their keypoint noise differs), and the
scatter of the renderer's own error on the fit frames (about its median,
per axis). A twin that reproduces the real fit given the same error leaves
the spread of the fits to the error's realisation, which no estimator on
these frames removes. This is a validation tool: it reads the renderer's
world, which the diagnosis never sees.

    python scripts/ins_noise_realised.py build/val_R16:build/valwork_R16 build/val_R17:build/valwork_R17
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))


def renderer_worlds(ds, base, render_world):
    """The ``continuous`` and ``constant`` worlds of the module docstring, from the ``ins_world`` ``base``."""
    from rspose.diagnosis.effects import _left_all

    def truth_of(f):
        t0 = ds.t_first_row(f)
        return lambda s: render_world.cam_from_world_true(t0 + np.atleast_1d(np.asarray(s, float)))

    continuous = base.with_changes(true_motion={f: m.shifted(base=truth_of(f)) for f, m in base.true_motion.items()})

    def left(f):
        # true = left * reported at mid-readout: left = (R_true R_rep^T, t_true - left_R t_rep)
        mo = base.reported_motion[f]
        s = np.array([mo.s_mid])
        Rr, tr = mo.cam_from_world(s)
        Rt, tt = render_world.cam_from_world_true(ds.t_first_row(f) + s)
        E = Rt[0] @ Rr[0].T
        return E, tt[0] - E @ tr[0]

    return continuous, base.with_changes(true_motion=_left_all(base, left))


def realised_scatter(ds, frames, render_world) -> float:
    """Per-axis RMS of the renderer's GPS/INS centre error at the frames' mid-readout, about its median."""
    sm = 0.5 * ds.camera.readout_time_s
    t = np.array([ds.t_first_row(f) + sm for f in frames])
    _, C_true = render_world.world_from_cam_true(t)
    d = ds.camera_centers(t, clamp=True) - C_true
    d = d - np.median(d, axis=0)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1)) / 3.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs", nargs="+", metavar="OUT:WORK", help="a validation run's --out and --work folders")
    ap.add_argument("--replicates", type=int, default=3, help="synthesised runs per world (default 3)")
    args = ap.parse_args(argv)

    from validate_diagnosis import _trial_run, saved_trials_of, trial_tag

    from rspose.diagnosis.config import DiagnosisConfig
    from rspose.diagnosis.diagnose import _twin_stats_for_fits
    from rspose.diagnosis.fit import fit_ins_noise
    from rspose.diagnosis.twin import ins_world, nominal_world, run_twin, synthesize_run
    from rspose.render.generate import Rendering, load_preset

    c = DiagnosisConfig().as_dict()
    trials = saved_trials_of(args.pairs, "ins_noise")
    if not trials:
        ap.error("no saved ins_noise trials in the given runs")
    rows = []
    for f, t, work in trials:
        tag = trial_tag(t["seed"], t["truth"])
        with contextlib.redirect_stdout(io.StringIO()):
            run, map_cfg = _trial_run(work / tag, work)
        ds = run.dataset
        truth = float(t["value"])
        render_world = Rendering(load_preset(str(work / f"{tag}.yaml")), int(t["seed"]), {"ins_noise": truth})
        fit_frames = run.query_ids[0::2]
        nominal = nominal_world(ds, c["nominal_noise_px"], c["motion_window_s"], c["nominal_noise_dof"])
        stats = _twin_stats_for_fits(run, run_twin(run, nominal, seed=1000, map_cfg=map_cfg).frames, fit_frames)
        scatter = stats["centre_scatter_m"]
        continuous, constant = renderer_worlds(ds, ins_world(ds, c["nominal_noise_px"], c["bootstrap_noise_dof"]),
                                               render_world)
        row = {"trial": f.name, "truth": truth, "realised": realised_scatter(ds, fit_frames, render_world) / truth,
               "real": fit_ins_noise(run, fit_frames, scatter).magnitude / truth}
        for label, world in (("continuous", continuous), ("constant", constant)):
            row[label] = [fit_ins_noise(synthesize_run(run, world, seed=6000 + 97 * b, map_cfg=map_cfg), fit_frames,
                                        scatter).magnitude / truth for b in range(args.replicates)]
        rows.append(row)
        print(json.dumps(row), flush=True)
    real = np.array([r["real"] for r in rows])
    for label in ("continuous", "constant"):
        twin = np.array([np.median(r[label]) for r in rows])
        ratio = real / twin
        print(f"real / twin ({label}, median of {args.replicates}): geometric mean {np.exp(np.mean(np.log(ratio))):.2f}, "
              f"range {ratio.min():.2f}-{ratio.max():.2f}, within 15 % in {int(np.sum(np.abs(ratio - 1) <= 0.15))}"
              f"/{len(ratio)}")
    x = np.array([r["realised"] for r in rows])
    print(f"renderer's error on the fit frames / sigma: {x.min():.2f}-{x.max():.2f} (median {np.median(x):.2f}); "
          f"real raw fit / sigma: {real.min():.2f}-{real.max():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
