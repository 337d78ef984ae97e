"""Broken copies of a dataset, each refused at the front door: exit 2, one line, no traceback.

Builds >= 30 variants of a dataset folder (default ``../shared/datasets/kitti-seq1``): every file
missing, empty, garbled or with a wrong header; NaN and inf values, unsorted INS rows, a duplicate
frame id (frames.csv rows may come in any order: the loader sorts them); a non-unit quaternion;
wrong image sizes, truncated and undecodable images; no map frames; no queries; unknown keys; a
``platform`` under format 1 and an unknown platform type; bad
``--set`` overrides and configuration files. Runs ``python -m pipeline.run`` on each and checks:
exit status 2, exactly one line on stderr, no traceback, nothing written under its reports folder.
``--make N`` also runs ``make all`` on the first N variants and checks that it fails without a
traceback. Prints one line per variant and a closing ``N passed, M failed`` line; exits 1 on a miss.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATASET = ROOT.parent / "shared" / "datasets" / "kitti-seq1"


def _copy(src: Path, dst: Path) -> Path:
    """A copy of ``src`` whose images are links to the originals (a variant replaces what it breaks)."""
    dst.mkdir(parents=True)
    for p in src.iterdir():
        if p.is_dir():
            (dst / p.name).mkdir()
            for f in p.iterdir():
                (dst / p.name / f.name).symlink_to(f.resolve())
        else:
            shutil.copy2(p, dst / p.name)
    return dst


def _rewrite(path: Path, fn: Callable[[list[str]], list[str]]) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")


def _set_field(lines: list[str], row: int, col: int, value: str) -> list[str]:
    cells = lines[row].split(",")
    cells[col] = value
    lines[row] = ",".join(cells)
    return lines


def _image(ds: Path, k: int = 2) -> Path:
    """The k-th image of ``ds`` as a real file (the link replaced by a copy), for a variant to break."""
    f = sorted((ds / "images").iterdir())[k]
    target = f.resolve()
    f.unlink()
    shutil.copy2(target, f)
    return f


def variants() -> dict[str, tuple[Callable[[Path], None] | None, list[str]]]:
    """name -> (how to break the copy (None: no folder at all), extra CLI arguments)."""
    def yaml_edit(old: str, new: str):
        return lambda d: (d / "dataset.yaml").write_text((d / "dataset.yaml").read_text().replace(old, new, 1))

    def frames(fn):
        return lambda d: _rewrite(d / "frames.csv", fn)

    def ins(fn):
        return lambda d: _rewrite(d / "ins.csv", fn)

    def resized(d: Path) -> None:
        f = _image(d)
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(f), cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2)))

    def truncated(d: Path) -> None:
        f = _image(d)
        f.write_bytes(f.read_bytes()[:2000])

    def garbage(d: Path) -> None:
        f = _image(d)
        f.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())

    return {
        "no folder": (None, []),
        "dataset.yaml missing": (lambda d: (d / "dataset.yaml").unlink(), []),
        "dataset.yaml empty": (lambda d: (d / "dataset.yaml").write_text(""), []),
        "dataset.yaml garbled": (lambda d: (d / "dataset.yaml").write_text("format: [rspose\n  : : {"), []),
        "dataset.yaml unknown key": (lambda d: (d / "dataset.yaml").write_text(
            (d / "dataset.yaml").read_text() + "colour: blue\n"), []),
        "dataset.yaml wrong format": (yaml_edit("rspose-dataset/1", "rspose-dataset/9"), []),
        "dataset.yaml platform under format 1": (lambda d: (d / "dataset.yaml").write_text(
            (d / "dataset.yaml").read_text() + "platform: car\n"), []),
        "dataset.yaml unknown platform": (lambda d: (d / "dataset.yaml").write_text(
            (d / "dataset.yaml").read_text().replace("rspose-dataset/1", "rspose-dataset/1.1", 1)
            + "platform: {type: boat}\n"), []),
        "camera params count": (yaml_edit("params: [707.0912, 707.0912, 601.8873, 183.1104]",
                                          "params: [707.0912, 601.8873, 183.1104]"), []),
        "readout direction": (yaml_edit("direction: top_to_bottom", "direction: sideways"), []),
        "images dir missing": (lambda d: shutil.rmtree(d / "images"), []),
        "frames.csv missing": (lambda d: (d / "frames.csv").unlink(), []),
        "frames.csv empty": (lambda d: (d / "frames.csv").write_text(""), []),
        "frames.csv wrong header": (frames(lambda ls: ["id,image,t_first_row_s"] + ls[1:]), []),
        "frames.csv NaN time": (frames(lambda ls: _set_field(ls, 4, 2, "nan")), []),
        "frames.csv inf time": (frames(lambda ls: _set_field(ls, 4, 2, "inf")), []),
        "frames.csv duplicate frame_id": (frames(lambda ls: _set_field(ls, 3, 0, ls[2].split(",")[0])), []),
        "frames.csv missing image": (frames(lambda ls: _set_field(ls, 3, 1, "nothere.png")), []),
        "ins.csv missing": (lambda d: (d / "ins.csv").unlink(), []),
        "ins.csv empty": (lambda d: (d / "ins.csv").write_text(""), []),
        "ins.csv wrong header": (ins(lambda ls: ["t,tx,ty,tz,qw,qx,qy,qz"] + ls[1:]), []),
        "ins.csv NaN position": (ins(lambda ls: _set_field(ls, 5, 1, "nan")), []),
        "ins.csv inf position": (ins(lambda ls: _set_field(ls, 5, 2, "-inf")), []),
        "ins.csv unsorted": (ins(lambda ls: [ls[0], ls[2], ls[1]] + ls[3:]), []),
        "ins.csv non-unit quaternion": (ins(lambda ls: _set_field(ls, 5, 4, "1.5")), []),
        "image wrong size": (resized, []),
        "image truncated": (truncated, []),
        "image undecodable": (garbage, []),
        "no map frames": (frames(lambda ls: [ls[0]] + [x for x in ls[1:] if int(x.split(",")[0]) % 2 == 1]), []),
        "no query frames": (frames(lambda ls: [ls[0]] + [x for x in ls[1:] if int(x.split(",")[0]) % 2 == 0]), []),
        "SET unknown key": (lambda d: None, ["--set", "map.nonexistent_key=3"]),
        "SET typo in a key": (lambda d: None, ["--set", "features.max_num_featurs=100"]),
        "SET wrong type": (lambda d: None, ["--set", "match.ratio=high"]),
        "SET without =": (lambda d: None, ["--set", "match.ratio"]),
        "config missing": (lambda d: None, ["--config", "/nonexistent/pipeline.yaml"]),
        "config unknown section": (lambda d: (d.parent / "bad.yaml").write_text("mapping: {ratio: 0.7}\n"),
                                   ["--config", "{parent}/bad.yaml"]),
    }


def check_one(name: str, folder: Path, extra: list[str], work: Path) -> str | None:
    """None if ``python -m pipeline.run`` refused the variant properly, else what went wrong."""
    reports, build = work / "reports", work / "build"
    args = [a.replace("{parent}", str(folder.parent)) for a in extra]
    cmd = [sys.executable, "-m", "pipeline.run", "--dataset", str(folder), "--build", str(build),
           "--reports", str(reports), "--workers", "1", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    if p.returncode != 2:
        return f"exit {p.returncode} (want 2): {lines[-1] if lines else ''}"
    if "Traceback" in p.stderr:
        return "traceback on stderr"
    if len(lines) != 1:
        return f"{len(lines)} lines on stderr (want 1)"
    if reports.exists() and any(reports.rglob("*")):
        return "wrote under reports/"
    return None


def check_make(folder: Path, work: Path) -> str | None:
    """None if ``make all`` on the variant fails with no traceback."""
    cmd = ["make", "-s", "-o", ".venv/.installed", "all", f"DATASET={folder}"]
    env = {**os.environ, "MAKEFLAGS": ""}
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    if p.returncode == 0:
        return "make all succeeded"
    if "Traceback" in p.stdout + p.stderr:
        return "traceback"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=DEFAULT_DATASET, help="the intact dataset to break copies of")
    ap.add_argument("--make", type=int, default=0, metavar="N", help="also run `make all` on the first N variants")
    ap.add_argument("--only", nargs="*", default=None, help="run only these variants (names)")
    a = ap.parse_args(argv)
    if not (a.dataset / "dataset.yaml").is_file():
        ap.error(f"{a.dataset}: not a dataset folder")
    passed = failed = 0
    with tempfile.TemporaryDirectory(prefix="rspose-front-door-") as tmp:
        for k, (name, (breaker, extra)) in enumerate(variants().items()):
            if a.only is not None and name not in a.only:
                continue
            work = Path(tmp) / f"v{k:02d}"
            folder = work / "data" / "broken"
            if breaker is not None:
                _copy(a.dataset, folder)
                breaker(folder)
            else:
                work.mkdir(parents=True)
            miss = check_one(name, folder, extra, work)
            if miss is None and k < a.make:
                miss = check_make(folder, work)
            passed, failed = passed + (miss is None), failed + (miss is not None)
            print(f"{'ok  ' if miss is None else 'MISS'} {name}" + (f": {miss}" if miss else ""), flush=True)
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
