"""The open-world protocol on renders: magnitudes scaled by each drive's own mdb, two effects at once,
effects outside the catalogue (``make validate-open-world``, ``configs/open_world.yaml``).

A round runs in three phases, each written down before the next starts:

1. **Controls.** ``controls_per_drive`` clean renders of every drive (one preset, one route seed per
   drive: :func:`rspose.render.generate.generate`'s ``route_seed``; each control its own noise seed),
   through the pipeline and the diagnosis.
2. **Reference sizes and the plan** (``plan.csv``, before any effect trial runs). Per drive and
   effect, its *size*: the median over the drive's controls of the effect's mdb ``value`` (for a
   vector the mdb along its least-determined direction, so no direction hides a larger bias), or,
   for an effect with no analytic mdb, its published detection floor (``floors``). A trial's
   magnitude ``M`` is log-uniform in ``[low_multiple x size, max(high_multiple x size,
   realistic_max)]``, capped so that no parameter exceeds ``bound_fraction`` of the diagnosis's
   search bound (twice the catalogue's realistic maximum: a fit there is never named); an effect whose
   lower end exceeds the cap is not drawn on that drive. The vector's direction is the renderer's
   (seeded by the trial's seed; :func:`.protocol.true_theta`), the sign of a signed scalar random.
   Trials: ``singles`` (the effects in turn, shuffled), ``pairs`` (two effects whose fits correlate by
   less than ``pair_correlation_limit`` on every control of the drive: pairs the drive can tell apart;
   their lower end ``pair_low_multiple`` times the size when given),
   and ``out_of_catalogue`` trials (:data:`rspose.render.effects.OUT_OF_CATALOGUE` in turn, uniform in
   ``out_of_catalogue_ranges``), spread over the drives in turn.
3. **Effect trials**, each under a neutral name (``ow<8 hex>``), then scored (:func:`score_trial`).

Scoring (the issue's targets): controls name nothing; a single effect at ``>= named_at_mdb_multiple``
times its size is named; a pair has both named, each within ``change_tolerance`` of its truth (the
norm of the vector difference over the truth's norm); an out-of-catalogue trial is ``unexplained`` or
``none``, and *confidently* catalogued when a named effect explains ``>= confident_share`` of the gap
(its ``explained`` in ``report["effects"]``; a named entry's own ``explained`` is its share of the
joint model's gain, 1 for an effect named alone).
``where`` is scored against the written-down physics expectation (:data:`.scoring.EXPECTED_WHERE`,
:data:`EXPECTED_WHERE_OUT`; a pair expects the earlier of its two stages) and, for catalogue
effects, against the where oracle (the twin with the true effects).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import config as C
from ..diagnosis.registry import CATALOGUE
from ..render.effects import OUT_OF_CATALOGUE
from . import REPO_ROOT
from .protocol import SIGNED, load_floors, true_theta
from .scoring import EXPECTED_WHERE

STAGE_ORDER = ("map", "match", "localize", "refinement", "ground_truth")

# Written before round 1 ran, with the reasons:
# * nonlinear line timing: a wrong time per scanline shared by every frame, like a readout error,
#   which showed first at the ground truth in every closed-world round (the views of a point at
#   similar rows share the error and the map absorbs it): "ground_truth";
# * moving cars: features on a car are triangulated from map frames in which the car was elsewhere
#   (or not at all) and matched from query frames where it has moved: more outlier matches, a lower
#   inlier ratio: "match".
EXPECTED_WHERE_OUT = {"nonlinear_line_timing": "ground_truth", "moving_cars": "match"}
# Where the unexplained residual should live (report["residual_location"]), written before any
# out-of-catalogue trial was scored: a line timing bent as r (1 - r) is off most in the middle of the
# readout, so the scanline partition points at a band within [0.25, 0.75]; the cars drive in the
# oncoming lane, left of the camera, so the image partition points at a left or centre region, or
# the frame partition at a frame (they pass in a few frames).
EXPECTED_LOCATION = {"nonlinear_line_timing": "a scanline band within [0.25, 0.75]",
                     "moving_cars": "a left or centre image region, or a frame"}
MULTIPLE_BANDS = ((0.0, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, float("inf")))


def location_ok(name: str, pointers: dict) -> bool:
    """Whether ``pointers`` ({partition: bin or None}) point where :data:`EXPECTED_LOCATION` says."""
    if name == "nonlinear_line_timing":
        b = pointers.get("scanline")
        return b is not None and 0.25 <= float(b.split("-")[0]) and float(b.split("-")[1]) <= 0.75
    if name == "moving_cars":
        r = pointers.get("region")
        return (r is not None and r.split()[1] in ("left", "centre")) or pointers.get("frame") is not None
    return False


def _pointers(loc: dict | None, reread: bool) -> dict:
    """{partition: pointed bin or None} of a report's residual location, as saved or re-read with the
    current rule (:func:`rspose.diagnosis.residual_location.locate`)."""
    from ..diagnosis.residual_location import locate

    if not loc or not loc.get("partitions"):
        return {}
    if reread:
        loc = locate({k: v["bins"] for k, v in loc["partitions"].items()}, loc["excess_ratio"])
    return {k: (v["pointer"] or {}).get("bin") for k, v in loc["partitions"].items()}


@dataclass
class OpenWorldProtocol:
    """``configs/open_world.yaml`` (module docstring)."""
    seed: int = 1
    preset: str = "diag_long"
    route_seeds: list[int] = field(default_factory=list)
    controls_per_drive: int = 2
    singles: int = 12
    pairs: int = 12
    out_of_catalogue: int = 6
    effects: list[str] = field(default_factory=list)
    realistic_max: dict[str, float] = field(default_factory=dict)
    floors: str = ""
    out_of_catalogue_ranges: dict[str, list[float]] = field(default_factory=dict)
    low_multiple: float = 0.5
    pair_low_multiple: float | None = None   # a pair's lower end (None: low_multiple, as in round 1)
    high_multiple: float = 4.0
    bound_fraction: float = 0.8
    pair_correlation_limit: float = 0.7
    named_at_mdb_multiple: float = 2.0
    change_tolerance: float = 0.25
    confident_share: float = 0.5


def load_protocol(path: str | Path) -> OpenWorldProtocol:
    """The protocol at ``path``, checked (unknown keys, effects, missing maxima are one-line errors)."""
    p = C.load(OpenWorldProtocol, path)
    for e in p.effects:
        if e not in CATALOGUE or CATALOGUE[e].kind == "discrete":
            raise C.ConfigError(f"{path}: effect {e!r} is not a catalogued effect with a magnitude")
        if e not in p.realistic_max:
            raise C.ConfigError(f"{path}: effect {e!r} has no realistic_max")
    for e in p.out_of_catalogue_ranges:
        if e not in OUT_OF_CATALOGUE:
            raise C.ConfigError(f"{path}: {e!r} is not an out-of-catalogue effect {OUT_OF_CATALOGUE}")
    if p.out_of_catalogue and not p.out_of_catalogue_ranges:
        raise C.ConfigError(f"{path}: out_of_catalogue trials need out_of_catalogue_ranges")
    if not p.route_seeds:
        raise C.ConfigError(f"{path}: route_seeds is empty")
    if (p.singles or p.pairs) and not p.effects:
        raise C.ConfigError(f"{path}: singles and pairs need effects")
    return p


@dataclass
class Trial:
    """One trial: its neutral ``tag``, drive (route seed), noise seed, kind (control, single, pair,
    out_of_catalogue) and effects ``{name: renderer magnitude}``, with each effect's size and
    multiple of it (NaN for out-of-catalogue effects)."""
    index: int
    tag: str
    kind: str
    route_seed: int
    seed: int
    effects: dict[str, float] = field(default_factory=dict)
    sizes: dict[str, float] = field(default_factory=dict)
    multiples: dict[str, float] = field(default_factory=dict)

    def to_row(self) -> dict:
        return {"index": self.index, "tag": self.tag, "kind": self.kind, "route_seed": self.route_seed,
                "seed": self.seed, "effects": json.dumps(self.effects), "sizes": json.dumps(self.sizes),
                "multiples": json.dumps(self.multiples)}

    @classmethod
    def from_row(cls, r: dict) -> "Trial":
        return cls(int(r["index"]), str(r["tag"]), str(r["kind"]), int(r["route_seed"]), int(r["seed"]),
                   json.loads(r["effects"]), json.loads(r["sizes"]), json.loads(r["multiples"]))


def neutral_tag(seed: int, index: int) -> str:
    return "ow" + hashlib.sha1(f"open-world/{seed}/{index}".encode()).hexdigest()[:8]


def control_trials(p: OpenWorldProtocol) -> list[Trial]:
    """Phase 1: ``controls_per_drive`` controls per route seed."""
    out = []
    for rs in p.route_seeds:
        for _ in range(p.controls_per_drive):
            i = len(out)
            out.append(Trial(i, neutral_tag(p.seed, i), "control", int(rs), p.seed * 1000 + i))
    return out


# ------------------------------------------------------------------ phase 2: sizes and the plan
def effect_size(report: dict, name: str) -> float:
    """The effect's mdb ``value`` in a report (NaN when it has none)."""
    e = next((x for x in report["effects"] if x["name"] == name), None)
    v = ((e or {}).get("mdb") or {}).get("value")
    return float(v) if v is not None else float("nan")


