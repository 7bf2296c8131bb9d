"""Optical flow as the RGB branch's input (``data.rgb_input = "flow"``), on real TUM frames (fr1/desk's first nine).

Expected values come from OpenCV directly (a known shift of a real frame, DIS on the raw PNGs), not from the kit.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from paper_repro import data
from paper_repro.config import AugmentConfig
from paper_repro.data.dataset import REVERSE_FLOW
from paper_repro.data.flow import FlowComputer, flip_flow
from paper_repro.errors import ConfigError
from paper_repro.tum.files import read_frame_list

from .conftest import FLOW_HW, REPO, cut_groundtruth, flow_config

BASE = REPO / "experiments" / "base.toml"
H, W = FLOW_HW


def _rgb(path: Path) -> np.ndarray:
    return np.ascontiguousarray(cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1])


def test_flow_of_a_shifted_frame_is_the_shift_in_network_pixels(desk):
    frame = _rgb(sorted((desk / "rgb").iterdir())[0])
    dx, dy = 6.0, -4.0  # pixels of the 640x480 frame
    shifted = cv2.warpAffine(frame, np.float32([[1, 0, dx], [0, 1, dy]]), (640, 480), borderMode=cv2.BORDER_REFLECT)
    flow = FlowComputer("medium", H, W)(frame, shifted)
    assert flow.shape == (H, W, 2) and flow.dtype == np.float32
    inner = flow[8:-8, 8:-8].reshape(-1, 2)
    np.testing.assert_allclose(np.median(inner, axis=0), [dx * W / 640, dy * H / 480], atol=0.02)
    # A frame to itself: no flow.
    assert np.abs(FlowComputer("medium", H, W)(frame, frame)).max() < 0.05


def test_mirrored_frames_have_the_mirrored_flow(desk):
    files = sorted((desk / "rgb").iterdir())
    a, b = _rgb(files[0]), _rgb(files[3])  # two 10 Hz frames of fr1/desk: a few pixels of motion
    computer = FlowComputer("medium", H, W)
    flow = computer(a, b)
    mirrored = computer(np.ascontiguousarray(a[:, ::-1]), np.ascontiguousarray(b[:, ::-1]))
    assert np.abs(flow).mean() > 1.0  # the frames move, so a wrong sign or side cannot pass
    assert np.abs(mirrored - flip_flow(flow)).mean() < 0.1 * np.abs(flow).mean()
    assert np.abs(mirrored - flow).mean() > 0.5 * np.abs(flow).mean()


def test_unknown_preset_is_refused():
    with pytest.raises(ValueError, match="flow preset must be one of ultrafast, fast, medium"):
        FlowComputer("slow", H, W)
    with pytest.raises(ValueError, match="finest_scale must be 0 or more"):
        FlowComputer("medium", H, W, finest_scale=-1)
    with pytest.raises(ValueError, match="gradient_iterations must be 1 or more"):
        FlowComputer("medium", H, W, gradient_iterations=0)
    with pytest.raises(ValueError, match="refinement_iterations must be 0 or more"):
        FlowComputer("medium", H, W, refinement_iterations=-1)


def test_dis_iterations_are_opencvs_and_reach_the_cache_key(desk):
    """data.flow_gradient_iterations and data.flow_refinement_iterations: OpenCV's setters, bit-equal to DIS called
    directly; each joins the cache key only where it is set."""
    files = sorted((desk / "rgb").iterdir())
    a, b = _rgb(files[0]), _rgb(files[3])
    gray_a, gray_b = (cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (a, b))
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    dis.setFinestScale(0)
    dis.setGradientDescentIterations(50)
    dis.setVariationalRefinementIterations(0)
    expected = dis.calc(gray_a, gray_b, None)
    pre = data.Preprocessing(480, 640, 10.0, "flow", "medium", 0, 50, 0)
    np.testing.assert_array_equal(pre.flow_computer()(a, b), expected)
    own = data.Preprocessing(480, 640, 10.0, "flow", "medium", 0).flow_computer()(a, b)
    assert np.abs(own - expected).mean() > 0.01  # the settings change the flow
    assert pre.key_fields()["flow_gradient_iterations"] == 50 and pre.key_fields()["flow_refinement_iterations"] == 0
    plain = data.Preprocessing(480, 640, 10.0, "flow", "medium", 0).key_fields()
    assert "flow_gradient_iterations" not in plain and "flow_refinement_iterations" not in plain
    assert "flow_refinement_iterations" not in dataclasses.replace(pre, rgb_input="frames").key_fields()


def test_finest_scale_is_opencvs_and_zero_refines_on_the_full_frame(desk):
    files = sorted((desk / "rgb").iterdir())
    a, b = _rgb(files[0]), _rgb(files[3])
    gray_a, gray_b = (cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (a, b))
    for scale in (None, 0):
        dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        if scale is not None:
            dis.setFinestScale(scale)
        expected = dis.calc(gray_a, gray_b, None)  # OpenCV directly, on the full frames
        np.testing.assert_array_equal(FlowComputer("medium", 480, 640, finest_scale=scale)(a, b), expected)
    # The preset's own level (1) and the full frame (0) give different flows: the setting reaches DIS.
    coarse, fine = (FlowComputer("medium", 480, 640, finest_scale=s)(a, b) for s in (1, 0))
    np.testing.assert_array_equal(coarse, FlowComputer("medium", 480, 640)(a, b))
    assert np.abs(fine - coarse).mean() > 0.01


def test_cache_holds_both_flows_of_consecutive_frames_and_windows_hand_them_out(desk, tmp_path):
    cfg = flow_config(tmp_path)
    s = data.load_sequence_samples(desk, cfg, name="desk")
    pre = data.Preprocessing.from_config(cfg)
    cache = data.build_frame_cache(s, pre, cfg.data.cache_dir)
    n = len(s.frame_stamps_s)
    assert cache.flow is not None and cache.flow_reverse is not None
    assert cache.flow.shape == cache.flow_reverse.shape == (n - 1, H, W, 2) and cache.flow.dtype == np.float16
    computer = FlowComputer(cfg.data.flow_preset, H, W)
    frames = [_rgb(desk / f) for f in s.rgb_files]
    for k in range(n - 1):
        np.testing.assert_allclose(cache.flow[k], computer(frames[k], frames[k + 1]), atol=2e-3, rtol=1e-3)
        np.testing.assert_allclose(cache.flow_reverse[k], computer(frames[k + 1], frames[k]), atol=2e-3, rtol=1e-3)
    # A cache of frames has the key it had before flow existed, and another folder than the flow cache.
    frames_pre = dataclasses.replace(pre, rgb_input="frames")
    assert "rgb_input" not in frames_pre.key_fields() and pre.key_fields()["rgb_input"] == "flow"
    # The finest scale joins the key only where it is set (caches of the preset's own keep their keys).
    fine_pre = dataclasses.replace(pre, flow_finest_scale=0)
    assert pre.flow_finest_scale is None and "flow_finest_scale" not in pre.key_fields()
    assert fine_pre.key_fields()["flow_finest_scale"] == 0
    assert "flow_finest_scale" not in dataclasses.replace(fine_pre, rgb_input="frames").key_fields()
    frames_cache = data.build_frame_cache(s, frames_pre, cfg.data.cache_dir)
    assert frames_cache.flow is None and frames_cache.folder != cache.folder
    # Windows: the RGB branch's input is each pair's flow, float32, and the flow back beside it.
    source = data.WindowSource([s], [cache], 2, ("rgb", "depth"))
    for start in (0, 1):
        w = source.window_arrays(0, start)
        assert w["rgb"].shape == (2, H, W, 2) and w["rgb"].dtype == np.float32
        first = s.pair_first[start : start + 2]
        np.testing.assert_array_equal(w["rgb"], np.asarray(cache.flow)[first].astype(np.float32))
        np.testing.assert_array_equal(w[REVERSE_FLOW], np.asarray(cache.flow_reverse)[first].astype(np.float32))
        lean = source.window_arrays(0, start, reverse_flow=False)  # prediction's: no flow back
        assert REVERSE_FLOW not in lean and set(lean) == set(w) - {REVERSE_FLOW}
        np.testing.assert_array_equal(lean["rgb"], w["rgb"])
    with pytest.raises(ValueError, match="the cache holds the flow of consecutive frames; step 2"):
        source.window_arrays(0, 0, 1, step=2)


def test_training_frames_read_the_cache_of_every_frame_where_they_are_a_run_of_them(desk, tmp_path):
    # Every 30 Hz frame; the ground truth of the first two cut, so training keeps frames 2-8 and prediction 0-8.
    folder = tmp_path / "late"
    shutil.copytree(desk, folder)
    stamps = read_frame_list(desk / "rgb.txt").timestamps_s
    cut_groundtruth(desk / "groundtruth.txt", folder / "groundtruth.txt", 0.0, stamps[2] - 0.005)
    cfg = flow_config(tmp_path, "data.frame_rate_hz=30.0")
    train = data.load_sequence_samples(folder, cfg)
    every = data.load_prediction_samples(folder, cfg)
    assert len(every.rgb_files) == 9 and train.rgb_files == every.rgb_files[2:]
    assert data.frames_offset(train, every) == 2 and data.frames_offset(every, train) is None
    shared = data.training_frame_cache(train, cfg)
    pre = data.Preprocessing.from_config(cfg)
    assert shared.folder == data.build_frame_cache(every, pre, cfg.data.cache_dir).folder
    assert len(list(Path(cfg.data.cache_dir).iterdir())) == 1  # one cache, one flow computation per frame pair
    own = data.build_frame_cache(train, pre, tmp_path / "own")  # what training read before the caches were shared
    assert shared.flow is not None and own.flow is not None and shared.flow_reverse is not None
    assert shared.rgb.shape[0] == 7 and shared.flow.shape[0] == 6
    for name in ("rgb", "depth_units", "flow", "flow_reverse"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(own, name), err_msg=name)
    # A ground-truth gap that drops frames 3-5 from training: not a run of the frames, so a cache of its own, whose
    # flow steps from frame 2 straight to frame 6.
    gapped = tmp_path / "gapped"
    shutil.copytree(desk, gapped)
    cut_groundtruth(desk / "groundtruth.txt", gapped / "groundtruth.txt", stamps[4] - 0.055, stamps[4] + 0.055)
    train = data.load_sequence_samples(gapped, cfg)
    assert len(train.rgb_files) == 6 and data.frames_offset(train, data.load_prediction_samples(gapped, cfg)) is None
    alone = data.training_frame_cache(train, cfg)
    assert alone.folder == data.build_frame_cache(train, pre, cfg.data.cache_dir).folder
    assert alone.flow is not None and alone.flow.shape[0] == 5
    computer = FlowComputer(cfg.data.flow_preset, H, W)
    jump = computer(_rgb(gapped / train.rgb_files[2]), _rgb(gapped / train.rgb_files[3]))
    np.testing.assert_allclose(alone.flow[2], jump, atol=2e-3, rtol=1e-3)


def test_cache_workers_build_the_same_cache_as_one_process(desk, tmp_path, monkeypatch):
    # Runs of two frames: four forked workers' runs meet inside the sequence, each redoing its first pair's flow.
    monkeypatch.setattr("paper_repro.data.frame_cache.CACHE_RUN_FRAMES", 2)
    cfg = flow_config(tmp_path, "data.frame_rate_hz=30.0")
    s = data.load_prediction_samples(desk, cfg)
    pre = data.Preprocessing.from_config(cfg)
    one = data.build_frame_cache(s, pre, tmp_path / "one", 1)
    four = data.build_frame_cache(s, pre, tmp_path / "four", 4)
    assert one.flow is not None and one.flow.shape[0] == len(s.rgb_files) - 1 == 8
    assert (np.abs(np.asarray(four.flow, np.float32)).max(axis=(1, 2, 3)) > 0.1).all()  # every pair written (it moves)
    for name in ("rgb", "depth_units", "flow", "flow_reverse"):
        np.testing.assert_array_equal(getattr(four, name), getattr(one, name), err_msg=name)
    computer = FlowComputer(cfg.data.flow_preset, H, W)
    for k in (1, 2, 3):  # pairs across the runs' seams (frames 1|2 and 3|4) and inside one
        np.testing.assert_allclose(
            four.flow[k], computer(_rgb(desk / s.rgb_files[k]), _rgb(desk / s.rgb_files[k + 1])), atol=2e-3, rtol=1e-3
        )


def _flow_window(rng) -> dict[str, np.ndarray]:
    return {
        "rgb": rng.normal(0, 2, (3, H, W, 2)).astype(np.float32),
        REVERSE_FLOW: rng.normal(0, 2, (3, H, W, 2)).astype(np.float32),
        "depth": rng.uniform(0.5, 4, (3, H, W, 2)).astype(np.float32),
        "pose": rng.normal(0, 0.02, (3, 6)).astype(np.float32),
    }


def test_augmenting_a_flow_window_mirrors_and_reverses_the_flow(rng):
    w = _flow_window(rng)
    flip = data.augment_window(w, np.random.default_rng(0), AugmentConfig(flip_prob=1.0), "rotvec")
    np.testing.assert_array_equal(flip["rgb"], flip_flow(w["rgb"]))
    np.testing.assert_array_equal(flip[REVERSE_FLOW], flip_flow(w[REVERSE_FLOW]))
    np.testing.assert_array_equal(flip["depth"], w["depth"][:, :, ::-1])
    rev = data.augment_window(w, np.random.default_rng(0), AugmentConfig(reverse_prob=1.0), "rotvec")
    np.testing.assert_array_equal(rev["rgb"], w[REVERSE_FLOW][::-1])  # pair j of the reversed window: (b, a)
    np.testing.assert_array_equal(rev[REVERSE_FLOW], w["rgb"][::-1])
    np.testing.assert_array_equal(rev["depth"], w["depth"][::-1, ..., ::-1])
    # Photometric changes are for frames: the flow passes unchanged.
    photo = AugmentConfig(brightness=0.5, contrast=0.5, color=0.5, noise_sigma=5.0)
    same = data.augment_window(w, np.random.default_rng(0), photo, "rotvec")
    np.testing.assert_array_equal(same["rgb"], w["rgb"])


def test_flow_with_frame_steps_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="it needs train.augment.frame_steps"):
        flow_config(tmp_path, "train.augment.frame_steps=[1, 2]")
    with pytest.raises(ConfigError, match="data.rgb_input must be one of 'frames', 'flow'"):
        flow_config(tmp_path, 'data.rgb_input="sift"')
