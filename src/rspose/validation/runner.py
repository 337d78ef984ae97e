"""A validation round: the planned trials run (in order, or rendered ones in parallel processes),
each scored and saved, and the round's outputs written."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..diagnosis.registry import CATALOGUE
from .protocol import RANGES, draw_magnitude, load_floors, load_protocol, protocol_plan
from .reporting import write_outputs
from .scoring import score
from .trials import rendered_trial, save_trial, synthetic_trial


@dataclass
class Trial:
    """One planned trial: its drive (renderer preset), effect (None: a control), drawn value, seed,
    and whether it was drawn in [2 x floor, max]."""
    preset: str
    name: str | None
    value: object
    seed: int
    at_2x_floor: bool


def protocol_trials(protocol_path: str | Path, effects: list[str], trials: int, control: bool,
                    out: Path | None) -> list[tuple]:
    """The plan of the protocol at ``protocol_path`` as ``(preset, effect, floor, at_2x_floor)``;
    prints the placement and, unless ``out`` is None (a dry run), writes it as ``protocol.csv``."""
    plan, placement = protocol_plan(load_protocol(protocol_path), effects, trials, control)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        placement.to_csv(out / "protocol.csv", index=False)
    print(placement.to_string(index=False))
    skipped = placement[placement.drive.isna()].effect.tolist()
    if skipped:
        print(f"[validate-diagnosis] validatable on no drive (2 x floor above the realistic maximum): {skipped}")
    return [(preset, name, floor, name is not None) for preset, name, floor in plan]


def preset_trials(preset: str, effects: list[str], trials: int, control: bool,
                  floors_csv: str | None) -> list[tuple]:
    """The plan of a round on one preset: magnitudes uniform in the realistic ranges, or in
    [2 x floor, max] with a floors file (effects whose 2 x floor exceeds the maximum are skipped)."""
    floors = {}
    if floors_csv:
        fl = load_floors(Path(floors_csv))
        floors = {e: float(f) for e, f in zip(fl.effect, fl.detection_floor) if CATALOGUE[e].kind != "discrete"}
        skipped = [e for e in effects if e in floors and 2 * floors[e] > RANGES[e][1]]
        if skipped:
            print(f"[validate-diagnosis] not validatable (2 x floor above the realistic maximum): {skipped}")
        effects = [e for e in effects if e not in skipped]
    return [(preset, None, None, False)] * (trials if control else 0) + \
        [(preset, e, floors.get(e), bool(floors_csv)) for e in effects for _ in range(trials)]


def draw_trials(plan: list[tuple], seed: int) -> list[Trial]:
    """Magnitudes and seeds drawn up front, in plan order: the same trials whatever the parallelism."""
    rng = np.random.default_rng(seed)
    out = []
    for k, (preset, name, floor, at2) in enumerate(plan):
        value = draw_magnitude(name, rng, {name: floor}) if name else None
        out.append(Trial(preset, name, value, seed * 1000 + k, at2))
    return out


def print_plan(trials: list[Trial]) -> None:
    """One line per planned trial: seed, drive, effect, magnitude."""
    for t in trials:
        mag = float(np.linalg.norm(t.value)) if isinstance(t.value, list) else t.value
        print(f"seed {t.seed:6d}  drive {t.preset:10s}  {t.name or 'control':20s}  "
              f"{'' if mag is None else f'{mag:.4g}'}{'  [2 x floor, max]' if t.at_2x_floor else ''}")


def run_round(trials: list[Trial], mode: str, cfg: dict, work: Path, out: Path, jobs: int = 1,
              synthetic_seed: int = 1) -> pd.DataFrame:
    """Run, score and save every trial (``mode`` synthetic or rendered; rendered trials in ``jobs``
    processes), write the round's outputs to ``out``; the scored trials."""
    from tqdm import tqdm

    base = None
    if mode == "synthetic":
        from ..diagnosis.synthetic import make_synthetic_run

        base = make_synthetic_run(work / "synthetic", seed=synthetic_seed, noise_px=cfg["nominal_noise_px"])
    rows = []
    t0 = time.perf_counter()

    def finish(t: Trial, result) -> None:
        rep, oracle = result
        row = score(rep, t.name, t.value, oracle)
        row.update(seed=t.seed, at_2x_floor=t.at_2x_floor, drive=t.preset)  # at_2x_floor: drawn in [2 x floor, max]
        rows.append(row)
        save_trial(out, t.name, t.value, t.seed, t.at_2x_floor, rep, oracle, t.preset)

    if jobs > 1 and mode == "rendered":
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(rendered_trial, t.preset, t.name, t.value, t.seed, cfg, work): t for t in trials}
            for fut in tqdm(as_completed(futures), total=len(futures), desc="validation trials"):
                finish(futures[fut], fut.result())
        rows.sort(key=lambda r: r["seed"])
    else:
        for t in tqdm(trials, desc="validation trials"):
            result = synthetic_trial(base, t.name, t.value, t.seed, cfg) if mode == "synthetic" else \
                rendered_trial(t.preset, t.name, t.value, t.seed, cfg, work)
            finish(t, result)
    df = pd.DataFrame(rows)
    write_outputs(df, out)
    print(f"[validate-diagnosis] {len(df)} trials in {time.perf_counter() - t0:.0f} s ({mode}) -> {out}")
    return df
