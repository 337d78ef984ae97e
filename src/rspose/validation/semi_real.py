"""Semi-real validation: a real dataset whose *declared* calibration is off by known amounts.

A copy of the dataset keeps its images, frames and GPS/INS (links, :mod:`rspose.dataset.derived`);
only its ``dataset.yaml`` declares other values. In the diagnosis's conventions
(:mod:`rspose.diagnosis.effects`), an injection ``d`` of an effect changes the declared values as

================  =====================================  ==============================================
effect            declared value of the copy             the effect's parameter in the copy
================  =====================================  ==============================================
focal_error       ``fx, fy -> (1 + d) fx, (1 + d) fy``     ``(1 + theta0)(1 + d) - 1``
principal_point   ``cx, cy -> cx + d_x, cy + d_y``        ``theta0 + d``
boresight         ``R -> exp([d]_x) R``, ``t`` kept        ``log(exp([d]_x) exp([theta0]_x))``
lever_arm         ``t -> t + d``                          ``theta0 + d``
ins_time_offset   ``ins.time_offset_s: o -> o - d``       ``theta0 + d``
================  =====================================  ==============================================

(``cam_from_ins = (R, t)``; ``theta0`` the original's value of the parameter; the INS rows stamped
``t + m`` for the pose of time ``t`` are read at ``t + o``, so the copy's effective offset is ``m - o``.)
The images being the same, the change of a fit between the copy and the original has no sampling
noise of the images' own (the bootstrap that corrects a fit's attenuation re-draws its replicates
per copy, :func:`raw_theta`): the round tests the diagnosis's response to a known change (bias,
attenuation, cross-talk into other effects), not its intervals.

The protocol (``configs/semi_real.yaml``, :class:`SemiRealProtocol`) lists the single-effect cases
(an effect, an axis of a vector effect, magnitudes as multiples of the original's mdb along that
axis or as values) and the two-effect cases. :func:`plan` turns it and the original's diagnosis into
copies; every copy gets a neutral name (``<dataset>-sr<8 hex>``, from the protocol's seed and the
copy's index), so nothing in what the diagnosis sees names the injection. :func:`score` compares a
copy's diagnosis with the original's.
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .. import config as C
from ..diagnosis.registry import CATALOGUE
from ..geometry import quat_to_rotmat, rotmat_to_quat, so3_exp, so3_log

EFFECTS = ("focal_error", "principal_point", "boresight", "lever_arm", "ins_time_offset")
"""The effects a declared-calibration copy can carry (the issue's list: focal length, principal
point, ``cam_from_ins`` rotation and translation, INS timestamps)."""


@dataclass
class Injection:
    """One effect of a case: ``axis`` of a vector effect (None for a scalar), and the magnitude as
    ``mdb_multiple`` times the original's mdb along that axis, or as ``value`` (the effect's unit)."""
    effect: str = ""
    axis: int | None = None
    mdb_multiple: float | None = None
    value: float | None = None


@dataclass
class Series:
    """Single-effect cases: one per magnitude, on one effect and axis."""
    effect: str = ""
    axis: int | None = None
    mdb_multiples: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)
    reason: str = ""


@dataclass
class SemiRealProtocol:
    """``configs/semi_real.yaml``: the single-effect series, the two-effect cases, the seed of the
    copies' names and the scoring limits."""
    seed: int = 0
    singles: list[Series] = field(default_factory=list)
    pairs: list[list[Injection]] = field(default_factory=list)
    trim_frames: int = 1                   # frames dropped at each end of the source (INS offsets move its range)
    change_tolerance: float = 0.25        # |fitted change - injected| <= this x |injected|
    named_at_mdb_multiple: float = 2.0     # named is scored at >= this x the original's mdb


def load_protocol(path: str | Path) -> SemiRealProtocol:
    """The protocol at ``path``, checked (unknown keys, effects or axes are one-line errors)."""
    p = C.load(SemiRealProtocol, path)
    for inj in [Injection(s.effect, s.axis) for s in p.singles] + [i for pair in p.pairs for i in pair]:
        if inj.effect not in EFFECTS:
            raise C.ConfigError(f"{path}: effect {inj.effect!r} is not one of {EFFECTS}")
        n = CATALOGUE[inj.effect].n_params
        if (n > 1) != (inj.axis is not None) or (inj.axis is not None and not 0 <= inj.axis < n):
            raise C.ConfigError(f"{path}: {inj.effect} needs axis in 0..{n - 1}" if n > 1 else
                                f"{path}: {inj.effect} is a scalar: no axis")
    for s in p.singles:
        if bool(s.mdb_multiples) == bool(s.values):
            raise C.ConfigError(f"{path}: series {s.effect}/{s.axis}: give mdb_multiples or values, not both")
    return p