def drive_sizes(p: OpenWorldProtocol, controls: list[tuple[Trial, dict]]) -> dict[int, dict]:
    """Per route seed: ``{"size": {effect: size}, "source": {effect: "mdb" | "floor"}, "corr":
    {(a, b): max |fit correlation| over the drive's controls}}`` (module docstring)."""
    floors = {}
    if p.floors:
        fl = load_floors(REPO_ROOT / p.floors)
        floors = {e: float(f) for e, f in zip(fl.effect, fl.detection_floor) if np.isfinite(f)}
    out = {}
    for rs in p.route_seeds:
        reps = [r for t, r in controls if t.route_seed == rs and "error" not in r]
        size, source = {}, {}
        for e in p.effects:
            v = np.array([effect_size(r, e) for r in reps], float)
            med = float(np.median(np.where(np.isfinite(v), v, np.inf))) if len(v) else np.inf
            if np.isfinite(med):          # a control without an mdb counts as one that sees nothing
                size[e], source[e] = med, "mdb"
            elif e in floors:
                size[e], source[e] = floors[e], "floor"
        corr = {}
        for a in p.effects:
            for b in p.effects:
                if a < b:
                    vals = [((r.get("fit_correlations") or {}).get(a) or {}).get(b) for r in reps]
                    vals = [abs(float(x)) for x in vals if x is not None]
                    corr[(a, b)] = max(vals) if vals else float("nan")
        out[rs] = {"size": size, "source": source, "corr": corr}
    return out


