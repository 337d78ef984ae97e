#!/usr/bin/env python
"""Validate the sim-to-real diagnosis on data whose effect it is not told.

For every effect of the catalogue and a no-effect control, ``--trials``
datasets are made with that effect at a random magnitude drawn uniformly in
its validation range (seeded), the pipeline and the diagnosis run on each
(the diagnosis sees only the dataset folder and the pipeline outputs), and
the answers are scored: top-1 accuracy, |magnitude error| / truth, whether
the 90 % interval covers the truth, the gap shrink on the held-out half, and
the stage named as ``where``. Outputs in ``--out`` (default
``reports/diagnosis_validation``): ``trials.csv``, ``confusion.csv`` and
``confusion.pdf``, ``summary.csv``.

``--protocol configs/validation.yaml`` (what ``make validate-diagnosis`` runs) is
the issue's validation: each effect on the first drive of the protocol on which
its published detection floor (``configs/detection_floors/<drive>.csv``, the 50 %
point of its detection curve, :mod:`rspose.diagnosis.floors`) makes it
validatable (or on the drive its ``prefer`` mapping names, where the effect is
validatable there), its magnitudes drawn in [2 x floor, max], and the controls on
every drive used; ``protocol.csv`` says which drive each effect got, and lists
the effects validatable on none. Without it, magnitudes are uniform in the
realistic ranges on ``--preset`` (the rounds that measure the floors).

Modes: ``--mode rendered`` renders small datasets with
``scripts/make_dataset.py`` (preset ``--preset``, default ``diag``) and runs
the full pipeline; ``--mode synthetic`` regenerates a render-free synthetic
run (:mod:`rspose.diagnosis.synthetic`) through the effect's forward model,
which validates the fitting and decision logic in seconds per trial.

Every trial's report is saved (``OUT/reports/trial-*.json``). ``--rescore
OUT...`` re-decides saved reports (the verdict is a pure function of the
report); ``--rediagnose OUT:WORK...`` runs the current diagnosis again on
saved trials, reusing their datasets and cached pipeline outputs in WORK.
``--floors detection_floors.csv`` draws the magnitudes in [2 x floor, max];
such trials are flagged ``at_2x_floor`` and summarised as a round of their own.

``where`` is scored two ways: against ``EXPECTED_WHERE``, one stage per effect
fixed from the physics before any trial was run, and against the *where
oracle* (:mod:`rspose.diagnosis.oracle`): the first stage at which the twin
with the trial's true effect (magnitude and, for vectors, the renderer's
seeded axis) departs from the nominal twin, run with common random numbers.
``--oracle OUT:WORK...`` adds the oracle to saved trials.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from rspose.diagnosis.registry import CATALOGUE
from rspose.validation import REPO_ROOT
from rspose.validation.rescoring import add_oracles, rediagnose, rescore
from rspose.validation.runner import draw_trials, preset_trials, print_plan, protocol_trials, run_round
from rspose.validation.trials import diagnosis_config


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["rendered", "synthetic"], default="rendered")
    ap.add_argument("--trials", type=int, default=3, help="trials per effect (default 3)")
    ap.add_argument("--effects", nargs="*", default=None,
                    help="subset of effects (default: all; with --rediagnose, 'none' selects the controls)")
    ap.add_argument("--no-control", action="store_true")
    ap.add_argument("--protocol", default=None, metavar="YAML",
                    help="the validation protocol (configs/validation.yaml, what make validate-diagnosis runs): "
                         "each effect on the first of its drives on which the published floors make it "
                         "validatable, magnitudes in [2 x floor, max], controls on every drive used")
    ap.add_argument("--preset", default="diag", help="renderer preset for --mode rendered (without --protocol)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None,
                    help="output folder (default reports/diagnosis_validation; required with --rescore and "
                         "--rediagnose, which would otherwise overwrite the published round)")
    ap.add_argument("--work", default=None, help="work folder for datasets and builds (default: a temp dir)")
    ap.add_argument("--quick", action="store_true", help="one trial for a few effects")
    ap.add_argument("--dry-run", action="store_true", help="print the planned trials (drive, effect, magnitude) and stop")
    ap.add_argument("--jobs", type=int, default=1,
                    help="rendered trials run at once, each in its own process (default 1)")
    ap.add_argument("--floors", default=None, metavar="CSV",
                    help="detection_floors.csv of an earlier validation: draw magnitudes in [2 x floor, max] "
                         "(effects whose 2 x floor exceeds the realistic maximum are skipped)")
    ap.add_argument("--rescore", nargs="+", default=None, metavar="DIR",
                    help="do not run: re-decide the saved trial reports in DIR/reports/*.json with the current "
                         "configs/diagnosis.yaml and write the outputs to --out")
    ap.add_argument("--publish-floors", default=None, metavar="DRIVE:CSV",
                    help="with --rescore: write DRIVE's measured floors as a published floors file "
                         "(e.g. diag_long:configs/detection_floors/diag_long.csv); with --effects, replace "
                         "only those effects' rows of the existing file")
    ap.add_argument("--rediagnose", nargs="+", default=None, metavar="OUT:WORK",
                    help="do not render: run the current diagnosis again on the saved trials of an earlier run "
                         "(its --out OUT and --work WORK, whose datasets and cached pipeline outputs are reused; "
                         "WORK may list several folders, comma-separated) and save the new reports to --out")
    ap.add_argument("--oracle", nargs="+", default=None, metavar="OUT:WORK",
                    help="do not run: add the where oracle to the saved trials of an earlier run that lack it "
                         "(in OUT/reports, using the datasets and cached pipeline outputs in WORK)")
    args = ap.parse_args(argv)
    if args.out is None:
        if args.rescore or args.rediagnose:
            ap.error("--rescore and --rediagnose need an explicit --out (the default, "
                     "reports/diagnosis_validation, holds the published round)")
        args.out = str(REPO_ROOT / "reports" / "diagnosis_validation")
    if args.protocol and (args.mode != "rendered" or args.floors):
        ap.error("--protocol runs rendered trials and takes its floors from the protocol")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    effects = args.effects or list(CATALOGUE)
    trials = args.trials
    if args.quick:
        effects, trials = args.effects or ["lens_distortion", "focal_error"], 1
    cfg = diagnosis_config()
    out = Path(args.out)
    if args.rescore:
        return rescore(args.rescore, cfg, out, args.publish_floors, args.effects)
    if args.rediagnose:
        return rediagnose(args.rediagnose, cfg, out, args.effects)
    if args.oracle:
        return add_oracles(args.oracle, cfg)
    if args.protocol:
        plan = protocol_trials(args.protocol, effects, trials, not args.no_control, None if args.dry_run else out)
    else:
        plan = preset_trials(args.preset, effects, trials, not args.no_control, args.floors)
    todo = draw_trials(plan, args.seed)
    if args.dry_run:
        print_plan(todo)
        return 0
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="rspose-validate-"))
    work.mkdir(parents=True, exist_ok=True)
    run_round(todo, args.mode, cfg, work, out, args.jobs, synthetic_seed=args.seed + 1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
