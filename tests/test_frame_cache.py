"""The on-disk frame cache (paper_repro.data.frame_cache) on real TUM frames (fr1/desk's first nine): one cache per
sequence shared by training and prediction, and the same values from one process or several."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np

from paper_repro import data
from paper_repro.config import load_experiment
from paper_repro.tum.files import read_frame_list

from .conftest import REPO, cut_groundtruth


def _config(tmp: Path, *extra: str):
    return load_experiment(
        REPO / "experiments" / "base.toml",
        [
            f'data.root="{tmp}"',
            f'data.cache_dir="{tmp / "cache"}"',
            "data.image_height=64",
            "data.image_width=96",
            *extra,
        ],
    )


def _rgb(path: Path) -> np.ndarray:
    return np.ascontiguousarray(cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1])


def test_training_frames_read_the_cache_of_every_frame_where_they_are_a_run_of_them(desk, tmp_path):
    # Every 30 Hz frame; the ground truth of the first two cut, so training keeps frames 2-8 and prediction 0-8.
    folder = tmp_path / "late"
    shutil.copytree(desk, folder)
    stamps = read_frame_list(desk / "rgb.txt").timestamps_s
    cut_groundtruth(desk / "groundtruth.txt", folder / "groundtruth.txt", 0.0, stamps[2] - 0.005)
    cfg = _config(tmp_path, "data.frame_rate_hz=30.0")
    train = data.load_sequence_samples(folder, cfg)
    every = data.load_prediction_samples(folder, cfg)
    assert len(every.rgb_files) == 9 and train.rgb_files == every.rgb_files[2:]
    assert data.frames_offset(train, every) == 2 and data.frames_offset(every, train) is None
    shared = data.training_frame_cache(train, cfg)
    pre = data.Preprocessing.from_config(cfg)
    assert shared.folder == data.build_frame_cache(every, pre, cfg.data.cache_dir).folder
    assert len(list(Path(cfg.data.cache_dir).iterdir())) == 1  # one cache, each frame decoded once
    own = data.build_frame_cache(train, pre, tmp_path / "own")  # what training read before the caches were shared
    assert shared.rgb.shape[0] == 7
    for name in ("rgb", "depth_units"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(own, name), err_msg=name)
    # A ground-truth gap that drops frames 3-5 from training: not a run of the frames, so a cache of its own.
    gapped = tmp_path / "gapped"
    shutil.copytree(desk, gapped)
    cut_groundtruth(desk / "groundtruth.txt", gapped / "groundtruth.txt", stamps[4] - 0.055, stamps[4] + 0.055)
    train = data.load_sequence_samples(gapped, cfg)
    assert len(train.rgb_files) == 6 and data.frames_offset(train, data.load_prediction_samples(gapped, cfg)) is None
    alone = data.training_frame_cache(train, cfg)
    assert alone.folder == data.build_frame_cache(train, pre, cfg.data.cache_dir).folder
    assert alone.rgb.shape[0] == 6
    np.testing.assert_array_equal(alone.rgb[3], data.preprocess_rgb(_rgb(gapped / train.rgb_files[3]), pre))


def test_cache_workers_build_the_same_cache_as_one_process(desk, tmp_path, monkeypatch):
    # Runs of two frames: four forked workers' runs meet inside the sequence.
    monkeypatch.setattr("paper_repro.data.frame_cache.CACHE_RUN_FRAMES", 2)
    cfg = _config(tmp_path, "data.frame_rate_hz=30.0")
    s = data.load_prediction_samples(desk, cfg)
    pre = data.Preprocessing.from_config(cfg)
    one = data.build_frame_cache(s, pre, tmp_path / "one", 1)
    four = data.build_frame_cache(s, pre, tmp_path / "four", 4)
    assert one.rgb.shape[0] == len(s.rgb_files) == 9
    for name in ("rgb", "depth_units"):
        np.testing.assert_array_equal(getattr(four, name), getattr(one, name), err_msg=name)
    for k in (1, 2, 3, 8):  # frames across the runs' seams and the last
        np.testing.assert_array_equal(four.rgb[k], data.preprocess_rgb(_rgb(desk / s.rgb_files[k]), pre))