def magnitude_range(p: OpenWorldProtocol, name: str, size: float, seed: int,
                    low_multiple: float | None = None) -> tuple[float, float] | None:
    """``(lo, hi)`` of the log-uniform draw of ``name`` at ``size`` for the trial ``seed`` (its vector
    direction caps ``hi``; ``low_multiple`` defaults to the protocol's), or None when ``lo`` exceeds
    the cap."""
    bound = 2.0 * abs(CATALOGUE[name].realistic_range[1])
    u = true_theta(name, 1.0, seed) if CATALOGUE[name].n_params > 1 else np.ones(1)
    cap = p.bound_fraction * bound / float(np.max(np.abs(u)))
    lo = (p.low_multiple if low_multiple is None else low_multiple) * size
    hi = min(max(p.high_multiple * size, float(p.realistic_max[name])), cap)
    return (lo, hi) if np.isfinite(lo) and 0 < lo < hi else None


def draw_effect(p: OpenWorldProtocol, name: str, size: float, seed: int, rng,
                low_multiple: float | None = None) -> float | None:
    r = magnitude_range(p, name, size, seed, low_multiple)
    if r is None:
        return None
    m = float(np.exp(rng.uniform(np.log(r[0]), np.log(r[1]))))
    return -m if name in SIGNED and rng.random() < 0.5 else m


