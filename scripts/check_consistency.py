#!/usr/bin/env python
"""Consistency of a rig's calibration effects across two recordings (rspose.validation.consistency).

    check_consistency.py --dataset D            the two halves of D's frames
    check_consistency.py --pair A B             two datasets of one rig (say, two drives)

Each recording is run through the pipeline and diagnosed (cached in --work); the rig effects named
on either, or at their search bound on either, are compared. Writes --out/<label>.csv and prints it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

from rspose.validation import REPO_ROOT


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--dataset", help="a dataset folder: compare its two halves")
    g.add_argument("--pair", nargs=2, metavar=("A", "B"), help="two dataset folders of one rig")
    ap.add_argument("--work", default=str(REPO_ROOT / "build" / "consistency"))
    ap.add_argument("--out", default=str(REPO_ROOT / "reports" / "diagnosis_validation" / "consistency"))
    a = ap.parse_args(argv)
    for d in ([a.dataset] if a.dataset else a.pair):
        if not (Path(d) / "dataset.yaml").exists():
            raise SystemExit(f"error: {d}: not a dataset folder (no dataset.yaml)")
    from rspose.validation.consistency import compare, split_halves
    from rspose.validation.trials import diagnose_folder, diagnosis_config, jsonable

    work, out = Path(a.work), Path(a.out)
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    folders = split_halves(Path(a.dataset), work / "datasets") if a.dataset else tuple(Path(p) for p in a.pair)
    cfg = diagnosis_config()
    reports = []
    for f in folders:
        saved = out / "reports" / f"{f.name}-{hashlib.sha1(str(f.resolve()).encode()).hexdigest()[:8]}.json"
        if saved.exists():
            reports.append(json.loads(saved.read_text()))
            continue
        r = diagnose_folder(f, cfg, work)
        saved.parent.mkdir(exist_ok=True)
        saved.write_text(json.dumps(r, default=jsonable))
        reports.append(r)
    labels = ("h1", "h2") if a.dataset else (folders[0].name, folders[1].name)
    table = compare(reports[0], reports[1], labels)
    label = f"{Path(a.dataset).name}_halves" if a.dataset else f"{folders[0].name}_vs_{folders[1].name}"
    table.to_csv(out / f"{label}.csv", index=False)
    for lab, r in zip(labels, reports):
        print(f"{lab}: verdict {r['verdict']}, named {[n['name'] for n in r.get('named') or []]}")
    print(table[["effect", "named_on", "reading"]].to_string(index=False) if len(table) else "no rig effect named")


if __name__ == "__main__":
    main()