# ------------------------------------------------------------------ the original's diagnosis
def effect_entry(report: dict, name: str) -> dict:
    return next(e for e in report["effects"] if e["name"] == name)


def corrected_theta(report: dict, name: str) -> np.ndarray:
    """The diagnosis's estimate of an effect's parameters: its fit over its residual attenuation (the
    value a ``named`` entry reports)."""
    e = effect_entry(report, name)
    att = float(e.get("residual_attenuation") or 1.0)
    return np.atleast_1d(np.asarray(e["theta"], float)) / att


def raw_theta(report: dict, name: str) -> np.ndarray:
    """The fit before its bootstrap attenuation correction (``theta x attenuation``; each copy
    re-estimates that correction from its own replicates, so it adds noise to a change)."""
    e = effect_entry(report, name)
    return np.atleast_1d(np.asarray(e["theta"], float)) * float(e.get("attenuation") or 1.0)


def named_value(x: dict) -> np.ndarray:
    """A ``named`` entry's parameters: its vector ``value``, else its ``magnitude``."""
    return np.atleast_1d(np.asarray(x["value"] if x.get("value") is not None else x["magnitude"], float))


def axis_mdb(report: dict, name: str, axis: int | None) -> float:
    """The original's mdb of ``name`` along ``axis`` (its scalar mdb for a scalar effect); NaN if none."""
    m = effect_entry(report, name).get("mdb") or {}
    if axis is not None and m.get("per_axis") is not None:
        a = m["per_axis"][axis]
        return float("nan") if a is None else float(a)
    v = m.get("value")
    return float(v) if v is not None else float("nan")


def determined_axes(report: dict, name: str) -> np.ndarray:
    """(n_params,) bool: the axes of ``name`` whose mdb in ``report`` is at most the effect's realistic
    maximum (an axis whose mdb exceeds it is not seen on this drive, like the roll about a straight
    drive); every axis of an effect without a per-axis mdb."""
    n = CATALOGUE[name].n_params
    per = (effect_entry(report, name).get("mdb") or {}).get("per_axis")
    if per is None:
        return np.ones(n, bool)
    hi = abs(CATALOGUE[name].realistic_range[1])
    return np.array([a is not None and float(a) <= hi for a in per], bool)


def conditional_fits(report: dict) -> dict[str, np.ndarray]:
    """Each geometric candidate's fit at the joint selection's last step, given the effects selected
    there (the mean of its two folds' ``theta_folds``): an effect's fit once the named ones are
    modelled. Empty for a report without them (reports before the field existed)."""
    steps = (report.get("joint") or {}).get("steps") or []
    out = {}
    for c in (steps[-1].get("ranking") or []) if steps else []:
        tf = c.get("theta_folds")
        if tf and all(t is not None for t in tf):
            out[c["name"]] = np.mean(np.asarray(tf, float), axis=0)
    return out


def named_names(report: dict) -> list[str]:
    return [n["name"] for n in report.get("named") or []]


# ------------------------------------------------------------------ the copies
@dataclass
class Case:
    """One copy: its neutral ``tag``, the injections as ``{effect: parameter change d}`` (the full
    parameter vector), and per effect the multiple of the original's mdb (NaN without an mdb)."""
    index: int
    tag: str
    kind: str                       # "single" | "pair"
    deltas: dict[str, list[float]]
    mdb_multiples: dict[str, float]


def neutral_tag(seed: int, index: int) -> str:
    return "sr" + hashlib.sha1(f"semi-real/{seed}/{index}".encode()).hexdigest()[:8]


