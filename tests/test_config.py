"""The pipeline configuration: defaults live in the dataclasses, YAML and --set/SET= only override,
every error is one line naming the key and the file, and cache keys follow the values."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from rspose.config import ConfigError, replace, to_dict
from rspose.localize import LocalizerOptions, localizer_options
from rspose.sfm.sift import SiftOptions, sift_options
from rspose.stages.config import DEFAULT_CONFIG, PIPELINE_LOCALIZER, PipelineConfig, load_config, stage_config
from rspose.stages.runtime import expected_key

REPO = Path(__file__).resolve().parents[1]


def _one_line_naming(err: ConfigError, *words: str) -> None:
    msg = str(err)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "p.yaml"
    p.write_text(text)
    return p


def test_unknown_key_is_one_line_naming_key_and_file(tmp_path):
    p = _write(tmp_path, "map:\n  matching:\n    ratoi: 0.7\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    _one_line_naming(e.value, "map.matching.ratoi", str(p))


def test_unknown_section_is_an_error(tmp_path):
    p = _write(tmp_path, "mapp: {}\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    _one_line_naming(e.value, "mapp", str(p))


def test_wrong_type_is_one_line_naming_key_and_file(tmp_path):
    p = _write(tmp_path, "features:\n  max_num_features: many\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    _one_line_naming(e.value, "features.max_num_features", str(p), "int")
    p = _write(tmp_path, "map:\n  triangulation:\n    pose: frame\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    _one_line_naming(e.value, "map.triangulation.pose", "scanline")


def test_missing_file_is_one_line_naming_the_file(tmp_path):
    with pytest.raises(ConfigError) as e:
        load_config(tmp_path / "nope.yaml")
    _one_line_naming(e.value, str(tmp_path / "nope.yaml"))


@pytest.mark.parametrize("override,key", [
    ("features.max_num_featurs=100", "features.max_num_featurs"),
    ("match.ratio=high", "match.ratio"),
    ("localize.localizer.threshold=2", "localize.localizer.threshold"),
    ("seed.x=1", "seed"),
])
def test_bad_override_is_one_line_naming_key_and_file(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    _one_line_naming(e.value, key, str(DEFAULT_CONFIG))


def test_bad_set_through_the_cli_and_make_fails_with_one_line():
    r = subprocess.run([sys.executable, "-m", "rspose.stages.config", "show", "--set", "features.max_num_featurs=100"],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0 and "features.max_num_featurs" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_shipped_yaml_only_overrides_and_defaults_are_the_dataclasses():
    assert load_config() == PipelineConfig()
    cfg = PipelineConfig()
    # What ran before the typed configuration (configs/pipeline.yaml won over the code).
    assert cfg.match.ratio == 0.7 and cfg.match.mutual is False
    assert cfg.map.matching.ratio == 0.8 and cfg.map.verification.known_pose_px == 2.0
    assert cfg.localize.localizer.threshold_px == 2.0 and cfg.localize.min_matches == 20
    assert cfg.features.first_octave == "auto" and cfg.features.max_num_features == 8192
    assert cfg.localize.options() == dataclasses.replace(LocalizerOptions(), **PIPELINE_LOCALIZER)
    assert PIPELINE_LOCALIZER["threshold_px"] == 2.0


def test_defaults_equal_what_the_dataclasses_declare():
    def walk(obj, prefix=""):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                yield from walk(v, f"{prefix}{f.name}.")
            else:
                yield f"{prefix}{f.name}", f, v

    cfg = load_config(None)
    n = 0
    for dotted, f, v in walk(cfg):
        if f.default is not dataclasses.MISSING:
            if dotted.startswith("localize.localizer.") and dotted.split(".")[-1] in PIPELINE_LOCALIZER:
                # the pipeline's settings (LocalizeConfig): 2 px (library 3 px), road-vehicle bounds
                assert v == PIPELINE_LOCALIZER[dotted.split(".")[-1]], dotted
            else:
                assert v == f.default, dotted
            n += 1
    assert n >= 40


def test_yaml_override_changes_exactly_that_value(tmp_path):
    p = _write(tmp_path, "map:\n  matching:\n    ratio: 0.75\nlocalize:\n  localizer:\n    confidence: 0.99\n")
    cfg = load_config(p)
    base = to_dict(PipelineConfig())
    got = to_dict(cfg)
    base["map"]["matching"]["ratio"] = 0.75
    base["localize"]["localizer"]["confidence"] = 0.99
    assert got == base  # in particular the pipeline's 2 px threshold stays
    assert load_config(p, ["match.ratio=0.6"]).match.ratio == 0.6


def test_the_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PipelineConfig().match.ratio = 0.1


def test_cache_key_changes_with_a_changed_value():
    cfg = PipelineConfig()
    h = "d" * 64
    other = replace(cfg, **{"map.triangulation.max_reproj_px": 2.0})
    assert stage_config(cfg, "map") != stage_config(other, "map")
    assert stage_config(cfg, "features") == stage_config(other, "features")
    assert expected_key("features", cfg, h) == expected_key("features", other, h)
    for s in ("map", "match", "localize", "evaluate", "report"):
        assert expected_key(s, cfg, h) != expected_key(s, other, h), s
    assert stage_config(cfg, "localize")["localize"] == to_dict(cfg.localize)
    assert expected_key("localize", replace(cfg, seed=1), h) != expected_key("localize", cfg, h)


def test_option_objects_accept_a_checked_dict():
    assert localizer_options({"threshold_px": 2, "min_matches": 20}) == LocalizerOptions(threshold_px=2.0)
    assert localizer_options(None) == LocalizerOptions()
    with pytest.raises(ConfigError):
        localizer_options({"threshold": 2.0})
    with pytest.raises(ConfigError):
        localizer_options({"max_iterations": "many"})
    assert sift_options({"max_num_features": 100}) == SiftOptions(max_num_features=100)
    with pytest.raises(ConfigError):
        sift_options({"max_num_featurs": 100})
