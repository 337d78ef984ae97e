#!/usr/bin/env python
"""Render a Streetview-like rolling-shutter dataset (rspose-dataset/1) from a preset.

    python scripts/make_dataset.py --preset tiny --out data/tiny
    python scripts/make_dataset.py --preset a --out data/a --effect angular_velocity=0.5 \\
        --effect ins_noise=0.1 --truth-out data/a.truth.npz

The dataset folder declares only nominal values; --truth-out writes the true
ones (effects, true calibration, true per-scanline trajectory) to a file that
must lie outside the folder. Same seed -> same bytes. An interrupted run
resumes when rerun with the same arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rspose.render.effects import CATALOGUE, EffectError, parse_effects  # noqa: E402
from rspose.render.generate import PresetError, generate, load_preset  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    cat = "\n".join(f"  {e.name:<20} {e.unit:<12} {e.summary}" for e in CATALOGUE.values())
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"effects (NAME=MAGNITUDE, all off unless given; details in rspose/render/effects.py):\n{cat}")
    p.add_argument("--preset", required=True, help="preset name in configs/presets (tiny, default, a-e) or a YAML path")
    p.add_argument("--out", required=True, help="dataset folder to write")
    p.add_argument("--seed", type=int, default=None, help="override the preset's seed")
    p.add_argument("--route-seed", type=int, default=None,
                   help="take the street and the drive from this seed, the effects and noise from --seed "
                        "(two route seeds, one seed: two recordings of one rig)")
    p.add_argument("--effect", action="append", default=[], metavar="NAME=MAGNITUDE", help="inject an effect (repeatable)")
    p.add_argument("--truth-out", default=None, help="write the true values here (.npz, outside the dataset folder)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: the preset's, 2)")
    p.add_argument("--frames", type=int, default=None, help="override the number of frames")
    p.add_argument("--force", action="store_true", help="overwrite a folder made with another configuration")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    try:
        preset = load_preset(a.preset)
        if a.frames is not None:
            preset.frames = a.frames
        effects = parse_effects(a.effect)
    except (PresetError, EffectError) as exc:
        p.error(str(exc))
    t = time.perf_counter()
    try:
        out = generate(preset, a.out, seed=a.seed, effects=effects, truth_out=a.truth_out, workers=a.workers,
                       force=a.force, progress=not a.no_progress, route_seed=a.route_seed)
    except (FileExistsError, ValueError) as exc:
        print(f"make_dataset: error: {exc}", file=sys.stderr)
        return 2
    print(f"[make_dataset] wrote {out} in {time.perf_counter() - t:.1f} s"
          + (f"; truth in {a.truth_out}" if a.truth_out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