def _delta(inj: Injection, report: dict) -> tuple[np.ndarray, float]:
    n = CATALOGUE[inj.effect].n_params
    mdb = axis_mdb(report, inj.effect, inj.axis)
    if inj.mdb_multiple is not None and not (np.isfinite(mdb) and mdb > 0):
        raise C.ConfigError(f"{inj.effect} axis {inj.axis}: the original has no finite mdb to take a multiple of")
    mag = inj.mdb_multiple * mdb if inj.mdb_multiple is not None else float(inj.value)
    d = np.zeros(n)
    d[inj.axis or 0] = mag
    return d, (abs(mag) / mdb if np.isfinite(mdb) and mdb > 0 else float("nan"))


def plan(protocol: SemiRealProtocol, original: dict) -> list[Case]:
    """The copies of the protocol, their magnitudes from the original's diagnosis ``original``."""
    cases: list[Case] = []

    def add(kind: str, injections: list[Injection]) -> None:
        deltas, mult = {}, {}
        for inj in injections:
            d, m = _delta(inj, original)
            deltas[inj.effect] = (np.asarray(deltas.get(inj.effect, 0.0)) + d).tolist()
            mult[inj.effect] = m
        i = len(cases)
        cases.append(Case(i, neutral_tag(protocol.seed, i), kind, deltas, mult))

    for s in protocol.singles:
        for k in s.mdb_multiples:
            add("single", [Injection(s.effect, s.axis, mdb_multiple=k)])
        for v in s.values:
            add("single", [Injection(s.effect, s.axis, value=v)])
    for pair in protocol.pairs:
        add("pair", pair)
    return cases


def perturbed_meta(meta: dict, deltas: dict[str, list[float]], name: str) -> dict:
    """``dataset.yaml`` of a copy: ``meta`` with the declared values changed by ``deltas`` (module
    docstring's table) and ``name``."""
    out = copy.deepcopy(meta)
    out["name"] = name
    cam = out["camera"]
    if cam["model"] not in ("PINHOLE", "OPENCV", "FULL_OPENCV"):
        raise ValueError(f"semi-real copies need a camera with fx, fy, cx, cy; got {cam['model']}")
    p = [float(v) for v in cam["params"]]
    ci = out["ins"]["cam_from_ins"]
    R = quat_to_rotmat(np.array([ci["qw"], ci["qx"], ci["qy"], ci["qz"]], float))
    t = np.array([ci["tx"], ci["ty"], ci["tz"]], float)
    for effect, d in deltas.items():
        d = np.asarray(d, float)
        if effect == "focal_error":
            p[0], p[1] = p[0] * (1 + d[0]), p[1] * (1 + d[0])
        elif effect == "principal_point":
            p[2], p[3] = p[2] + d[0], p[3] + d[1]
        elif effect == "boresight":
            R = so3_exp(d) @ R
        elif effect == "lever_arm":
            t = t + d
        elif effect == "ins_time_offset":
            out["ins"]["time_offset_s"] = float(out["ins"].get("time_offset_s", 0.0)) - float(d[0])
            out["format"] = "rspose-dataset/1.1"
        else:
            raise ValueError(f"no declared value carries {effect!r}")
    cam["params"] = [float(v) for v in p]
    q = rotmat_to_quat(R)
    out["ins"]["cam_from_ins"] = {"qw": float(q[0]), "qx": float(q[1]), "qy": float(q[2]), "qz": float(q[3]),
                                  "tx": float(t[0]), "ty": float(t[1]), "tz": float(t[2])}
    return out


