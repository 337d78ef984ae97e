"""Per query frame: its matches and those the ground truth explains; the share any estimator could localise.

    python scripts/match_ceiling.py <dataset> <build>/<name>/match [--out F.csv]

A frame with fewer true matches than the localiser's ``min_inliers`` cannot be localised correctly
from its matches (rspose.match_truth). Threshold and ``min_inliers`` are the pipeline's.
"""

from __future__ import annotations

import argparse

from rspose.dataset import load_dataset
from rspose.match_truth import true_match_counts
from rspose.stages.config import load_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("dataset")
    ap.add_argument("match_dir")
    ap.add_argument("--config", default=None, help="pipeline configuration (default configs/pipeline.yaml)")
    ap.add_argument("--out", help="write the per-frame table here (CSV)")
    args = ap.parse_args()
    lc = load_config(args.config).localize
    opts = lc.options()
    t = true_match_counts(load_dataset(args.dataset), args.match_dir, opts.threshold_px, opts.min_inliers)
    bad = t[~t.localisable]
    print(f"{int(t.localisable.sum())} of {len(t)} query frames have >= {opts.min_inliers} matches the truth "
          f"explains within {opts.threshold_px:g} px ({t.localisable.mean():.1%}); the others "
          f"({len(bad)}): " + ", ".join(f"{f} ({nt}/{n})" for f, nt, n in zip(bad.frame_id, bad.n_true, bad.n_matches)))
    if args.out:
        t.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