def plan_trials(p: OpenWorldProtocol, sizes: dict[int, dict], start: int) -> tuple[list[Trial], list[dict]]:
    """Phase 2: the effect trials (indices from ``start``) and the effects not drawable per drive."""
    rng = np.random.default_rng([p.seed, 2])
    trials: list[Trial] = []
    skipped: list[dict] = []
    drives = list(p.route_seeds)

    def new(kind: str, k: int) -> Trial:
        i = start + len(trials)
        return Trial(i, neutral_tag(p.seed, i), kind, int(drives[k % len(drives)]), p.seed * 1000 + i)

    def add(t: Trial, names: list[str]) -> bool:
        sz = sizes[t.route_seed]["size"]
        low = p.pair_low_multiple if t.kind == "pair" else None
        vals = {n: draw_effect(p, n, sz.get(n, np.nan), t.seed, rng, low) for n in names}
        if any(v is None for v in vals.values()):
            for n in (n for n, v in vals.items() if v is None):
                skipped.append({"route_seed": t.route_seed, "seed": t.seed, "effect": n, "size": sz.get(n),
                                "why": "no size (no mdb, no published floor)" if not np.isfinite(sz.get(n, np.nan))
                                else f"{low or p.low_multiple} x size above {p.bound_fraction} of the search bound "
                                     "along this seed's direction"})
            return False
        t.effects = vals
        t.sizes = {n: sz[n] for n in names}
        t.multiples = {n: abs(vals[n]) / sz[n] for n in names}
        trials.append(t)
        return True

    order = list(rng.permutation(p.effects))
    k, tries = 0, 0
    while sum(t.kind == "single" for t in trials) < p.singles and tries < 50 * p.singles:
        e = order[tries % len(order)]
        tries += 1
        if add(new("single", k), [e]):
            k += 1
    k, tries = 0, 0
    while sum(t.kind == "pair" for t in trials) < p.pairs and tries < 200 * max(p.pairs, 1):
        tries += 1
        rs = drives[k % len(drives)]
        ok = [(a, b) for (a, b), c in sizes[rs]["corr"].items()
              if np.isfinite(c) and c < p.pair_correlation_limit
              and a in sizes[rs]["size"] and b in sizes[rs]["size"]]
        if not ok:
            k += 1
            continue
        a, b = ok[int(rng.integers(len(ok)))]
        if add(new("pair", k), [a, b]):
            k += 1
    for kind, want in (("single", p.singles), ("pair", p.pairs)):
        got = sum(t.kind == kind for t in trials)
        if got < want:
            print(f"[validate-open-world] only {got} of {want} {kind} trials could be drawn (skipped.csv says why)")
    names = sorted(p.out_of_catalogue_ranges)
    for j in range(p.out_of_catalogue):
        t = new("out_of_catalogue", j)
        n = names[j % len(names)]
        lo, hi = p.out_of_catalogue_ranges[n]
        v = float(rng.integers(int(lo), int(hi) + 1)) if n == "moving_cars" else \
            float(rng.uniform(lo, hi)) * (1 if rng.random() < 0.5 else -1)
        t.effects, t.sizes, t.multiples = {n: v}, {n: float("nan")}, {n: float("nan")}
        trials.append(t)
    return trials, skipped


# ------------------------------------------------------------------ phase 3: running and scoring
def render_trial(p: OpenWorldProtocol, t: Trial, work: Path) -> Path:
    """Render ``work/datasets/<tag>`` (resumable; the preset renamed to the neutral tag)."""
    from .trials import render_dataset

    return render_dataset(p.preset, t.tag, t.seed, work / "datasets", effects=t.effects, route_seed=t.route_seed)


def truth_theta(name: str, value: float, seed: int) -> np.ndarray:
    return np.atleast_1d(true_theta(name, value, seed)) if name in CATALOGUE else np.array([float(value)])


