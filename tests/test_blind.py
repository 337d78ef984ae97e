"""The diagnosis never reads the truth: a dataset's name, its time origin and a renderer state file or
truth file beside the folder change nothing it decides."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from rspose.dataset import load_dataset
from rspose.diagnosis.diagnose import diagnose_run
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.synthetic import make_synthetic_run
from rspose.diagnosis.twin import ins_world
from rspose.diagnosis.twin_run import synthesize_run

NOISE = 0.23
CFG = {"nominal_noise_px": NOISE, "nominal_noise_dof": float("inf"), "n_twin_seeds": 2}
SHIFT_S = 1234.5


def _telling_copy(src, dst, shift_s: float = 0.0):
    """``dst``: ``src`` named after a wrong truth, with a renderer state file and a truth file beside it
    that claim another effect, and every time (INS rows and frames) shifted by ``shift_s``."""
    shutil.copytree(src, dst)
    meta = yaml.safe_load((dst / "dataset.yaml").read_text())
    meta["name"] = "truth-boresight-10mrad"
    (dst / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    if shift_s:
        ins = pd.read_csv(dst / meta["ins"]["file"])
        ins["t_s"] = ins["t_s"] + shift_s
        ins.to_csv(dst / meta["ins"]["file"], index=False, float_format="%.9f")
        fr = pd.read_csv(dst / meta["frames"]["file"])
        fr["t_first_row_s"] = fr["t_first_row_s"] + shift_s
        fr.to_csv(dst / meta["frames"]["file"], index=False, float_format="%.9f")
    claim = {"effects": {"boresight": 0.01}, "complete": True, "config": "0" * 64}
    (dst.parent / f"{dst.name}.render-state.json").write_text(json.dumps(claim))
    (dst.parent / f"{dst.name}.truth.json").write_text(json.dumps(claim))


def _diagnose(run):
    world = CATALOGUE["focal_error"].apply(ins_world(run.dataset, NOISE), np.array([0.02]), run.dataset,
                                           np.random.default_rng(5))
    return diagnose_run(synthesize_run(run, world, seed=3), CFG).report


def _same_decisions(a: dict, b: dict) -> None:
    assert a["verdict"] == b["verdict"] and a["where"] == b["where"] and a["ambiguous"] == b["ambiguous"]
    assert [n["name"] for n in a["named"]] == [n["name"] for n in b["named"]]
    np.testing.assert_allclose([n["magnitude"] for n in a["named"]], [n["magnitude"] for n in b["named"]], rtol=1e-6)
    assert [e["name"] for e in a["effects"]] == [e["name"] for e in b["effects"]]
    assert a["gap"]["before"] == pytest.approx(b["gap"]["before"], rel=1e-6)
    for x, y in zip(a["effects"], b["effects"]):
        mx, my = (x.get("mdb") or {}).get("value"), (y.get("mdb") or {}).get("value")
        assert (mx is None) == (my is None), x["name"]


def test_name_time_origin_and_state_files_change_nothing(tmp_path):
    """A copy named after a wrong truth with a state and a truth file beside it gives the same report
    to the last digit; a copy whose clock starts 1234.5 s later the same decisions, and fits that
    agree to well within their intervals (a time near 1234 s rounds 1e-13 s differently, which moves
    the optimum along a direction the data do not determine, like a lever arm on a short drive)."""
    base = make_synthetic_run(tmp_path / "a", seed=1, n_frames=16, n_points=1200)
    _telling_copy(tmp_path / "a", tmp_path / "b")
    _telling_copy(tmp_path / "a", tmp_path / "c", SHIFT_S)
    named = dataclasses.replace(base, dataset=load_dataset(tmp_path / "b"))
    shifted = dataclasses.replace(base, dataset=load_dataset(tmp_path / "c"))
    assert named.dataset.name != base.dataset.name
    assert shifted.dataset.t_first_row(shifted.query_ids[0]) == pytest.approx(
        base.dataset.t_first_row(base.query_ids[0]) + SHIFT_S)
    a, b, c = _diagnose(base), _diagnose(named), _diagnose(shifted)
    assert a["verdict"] == "focal_error"          # the effect is there to be found
    _same_decisions(a, b)
    np.testing.assert_array_equal([e["magnitude"] for e in a["effects"]], [e["magnitude"] for e in b["effects"]])
    _same_decisions(a, c)
    for x, y in zip(a["effects"], c["effects"]):
        half = 0.5 * abs(x["interval"][1] - x["interval"][0])
        scale = abs(CATALOGUE[x["name"]].realistic_range[1])      # a fit of zero is zero to 1e-6 of it
        assert abs(x["magnitude"] - y["magnitude"]) <= 1e-5 * abs(x["magnitude"]) + 0.1 * half + 1e-6 * scale, x["name"]
