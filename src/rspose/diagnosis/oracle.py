"""The stage where a *known* effect first shows: the reference that scores the diagnosis's ``where``.

For validation only: it takes the truth (effect name and parameter vector) as
an argument, which the diagnosis itself never sees. With the effect added to
the twin at its true value, the twin is run with the same random numbers as
the nominal twin (:func:`.twin.run_twin`, common seed), so the two runs
differ by the effect alone; the stage statistics of that effect twin are
compared with the nominal twins exactly as the diagnosis compares the real
run (:func:`.diagnose.stage_gaps`, same floors, same ``z_threshold``), and
the first stage whose ``z_worse`` reaches the threshold is where the effect,
at this magnitude and on this dataset, first appears. ``None`` when no
stage reaches it: the effect is then invisible to every stage statistic
and no ``where`` can be right or wrong.

This replaces a fixed expected stage per effect, which assumes a stage
regardless of magnitude and dataset (and was wrong for two effects: docs/diagnosis_validation.md).
"""

from __future__ import annotations

import numpy as np

from .config import as_config
from .where import first_gap_stage, stage_gaps, z_worse
from .effects import nominal_twin_with_params
from .registry import CATALOGUE
from .rundata import RunData
from .stats import frame_table_twin, samples
from .twin_run import run_twin


def where_oracle(run: RunData, effect: str, theta, cfg: dict | None = None, map_cfg: dict | None = None,
                 twin_samples: list | None = None) -> dict:
    """``{"where": stage | None, "z_worse": {stage: z}}`` for ``effect`` at parameters ``theta``.

    ``twin_samples``: the nominal twins' samples of a diagnosis of the same run and config
    (:attr:`.diagnose.Diagnosis.twin_samples`), which are then not run again."""
    return where_oracle_of({effect: theta}, run, cfg, map_cfg, twin_samples)


def where_oracle_of(thetas: dict, run: RunData, cfg: dict | None = None, map_cfg: dict | None = None,
                    twin_samples: list | None = None) -> dict:
    """:func:`where_oracle` of several effects at once, ``{effect: theta}``, applied to the twin in order."""
    c = as_config(cfg).as_dict()
    ds = run.dataset
    nominal = nominal_twin_with_params(ds, c)
    twin_s = twin_samples
    if twin_s is None:
        twins = [run_twin(run, nominal, seed=1000 * (k + 1), map_cfg=map_cfg) for k in range(int(c["n_twin_seeds"]))]
        twin_s = [samples(frame_table_twin(t.frames), t.map_error_px) for t in twins]
    world = nominal
    for effect, theta in thetas.items():
        world = CATALOGUE[effect].apply(world, np.atleast_1d(np.asarray(theta, float)), ds,
                                        np.random.default_rng(c["seed"] + 7))
    tw = run_twin(run, world, seed=1000, map_cfg=map_cfg)
    stages = stage_gaps(samples(frame_table_twin(tw.frames), tw.map_error_px), twin_s)
    return {"where": first_gap_stage(stages, c["z_threshold"]),
            "z_worse": {s["stage"]: z_worse(s) for s in stages}}