def run_trial(p: OpenWorldProtocol, t: Trial, cfg: dict, work: str) -> tuple[int, dict]:
    """Render, run the pipeline, diagnose and (for catalogue effects) run the where oracle of ``t``;
    ``(index, {"report", "oracle"})`` or ``{"error": ...}`` (a failed trial does not end the round)."""
    from ..diagnosis.diagnose import diagnose_run
    from ..diagnosis.oracle import where_oracle_of
    from .trials import trial_run

    w = Path(work)
    try:
        ds = render_trial(p, t, w)
        run, map_cfg = trial_run(ds, w)
        d = diagnose_run(run, cfg, map_cfg=map_cfg)
        oracle = None
        if t.effects and all(n in CATALOGUE for n in t.effects):
            oracle = where_oracle_of({n: truth_theta(n, v, t.seed) for n, v in t.effects.items()}, run, cfg,
                                     map_cfg, d.twin_samples)
        return t.index, {"report": d.report, "oracle": oracle}
    except Exception as exc:      # one trial's failure is recorded, not the round's end
        return t.index, {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}


def expected_where(names: list[str]) -> str | None:
    stages = [EXPECTED_WHERE.get(n) or EXPECTED_WHERE_OUT.get(n) for n in names]
    stages = [s for s in stages if s]
    return min(stages, key=STAGE_ORDER.index) if stages else None


def score_trial(p: OpenWorldProtocol, t: Trial, result: dict) -> dict:
    """One row per trial (module docstring)."""
    from .semi_real import named_value

    row = {**t.to_row()}
    if "error" in result:
        return {**row, "error": result["error"]}
    rep = result["report"]
    named = rep.get("named") or []
    names = [x["name"] for x in named]
    truths = list(t.effects)
    cat = [n for n in truths if n in CATALOGUE]
    row.update(verdict=rep["verdict"], named=";".join(names), ambiguous=";".join(rep.get("ambiguous") or []),
               where=rep["where"], n_spurious=sum(n not in cat for n in names),
               residual_location=(rep.get("residual_location") or {}).get("summary"),
               runtime_s=rep.get("runtime_s"))
    for reread in (False, True):
        ptr = _pointers(rep.get("residual_location"), reread)
        row["pointers" + ("_reread" if reread else "")] = ";".join(f"{k}={v}" for k, v in ptr.items() if v)
        if t.kind == "out_of_catalogue":
            row["location_ok" + ("_reread" if reread else "")] = location_ok(truths[0], ptr)
    w_exp = expected_where(truths)
    row.update(where_expected=w_exp, where_ok=(rep["where"] == w_exp) if truths else None)
    w_or = (result.get("oracle") or {}).get("where")
    row.update(where_oracle=w_or, where_oracle_ok=(rep["where"] == w_or) if w_or else None)
    if t.kind == "control":
        row["ok"] = not names
        return row
    if t.kind == "out_of_catalogue":
        gap_share = {e["name"]: float(e.get("explained") or 0.0) for e in rep["effects"]}
        confident = [x["name"] for x in named if gap_share.get(x["name"], 0.0) >= p.confident_share]
        row.update(ok=rep["verdict"] in ("none", "unexplained"), confident_catalogued=bool(confident),
                   confident_names=";".join(confident))
        return row
    per = []
    for k, n in enumerate(truths):
        x = next((x for x in named if x["name"] == n), None)
        th = truth_theta(n, t.effects[n], t.seed)
        v = named_value(x) if x is not None else None
        err = float(np.linalg.norm(v - th) / np.linalg.norm(th)) if v is not None and v.shape == th.shape \
            else float("nan")
        at2 = t.multiples[n] >= p.named_at_mdb_multiple
        row.update({f"effect{k + 1}": n, f"multiple{k + 1}": t.multiples[n], f"at_2x{k + 1}": at2,
                    f"named{k + 1}": x is not None, f"rel_error{k + 1}": err,
                    f"within{k + 1}": bool(x is not None and err <= p.change_tolerance)})
        per.append((x is not None, at2, bool(x is not None and err <= p.change_tolerance)))
    row["all_named"] = all(a for a, _, _ in per)
    row["all_at_2x"] = all(b for _, b, _ in per)
    row["all_within"] = all(c for _, _, c in per)
    row["ok"] = row["all_named"] if row["all_at_2x"] else None
    return row


