"""tools/opencv_at_network_size.py: OpenCV's odometry on the networks' resized frames, scored like a network."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from paper_repro.baselines.opencv_rgbd import RGBDOdometry
from paper_repro.tum.sequences import CAMERAS

from .conftest import REPO, load_tool


def _tool():
    return load_tool("opencv_at_network_size")


def test_a_resized_camera_keeps_pixel_centres():
    fr1 = CAMERAS["fr1"]
    small = fr1.resized(64, 96)
    assert (small.width, small.height) == (96, 64)
    assert small.fx == pytest.approx(fr1.fx * 96 / 640) and small.fy == pytest.approx(fr1.fy * 64 / 480)
    # the image centre (319.5, 239.5) of 640x480 maps to the centre (47.5, 31.5) of 96x64
    assert (small.cx - 47.5) / (96 / 640) == pytest.approx(fr1.cx - 319.5, abs=1e-9)
    assert (small.cy - 31.5) / (64 / 480) == pytest.approx(fr1.cy - 239.5, abs=1e-9)
    assert CAMERAS["fr2"].resized(480, 640) == CAMERAS["fr2"]
    np.testing.assert_allclose(small.resized(480, 640).matrix, fr1.matrix, rtol=1e-12)


def test_real_fr1_desk_frames_at_network_size(tum, tmp_path, capsys):
    root = tmp_path / "tum"
    shutil.copytree(tum / "fr1_desk_first9", root / "freiburg1_desk")  # a registry name: fr1's camera
    profile = tmp_path / "probe.toml"
    profile.write_text(
        f'base = "{REPO / "experiments" / "base.toml"}"\n[data]\nroot = "{root}"\nimage_height = 64\nimage_width = 96\n'
    )
    assert _tool().main(["--experiment", str(profile), "--out", str(tmp_path / "out"), "freiburg1_desk"]) == 0
    report = json.loads((tmp_path / "out" / "opencv.json").read_text())
    r = report["sequences"]["freiburg1_desk"]
    assert r["size"] == [64, 96] and r["frames"] == 4 and report["data_source"] == "tum"
    for mode in ("RGB_DEPTH", "DEPTH", "RGB"):
        assert {"ate_rmse_m", "rpe_trans_m", "rpe_rot_deg", "gain_translation", "failed_pairs"} <= set(r[mode])
        assert np.isfinite(r[mode]["ate_rmse_m"])
    assert r["zero motion"]["rpe_trans_m"] > 0.02  # fr1/desk moves centimetres per 10 Hz pair
    assert "RGB_DEPTH" in capsys.readouterr().out


def test_odometry_kind_is_checked():
    with pytest.raises(ValueError, match="kind must be one of RGB_DEPTH, DEPTH, RGB. Received: kind='ICP'"):
        RGBDOdometry(CAMERAS["fr1"], "ICP")