def expected_theta(effect: str, theta0: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The effect's parameter in a copy whose injection is ``d`` (module docstring's table)."""
    theta0, d = np.asarray(theta0, float), np.asarray(d, float)
    if effect == "focal_error":
        return (1 + theta0) * (1 + d) - 1
    if effect == "boresight":
        return so3_log(so3_exp(d) @ so3_exp(theta0))
    return theta0 + d


def write_copy(source: Path, case: Case, out: Path):
    """The copy of ``source`` for ``case`` at ``out`` (links to the source's files); its Dataset."""
    from ..dataset.derived import derived_dataset

    return derived_dataset(source, yaml.safe_dump(_copy_meta(source, case), sort_keys=False), out)


def _copy_meta(source: Path, case: Case) -> dict:
    """The ``dataset.yaml`` of ``case``'s copy of ``source``, named ``<source name>-<tag>``."""
    meta = yaml.safe_load((Path(source) / "dataset.yaml").read_text())
    return perturbed_meta(meta, case.deltas, f"{meta['name']}-{case.tag}")


# ------------------------------------------------------------------ scoring
def _at_bound(report: dict, name: str) -> bool:
    e = effect_entry(report, name)
    return "search bound" in str(e.get("note", "")) or bool(e.get("at_bound"))


def score(case: Case, original: dict, report: dict, protocol: SemiRealProtocol) -> list[dict]:
    """One row per injected effect of ``case``: the injection, the fitted change (``corrected_theta``
    of the copy minus the original's, or, in a two-effect copy whose effect both name, the change of
    the joint ``named`` value), the change of the raw fits (:func:`raw_theta`, a diagnostic), whether it is within the tolerance, whether the effect is named, and the
    largest move of every other effect's fit in units of the half-width of its original interval.
    Further readings, added after round 1's first copies (the protocol's scores are the ones above):
    the change on the :func:`determined_axes` only, the cross-talk into effects the original does
    not list as ``ambiguous`` (an effect the data cannot tell from the injected one moves with it),
    and the cross-talk of the :func:`conditional_fits` (each report's other effects given its own
    selected ones; None where a report has none)."""
    rows = []
    named = {n["name"]: n for n in report.get("named") or []}
    named0 = {n["name"]: n for n in original.get("named") or []}
    for effect, d in case.deltas.items():
        d = np.asarray(d, float)
        if case.kind == "pair" and effect in named and effect in named0:
            th0, th1 = named_value(named0[effect]), named_value(named[effect])
        else:
            th0, th1 = corrected_theta(original, effect), corrected_theta(report, effect)
        raw_change = raw_theta(report, effect) - raw_theta(original, effect)
        expected = expected_theta(effect, th0, d) - th0
        change = th1 - th0
        err = float(np.linalg.norm(change - expected))
        rel = err / float(np.linalg.norm(expected)) if np.linalg.norm(expected) > 0 else float("nan")
        det = determined_axes(original, effect)
        e_det = expected[det]
        # only for an injection mostly on determined axes (along an undetermined one, the expected
        # change on the others is the composition's second-order term: no reading)
        rel_det = (float(np.linalg.norm(change[det] - e_det)) / float(np.linalg.norm(e_det))
                   if det.any() and np.linalg.norm(e_det) >= 0.5 * np.linalg.norm(expected) > 0 else float("nan"))
        bound = _at_bound(original, effect) or _at_bound(report, effect)
        amb0 = set(original.get("ambiguous") or [])
        cross = []
        for e in report["effects"]:
            o = e["name"]
            if o in case.deltas or CATALOGUE[o].kind != "geometric" or _at_bound(original, o) or _at_bound(report, o):
                continue
            lo, hi = effect_entry(original, o).get("interval") or (None, None)
            if lo is None or not np.isfinite(hi - lo) or hi <= lo:
                continue
            move = float(np.linalg.norm(corrected_theta(report, o) - corrected_theta(original, o)))
            cross.append((move / (0.5 * (hi - lo)), o))
        worst = max(cross) if cross else (float("nan"), "")
        clear = [c for c in cross if c[1] not in amb0]
        worst_clear = max(clear) if clear else (float("nan"), "")
        cond0, cond1 = conditional_fits(original), conditional_fits(report)
        cond = []
        for o in sorted(set(cond0) & set(cond1) - set(case.deltas)):
            lo, hi = effect_entry(original, o).get("interval") or (None, None)
            if lo is not None and np.isfinite(hi - lo) and hi > lo and not (_at_bound(original, o) or _at_bound(report, o)):
                cond.append((float(np.linalg.norm(cond1[o] - cond0[o])) / (0.5 * (hi - lo)), o))
        worst_cond = max(cond) if cond else (float("nan"), "")
        mult = case.mdb_multiples.get(effect, float("nan"))
        rows.append({
            "index": case.index, "tag": case.tag, "kind": case.kind, "effect": effect,
            "injected": d.tolist(), "injected_magnitude": float(np.linalg.norm(d)), "mdb_multiple": mult,
            "scored_for_named": bool(np.isfinite(mult) and mult >= protocol.named_at_mdb_multiple),
            "expected_change": expected.tolist(), "fitted_change": change.tolist(),
            "raw_fit_change": raw_change.tolist(),
            "change_error_rel": rel, "within_tolerance": bool(np.isfinite(rel) and rel <= protocol.change_tolerance),
            "determined_axes": det.tolist(), "change_error_rel_determined": rel_det,
            "within_tolerance_determined": bool(np.isfinite(rel_det) and rel_det <= protocol.change_tolerance),
            "at_bound": bound, "named": effect in named, "verdict": report.get("verdict"),
            "named_all": ",".join(named_names(report)), "ambiguous": ",".join(report.get("ambiguous") or []),
            "worst_cross_talk": worst[0], "worst_cross_talk_effect": worst[1],
            "cross_talk_ok": bool(not cross or worst[0] < 1.0),
            "worst_cross_talk_unambiguous": worst_clear[0], "worst_cross_talk_unambiguous_effect": worst_clear[1],
            "cross_talk_ok_unambiguous": bool(not clear or worst_clear[0] < 1.0),
            "worst_cross_talk_conditional": worst_cond[0], "worst_cross_talk_conditional_effect": worst_cond[1],
            "cross_talk_ok_conditional": (bool(worst_cond[0] < 1.0) if cond else None),
        })
    return rows


def summarise(rows) -> "pd.DataFrame":
    """Per effect and case kind: the counts the issue's targets read (named at >= the mdb multiple,
    change within tolerance where the fit is not at a bound, cross-talk below the interval)."""
    import pandas as pd

    df = pd.DataFrame(rows)
    if "not_run" in df:
        df = df[df.not_run.isna() | (df.not_run == "")].copy()
        for col in ("at_bound", "named", "scored_for_named", "within_tolerance", "within_tolerance_determined",
                    "cross_talk_ok", "cross_talk_ok_unambiguous"):
            df[col] = df[col].astype(bool)
    out = []
    for (kind, effect), g in df.groupby(["kind", "effect"], sort=False):
        s = g[g.scored_for_named]
        free = g[~g.at_bound]
        out.append({"kind": kind, "effect": effect, "n": len(g),
                    "n_at_2x_mdb": len(s), "named_at_2x_mdb": int(s.named.sum()),
                    "n_not_at_bound": len(free), "within_tolerance": int(free.within_tolerance.sum()),
                    "n_determined_reading": int(np.isfinite(free.change_error_rel_determined.astype(float)).sum()),
                    "within_tolerance_determined": int(free.within_tolerance_determined.sum()),
                    "cross_talk_ok": int(g.cross_talk_ok.sum()),
                    "cross_talk_ok_unambiguous": int(g.cross_talk_ok_unambiguous.sum()),
                    "n_conditional_reading": int(g.cross_talk_ok_conditional.notna().sum()),
                    "cross_talk_ok_conditional": int((g.cross_talk_ok_conditional == True).sum()),  # noqa: E712
                    "median_change_error_rel": float(free.change_error_rel.median()) if len(free) else float("nan")})
    return pd.DataFrame(out)


# ------------------------------------------------------------------ a round
def trimmed_source(source: Path, trim: int, work: Path) -> Path:
    """``source`` without its first and last ``trim`` frames (``work/source``, made once): the
    original of the round. An INS time offset moves the INS rows' range on the camera clock, and every
    frame of every copy must stay inside it; the original and the copies share these frames."""
    if trim <= 0:
        return source
    import pandas as pd

    from ..dataset.subset import subset_dataset

    dst = work / "source"
    meta = yaml.safe_load((source / "dataset.yaml").read_text())
    n = len(pd.read_csv(source / meta["frames"]["file"]))
    if not (dst / "dataset.yaml").exists():
        subset_dataset(source, dst, n - 2 * trim, skip=trim)
    return dst


def check_copy(source: Path, case: Case, ds_dir: Path) -> str:
    """"" when ``case``'s copy can be used at ``ds_dir`` (made here if it does not exist; an existing
    one must declare exactly the plan's values), else why not. A copy that does not load as a
    dataset leaves no folder behind (:func:`rspose.dataset.derived.derived_dataset`)."""
    from ..dataset import DatasetError

    if (ds_dir / "dataset.yaml").exists():
        have = yaml.safe_load((ds_dir / "dataset.yaml").read_text())
        return "" if have == _copy_meta(source, case) else f"{ds_dir}: an existing copy declares other values than the plan's"
    ds_dir.parent.mkdir(parents=True, exist_ok=True)
    try:
        write_copy(Path(source), case, ds_dir)
    except DatasetError as exc:
        return f"not a valid dataset: {str(exc).splitlines()[0]}"
    return ""


def _diagnose_copy(source: str, case: Case | None, cfg: dict, work: str) -> tuple[int, dict]:
    """Run the pipeline on ``case``'s copy of ``source`` (None: the original itself; the copy made by
    :func:`check_copy` beforehand) and diagnose it in ``work``; (case index or -1, report), or
    ``{"error": ...}`` for a copy whose run failed (the round goes on)."""
    from .trials import diagnose_folder

    work_p = Path(work)
    ds_dir = Path(source) if case is None else work_p / "datasets" / case.tag
    index = -1 if case is None else case.index
    if case is None:
        return index, diagnose_folder(ds_dir, cfg, work_p)
    try:
        return index, diagnose_folder(ds_dir, cfg, work_p)
    except Exception as exc:      # one copy's failure is recorded, not the round's end
        return index, {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}


def run_round(source: Path, protocol_path: Path, work: Path, out: Path, jobs: int = 1,
              only: list[int] | None = None) -> "pd.DataFrame":
    """Diagnose the original, write the plan (``out/plan.csv``) before any copy runs, then diagnose
    every copy (``only``: those indices) in ``jobs`` processes, saving each report as
    ``out/reports/<tag>.json`` (a saved report is not rerun); score all saved copies into
    ``out/trials.csv`` and ``out/summary.csv``. Returns the scored rows."""
    import json
    import time
    from concurrent.futures import ProcessPoolExecutor, as_completed

    import pandas as pd
    from tqdm import tqdm

    from .trials import diagnosis_config, jsonable

    protocol = load_protocol(protocol_path)
    cfg = diagnosis_config()
    out.mkdir(parents=True, exist_ok=True)
    source = trimmed_source(Path(source), protocol.trim_frames, Path(work))
    saved = out / "reports"
    saved.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    orig_file = saved / "original.json"
    if orig_file.exists():
        original = json.loads(orig_file.read_text())
    else:
        original = _diagnose_copy(str(source), None, cfg, str(work))[1]
        orig_file.write_text(json.dumps(original, default=jsonable))
    cases = plan(protocol, original)
    problems = {c.index: check_copy(source, c, Path(work) / "datasets" / c.tag) for c in cases}
    pd.DataFrame([{"index": c.index, "tag": c.tag, "kind": c.kind, "deltas": json.dumps(c.deltas),
                   "mdb_multiples": json.dumps(c.mdb_multiples), "not_run": problems[c.index]} for c in cases]
                 ).to_csv(out / "plan.csv", index=False)
    for i, why in problems.items():
        if why:
            print(f"[validate-semi-real] copy {i} ({cases[i].tag}) is not run: {why}")
    todo = [c for c in cases if (only is None or c.index in only) and not problems[c.index]
            and not (saved / f"{c.tag}.json").exists()]

    def keep(index: int, report: dict) -> None:
        (saved / f"{cases[index].tag}.json").write_text(json.dumps(report, default=jsonable))

    if jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [pool.submit(_diagnose_copy, str(source), c, cfg, str(work)) for c in todo]
            for fut in tqdm(as_completed(futs), total=len(futs), desc="semi-real copies"):
                keep(*fut.result())
    else:
        for c in tqdm(todo, desc="semi-real copies"):
            keep(*_diagnose_copy(str(source), c, cfg, str(work)))
    rows = []
    for c in cases:
        f = saved / f"{c.tag}.json"
        rep = json.loads(f.read_text()) if f.exists() else None
        if rep is not None and "error" not in rep:
            rows += score(c, original, rep, protocol)
        elif rep is not None or problems[c.index]:
            rows += [{"index": c.index, "tag": c.tag, "kind": c.kind, "effect": e, "injected": d,
                      "not_run": problems[c.index] or rep["error"]} for e, d in c.deltas.items()]
    df = pd.DataFrame(rows)
    df.to_csv(out / "trials.csv", index=False)
    if len(df):
        summarise(rows).to_csv(out / "summary.csv", index=False)
    print(f"[validate-semi-real] {len(todo)} copies diagnosed, {len(rows)} rows scored "
          f"in {time.perf_counter() - t0:.0f} s -> {out}")
    return df