def summarise(p: OpenWorldProtocol, rows: list[dict]) -> list[dict]:
    """The targets' counts: ``[{target, n, hits, rate, goal}]``."""
    import pandas as pd

    df = pd.DataFrame([r for r in rows if not isinstance(r.get("error"), str)])
    out = []

    def put(target, sel, hit, goal):
        n = int(sel.sum()) if len(df) else 0
        h = int((sel & hit).sum()) if len(df) else 0
        out.append({"target": target, "n": n, "hits": h, "rate": h / n if n else float("nan"), "goal": goal})

    failed = sum(isinstance(r.get("error"), str) for r in rows)
    out.append({"target": "trials failed (not scored)", "n": len(rows), "hits": failed,
                "rate": failed / len(rows) if rows else float("nan"), "goal": "0"})
    if not len(df):
        return out
    kind = df["kind"]
    true = lambda c: df[c].fillna(False).astype(bool) if c in df else pd.Series(False, index=df.index)  # noqa: E731
    put("controls named nothing", kind == "control", true("ok"), ">= 90 %")
    put("singles at >= 2x size named", (kind == "single") & true("all_at_2x"), true("all_named"), ">= 90 %")
    put("singles at >= 2x size within 25 %", (kind == "single") & true("all_at_2x"), true("all_within"), "(reported)")
    put("singles below 2x size named", (kind == "single") & ~true("all_at_2x"), true("all_named"), "(reported)")
    put("pairs at >= 2x size: both named", (kind == "pair") & true("all_at_2x"), true("all_named"), ">= 80 %")
    put("pairs at >= 2x size: both within 25 %", (kind == "pair") & true("all_at_2x"), true("all_within"), ">= 80 %")
    put("pairs, all: both named", kind == "pair", true("all_named"), "(reported)")
    put("out of catalogue: unexplained or none", kind == "out_of_catalogue", true("ok"), ">= 80 %")
    put("out of catalogue: confident catalogued name", kind == "out_of_catalogue", true("confident_catalogued"),
        "<= 10 %")
    put("out of catalogue: residual located as expected", kind == "out_of_catalogue", true("location_ok"),
        "(reported)")
    put("out of catalogue: located as expected, re-read rule", kind == "out_of_catalogue", true("location_ok_reread"),
        "(reported)")
    has_ptr = df["pointers"].fillna("").astype(str) != "" if "pointers" in df else pd.Series(False, index=df.index)
    put("controls: residual pointed somewhere", kind == "control", has_ptr, "(reported)")
    has_ptr = df["pointers_reread"].fillna("").astype(str) != "" if "pointers_reread" in df else \
        pd.Series(False, index=df.index)
    put("controls: pointed somewhere, re-read rule", kind == "control", has_ptr, "(reported)")
    # the mdb on renders: each effect of a single or a pair, named or not, by its multiple of the size
    comp = []
    for r in rows:
        for k in (1, 2):
            if r.get(f"effect{k}") is not None and r.get("kind") in ("single", "pair"):
                comp.append((r["kind"], float(r[f"multiple{k}"]), bool(r[f"named{k}"])))
    for lo, hi in MULTIPLE_BANDS:
        sel = [c for c in comp if lo <= c[1] < hi]
        h = sum(c[2] for c in sel)
        out.append({"target": f"effects at {lo:g}-{hi:g}x size named (singles and pairs)", "n": len(sel), "hits": h,
                    "rate": h / len(sel) if sel else float("nan"),
                    "goal": "<= 30 % at 0.5x; >= 90 % at >= 2x" if lo in (0.0, 2.0) else "(reported)"})
    has = df["where_ok"].notna() if "where_ok" in df else pd.Series(False, index=df.index)
    put("where = physics expectation", has, true("where_ok"), "(reported)")
    has = df["where_oracle_ok"].notna() if "where_oracle_ok" in df else pd.Series(False, index=df.index)
    put("where = oracle", has, true("where_oracle_ok"), "(reported)")
    return out


