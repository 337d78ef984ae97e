"""Where the unexplained residual lives (rspose.diagnosis.residual_location): an excess placed in one
readout band, one image region or one frame is pointed at; an even inflation or none points nowhere."""

from __future__ import annotations

import numpy as np
import pytest

from rspose.camera import RollingShutterCamera
from rspose.diagnosis import residual_location as RL


def _camera(direction="top_to_bottom", readout=0.072):
    return RollingShutterCamera.create("SIMPLE_RADIAL", 480, 640, [460.0, 240.0, 320.0, 0.0], readout, direction)


def _profile(rng, n=6000, frames=12, sigma=0.3):
    col, row = rng.uniform(0, 480, n), rng.uniform(0, 640, n)
    return {"r": rng.standard_t(3, (n, 2)) * sigma, "row": row, "col": col,
            "frame": rng.integers(0, frames, n)}


def _twins(seed):
    return [_profile(np.random.default_rng([seed, k])) for k in range(3)]


@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_excess_in_the_middle_of_the_readout_is_pointed_at(direction):
    rng = np.random.default_rng(1)
    cam = _camera(direction)
    real = _profile(rng)
    u = cam.time_of_pixel(np.c_[real["col"], real["row"]]) / cam.readout_time_s
    band = (u >= 0.375) & (u < 0.5)
    real["r"][band] += np.array([0.8, 0.0])       # a displacement in one band, along the image x axis
    loc = RL.residual_location(real, _twins(2), cam)
    p = loc["partitions"]["scanline"]["pointer"]
    assert p is not None and p["bin"] == "0.375-0.5"
    assert p["share"] > 0.8 and p["concentration"] > 5 and p["bias_z"] > 10
    assert abs(p["bias_px"][0] - 0.8) < 0.15 and abs(p["bias_px"][1]) < 0.15
    assert "scanlines 0.375-0.5 of the readout" in loc["summary"]


def test_excess_in_one_region_and_one_frame_are_pointed_at():
    rng = np.random.default_rng(3)
    cam = _camera()
    real = _profile(rng)
    left_top = (real["col"] < 160) & (real["row"] < 640 / 3)
    real["r"][left_top] *= 3.0
    frame7 = real["frame"] == 7
    real["r"][frame7] *= 2.5
    loc = RL.residual_location(real, _twins(4), cam, {7: 1.75})
    assert loc["partitions"]["region"]["pointer"]["bin"] == "top left"
    f = loc["partitions"]["frame"]["pointer"]
    assert f["bin"] == "7" and f["t_s"] == 1.75


def test_a_local_excess_is_found_under_a_twin_whose_noise_is_too_high_everywhere():
    """The twin's residuals 1.3x the real ones everywhere (its noise model off) and one band of the
    real run 2x its level: the band is pointed at, the even level read as the ratio."""
    rng = np.random.default_rng(9)
    cam = _camera()
    real = _profile(rng, sigma=0.3 / 1.3)
    u = cam.time_of_pixel(np.c_[real["col"], real["row"]]) / cam.readout_time_s
    real["r"][u >= 0.875] *= 2.0
    loc = RL.residual_location(real, _twins(10), cam)
    assert loc["excess_ratio"] < 0.9
    assert loc["partitions"]["scanline"]["pointer"]["bin"] == "0.875-1"


def test_even_inflation_and_no_excess_point_nowhere():
    rng = np.random.default_rng(5)
    cam = _camera()
    real = _profile(rng, sigma=0.45)                # 1.5x the twin's noise everywhere
    loc = RL.residual_location(real, _twins(6), cam)
    assert loc["excess_ratio"] == pytest.approx(1.5, rel=0.1)
    assert all(v["pointer"] is None for v in loc["partitions"].values())
    assert "evenly over readout, image and frames" in loc["summary"]
    same = RL.residual_location(_profile(np.random.default_rng(7)), _twins(8), cam)
    assert same["excess_ratio"] == pytest.approx(1.0, abs=0.05)
    assert all(v["pointer"] is None for v in same["partitions"].values())
    assert RL.residual_location(None, _twins(8), cam)["partitions"] == {}
    # a band 1.25x the rest, what SIFT's content dependence leaves on clean renders: not pointed at,
    # unless the rule is read with a lower threshold (locate re-reads saved bins)
    bumped = _profile(np.random.default_rng(11))
    u = cam.time_of_pixel(np.c_[bumped["col"], bumped["row"]]) / cam.readout_time_s
    bumped["r"][(u >= 0.5) & (u < 0.625)] *= 1.25
    loc = RL.residual_location(bumped, _twins(12), cam)
    assert loc["partitions"]["scanline"]["pointer"] is None
    again = RL.locate({k: v["bins"] for k, v in loc["partitions"].items()}, loc["excess_ratio"], min_relative=1.1)
    assert again["partitions"]["scanline"]["pointer"]["bin"] == "0.5-0.625"


def test_a_timing_signature_along_the_image_motion_is_pointed_at():
    """A band whose residuals lean along the image motion (a timing error's displacement) is pointed at;
    the same band with its residuals only larger (content) is not."""
    rng = np.random.default_rng(13)
    cam = _camera()
    twins = []
    for k in range(3):
        t = _profile(np.random.default_rng([14, k]))
        t["along"] = t["r"][:, 0].copy()
        twins.append(t)
    real = _profile(rng)
    u = cam.time_of_pixel(np.c_[real["col"], real["row"]]) / cam.readout_time_s
    band = u >= 0.875
    real["along"] = real["r"][:, 0].copy()
    bigger = dict(real, along=np.where(band, 2.0 * real["along"], real["along"]))
    assert RL.residual_location(bigger, twins, cam)["along_motion"]["pointer"] is None
    real["along"][band] += 0.15
    loc = RL.residual_location(real, twins, cam)
    p = loc["along_motion"]["pointer"]
    assert p is not None and p["bin"] == "0.875-1" and p["t"] > RL.MIN_T_ALONG
    assert "along" not in loc["summary"]          # not specific on clean renders yet: kept out of the summary
    del real["along"]
    assert "along_motion" not in RL.residual_location(real, twins, cam)
