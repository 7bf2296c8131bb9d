"""tools/opencv_at_network_size.py: OpenCV's odometry on the networks' resized frames, scored like a network."""

from __future__ import annotations

import importlib.util
import json
import shutil

import numpy as np
import pytest

from paper_repro.tum.sequences import CAMERAS

from .conftest import REPO


def _tool():
    spec = importlib.util.spec_from_file_location(
        "opencv_at_network_size", REPO / "tools" / "opencv_at_network_size.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scaled_camera_matrix_keeps_pixel_centres():
    k = _tool().scaled_matrix(CAMERAS["fr1"], 64, 96)
    assert k[0, 0] == pytest.approx(CAMERAS["fr1"].fx * 96 / 640) and k[1, 1] == pytest.approx(
        CAMERAS["fr1"].fy * 64 / 480
    )
    # the image centre (319.5, 239.5) of 640x480 maps to the centre (47.5, 31.5) of 96x64
    assert (k[0, 2] - 47.5) / (96 / 640) == pytest.approx(CAMERAS["fr1"].cx - 319.5, abs=1e-4)
    assert (k[1, 2] - 31.5) / (64 / 480) == pytest.approx(CAMERAS["fr1"].cy - 239.5, abs=1e-4)
    np.testing.assert_allclose(_tool().scaled_matrix(CAMERAS["fr2"], 480, 640), CAMERAS["fr2"].matrix, rtol=1e-6)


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