def run_round(protocol_path: Path, work: Path, out: Path, jobs: int = 1, plan_only: bool = False) -> list[dict]:
    """Phases 1-3 (module docstring): saved results (``out/reports/<tag>.json``, ignored by git) are
    not rerun; ``controls.csv`` (sizes), ``plan.csv``, ``skipped.csv``, ``trials.csv`` and
    ``summary.csv`` in ``out``. ``plan_only``: stop after writing the plan."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    import pandas as pd
    from tqdm import tqdm

    from .trials import diagnosis_config, jsonable

    p = load_protocol(protocol_path)
    cfg = diagnosis_config()
    out.mkdir(parents=True, exist_ok=True)
    saved = out / "reports"
    saved.mkdir(exist_ok=True)
    t0 = time.perf_counter()

    def run_all(trials: list[Trial], desc: str) -> None:
        todo = []
        for t in trials:
            f = saved / f"{t.tag}.json"
            if f.exists():
                old = json.loads(f.read_text())
                if {k: str(v) for k, v in old["trial"].items()} != {k: str(v) for k, v in t.to_row().items()}:
                    raise C.ConfigError(f"{f}: saved for another trial than the protocol's {t.tag}; "
                                        "use another --out for a changed protocol")
                if "error" not in old:
                    continue
            todo.append(t)

        def keep(index: int, res: dict) -> None:
            t = next(x for x in trials if x.index == index)
            (saved / f"{t.tag}.json").write_text(json.dumps({"trial": t.to_row(), **res}, default=jsonable))

        if jobs > 1 and len(todo) > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futs = [pool.submit(run_trial, p, t, cfg, str(work)) for t in todo]
                for fut in tqdm(as_completed(futs), total=len(futs), desc=desc):
                    keep(*fut.result())
        else:
            for t in tqdm(todo, desc=desc):
                keep(*run_trial(p, t, cfg, str(work)))

    def load(t: Trial) -> dict | None:
        f = saved / f"{t.tag}.json"
        return json.loads(f.read_text()) if f.exists() else None

    controls = control_trials(p)
    run_all(controls, "open-world controls")
    ctrl = [(t, (load(t) or {}).get("report") or {"error": "missing"}) for t in controls]
    sizes = drive_sizes(p, ctrl)
    pd.DataFrame([{"route_seed": rs, "effect": e, "size": s["size"].get(e), "source": s["source"].get(e)}
                  for rs, s in sizes.items() for e in p.effects]).to_csv(out / "controls.csv", index=False)
    plan_file = out / "plan.csv"
    if plan_file.exists():      # the plan is written once, before any effect trial: a rerun reads it
        trials = [Trial.from_row(r) for r in pd.read_csv(plan_file).to_dict("records") if r["kind"] != "control"]
    else:
        trials, skipped = plan_trials(p, sizes, len(controls))
        pd.DataFrame([t.to_row() for t in controls + trials]).to_csv(plan_file, index=False)
        pd.DataFrame(skipped).to_csv(out / "skipped.csv", index=False)
    print(pd.read_csv(plan_file)[["index", "tag", "kind", "route_seed", "effects", "multiples"]].to_string(index=False))
    if plan_only:
        return []
    run_all(trials, "open-world trials")
    rows = []
    for t in controls + trials:
        res = load(t)
        if res is not None:
            rows.append(score_trial(p, t, res))
    pd.DataFrame(rows).to_csv(out / "trials.csv", index=False)
    summary = summarise(p, rows)
    pd.DataFrame(summary).to_csv(out / "summary.csv", index=False)
    print(pd.DataFrame(summary).to_string(index=False))
    print(f"[validate-open-world] {len(rows)} trials scored in {time.perf_counter() - t0:.0f} s -> {out}")
    return rows
