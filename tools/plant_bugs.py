"""Plant plausible bugs one at a time in a copy of the kit and check that the fast tests named for each catch it.

``make plant-bugs`` (off the fast tier: one pytest run per plant). Each plant is an exact text replacement in one
file of the kit (library code or a profile), which must occur there exactly once: the data path (issue 18) and the
checks that guard a result (issue 42: the checkpoint kept, the split-leak check, the calibration's data, download
verification, the depth range, association ties, texture pools, pretraining data, honest columns, output paths).

The working tree (tracked files and untracked ones git does not ignore) is copied into a temporary folder beside a
link to the checkout's ``../shared``, so the profiles' ``../shared`` paths resolve as in the checkout; the working
tree itself is never touched. First the tests named by the chosen plants run on the unplanted copy and must pass
(a test red there would make a plant look caught). Then each plant is applied, its tests run (``-m "not slow" -x``:
fast tests only, stopping at the first red one) and the file restored. A plant its tests do not catch, or whose
text no longer occurs exactly once (stale), is a failure of this script (exit status 1). The table printed at the
end names, per plant, the first red test and why it is red.

    python tools/plant_bugs.py                 # every plant
    python tools/plant_bugs.py 1a x9 ck1       # some of them
    python tools/plant_bugs.py --json FILE     # the table as JSON too

The test suite checks only this table's shape (``tests/test_plant_bugs.py``: ids, files, test paths), never the
texts: a line rewritten with the same behaviour makes its plant stale here, and fails no test of ``make test``;
update the plant's text.
"""

# ruff: noqa: E501  (the planted lines are quoted whole)
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# (id, what, file, old text, planted text, fast tests that must turn red: files or test ids)
BUGS = [
    (
        "1a",
        "train/loop.py: RGB mean from the test split's caches",
        "paper_repro/train/loop.py",
        "    stats = data.input_statistics(samples, image_caches)\n",
        "    _test = data.load_split_samples(cfg, split_cfg.test)\n"
        "    _test_caches = [data.training_frame_cache(s, cfg, reverse=False) for s in _test] if needs_images else []\n"
        "    stats = data.input_statistics(samples, _test_caches)\n",
        ["tests/test_samples.py"],
    ),
    (
        "1b",
        "train/loop.py: IMU and pose statistics from the test split's samples",
        "paper_repro/train/loop.py",
        "    stats = data.input_statistics(samples, image_caches)\n",
        "    stats = data.input_statistics(data.load_split_samples(cfg, split_cfg.test), image_caches)\n",
        ["tests/test_samples.py"],
    ),
    (
        "1c",
        "train/loop.py: statistics over training + test sequences",
        "paper_repro/train/loop.py",
        "    stats = data.input_statistics(samples, image_caches)\n",
        "    _test = data.load_split_samples(cfg, split_cfg.test)\n"
        "    _test_caches = [data.training_frame_cache(s, cfg, reverse=False) for s in _test] if needs_images else []\n"
        "    stats = data.input_statistics(samples + _test, (image_caches + _test_caches) if needs_images else [])\n",
        ["tests/test_samples.py"],
    ),
    (
        "2",
        "data.py window_arrays: RGB pair = frame t twice",
        "paper_repro/data/dataset.py",
        'out["rgb"] = np.concatenate([frames[local], frames[local + step]], axis=-1)',
        'out["rgb"] = np.concatenate([frames[local], frames[local]], axis=-1)',
        ["tests/test_samples.py"],
    ),
    (
        "3a",
        "data.py window_arrays: depth decoded with 1/1000",
        "paper_repro/data/dataset.py",
        "frames *= np.float32(1.0 / DEPTH_UNITS_PER_M)",
        "frames *= np.float32(1.0 / 1000.0)",
        ["tests/test_samples.py"],
    ),
    (
        "3b",
        "data.py preprocess_depth_units: cache written at 1000 units/m",
        "paper_repro/data/frame_cache.py",
        "return np.rint(clipped * DEPTH_UNITS_PER_M).astype(np.uint16)",
        "return np.rint(clipped * 1000.0).astype(np.uint16)",
        ["tests/test_samples.py"],
    ),
    (
        "4a",
        "data.py window_arrays: IMU window one pair late",
        "paper_repro/data/dataset.py",
        "imu = s.pair_imu[start : start + t * step]",
        "imu = s.pair_imu[start + 1 : start + t * step + 1]",
        ["tests/test_samples.py"],
    ),
    (
        "4b",
        "data.py load_sequence_samples: IMU windows one frame period late",
        "paper_repro/data/samples.py",
        "imu_windows(imu, stamps[first], stamps[first + 1], samples_per_pair, source=str(imu_path))",
        "imu_windows(imu, stamps[first] + 1 / cfg.data.frame_rate_hz, stamps[first + 1] + 1 / cfg.data.frame_rate_hz, samples_per_pair, source=str(imu_path))",
        ["tests/test_samples.py"],
    ),
    (
        "4c",
        "data.py load_prediction_samples: IMU windows one frame period late",
        "paper_repro/data/samples.py",
        "index, has_imu = imu_window_indices(bridged.imu, stamps[first], stamps[first + 1], samples_per_pair)",
        "index, has_imu = imu_window_indices(bridged.imu, stamps[first] + 1 / cfg.data.frame_rate_hz, stamps[first + 1] + 1 / cfg.data.frame_rate_hz, samples_per_pair)",
        ["tests/test_gaps.py", "tests/test_odometry.py"],
    ),
    (
        "5",
        "scoring/trajectory_errors.py: association window 10x --max-diff",
        "paper_repro/scoring/trajectory_errors.py",
        "pairs = associate(gt.timestamps_s, est.timestamps_s, max_difference_s=max_diff_s)",
        "pairs = associate(gt.timestamps_s, est.timestamps_s, max_difference_s=10 * max_diff_s)",
        ["tests/test_evaluate.py"],
    ),
    (
        "6",
        "imu/synthesis.py: sigma_gyro applied to the accelerometer",
        "paper_repro/imu/synthesis.py",
        "imu.accel_mps2 + bias_acc + config.sigma_acc * noise[:, :3]",
        "imu.accel_mps2 + bias_acc + config.sigma_gyro * noise[:, :3]",
        ["tests/test_imu.py"],
    ),
    (
        "7a",
        "scoring/trajectory_errors.py: rpe_trans_m_per_s = the rotation figure",
        "paper_repro/scoring/trajectory_errors.py",
        'metrics["rpe_trans_m_per_s"] = per_second.trans_rmse_m',
        'metrics["rpe_trans_m_per_s"] = per_second.rot_rmse_deg',
        ["tests/test_evaluate.py"],
    ),
    (
        "7b",
        "scoring/trajectory_errors.py: ate_mean_m = the median",
        "paper_repro/scoring/trajectory_errors.py",
        '"ate_mean_m": ate.ate_mean_m,',
        '"ate_mean_m": ate.ate_median_m,',
        ["tests/test_evaluate.py"],
    ),
    # extra plausible bugs of the same kinds and in the newer code
    (
        "x1",
        "data.py pair_targets: T_{i+1}^-1 T_i (order reversed)",
        "paper_repro/data/samples.py",
        "rel = geometry.invert(poses[first[ok]]) @ poses[first[ok] + step]",
        "rel = geometry.invert(poses[first[ok] + step]) @ poses[first[ok]]",
        ["tests/test_samples.py"],
    ),
    (
        "x2",
        "data.py select_frames: always the later candidate",
        "paper_repro/data/samples.py",
        "k = min(candidates, key=lambda c: abs(stamps_s[c] - target))",
        "k = max(candidates)",
        ["tests/test_data_windows.py", "tests/test_samples.py"],
    ),
    (
        "x3",
        "data.py input_statistics: pairs without IMU kept",
        "paper_repro/data/dataset.py",
        "usable = [s.pair_has_target & np.isfinite(s.pair_imu).all(axis=(1, 2)) for s in samples]",
        "usable = [s.pair_has_target for s in samples]",
        ["tests/test_samples.py"],
    ),
    (
        "x4",
        "data.py: frame ground-truth coverage at 10x max_gap_s (prediction)",
        "paper_repro/data/samples.py",
        "        covered = _covered(frame_stamps, gt.timestamps_s, cfg.imu.max_gap_s)\n",
        "        covered = _covered(frame_stamps, gt.timestamps_s, 10 * cfg.imu.max_gap_s)\n",
        ["tests/test_gaps.py", "tests/test_odometry.py"],
    ),
    (
        "x5",
        "scoring/relative_poses.py: relative motions chained the wrong way round",
        "paper_repro/scoring/relative_poses.py",
        "rel[pair_first] = geometry.vector_to_pose(rel_vectors, rotation)",
        "rel[pair_first] = geometry.invert(geometry.vector_to_pose(rel_vectors, rotation))",
        ["tests/test_odometry.py"],
    ),
    (
        "x6",
        "scoring/sequence_estimate.py: fallback ignored for pairs without IMU",
        "paper_repro/scoring/sequence_estimate.py",
        "rel[missing] = predict_relative(fallback_model, fb_source, 0, cfg.train.window, cfg.predict.batch_size)[missing]",
        "rel[missing] = 0.0",
        ["tests/test_odometry.py"],
    ),
    (
        "x7",
        "report/metrics.py: evaluate-all ignores evaluate.max_diff_s",
        "paper_repro/report/metrics.py",
        "**evaluate_trajectory(gt, read_trajectory(path), cfg.evaluate.max_diff_s),",
        "**evaluate_trajectory(gt, read_trajectory(path)),",
        ["tests/test_evaluate.py"],
    ),
    (
        "x8",
        "tum/files.py rows_between: lower bound exclusive",
        "paper_repro/tum/files.py",
        'rows = [r for r in rows if lo <= float(r.replace(",", " ").split()[0]) <= hi]',
        'rows = [r for r in rows if lo < float(r.replace(",", " ").split()[0]) <= hi]',
        ["tests/test_report.py"],
    ),
    (
        "x9",
        "baselines/opencv_rgbd.py: OpenCV's Rt returned as is",
        "paper_repro/baselines/opencv_rgbd.py",
        "return np.linalg.inv(np.asarray(rt, dtype=np.float64))",
        "return np.asarray(rt, dtype=np.float64)",
        ["tests/test_synth.py::test_odometry_wrapper_returns_the_kits_relative_pose_convention"],
    ),
    (
        "x10",
        "motion.py robot: drives backwards along its optical axis",
        "paper_repro/motion.py",
        "velocity = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), np.zeros(n)], axis=1)",
        "velocity = np.stack([-speed * np.cos(yaw), -speed * np.sin(yaw), np.zeros(n)], axis=1)",
        ["tests/test_study.py"],
    ),
    (
        "x11",
        "motion.py: yaw sign flipped (turning against its heading)",
        "paper_repro/motion.py",
        'world = Rotation.from_euler("ZY", np.stack([yaw, -pitch], axis=1))',
        'world = Rotation.from_euler("ZY", np.stack([-yaw, -pitch], axis=1))',
        ["tests/test_study.py"],
    ),
    (
        "x14",
        "motion.py: pitch sign flipped (hand-held looks up)",
        "paper_repro/motion.py",
        'world = Rotation.from_euler("ZY", np.stack([yaw, -pitch], axis=1))',
        'world = Rotation.from_euler("ZY", np.stack([yaw, pitch], axis=1))',
        ["tests/test_study.py"],
    ),
    (
        "x12",
        "imu/synthesis.py add_noise: gyro bias added to the accelerometer",
        "paper_repro/imu/synthesis.py",
        "imu.gyro_radps + bias_gyro + config.sigma_gyro * noise[:, 3:]",
        "imu.gyro_radps + bias_acc + config.sigma_gyro * noise[:, 3:]",
        ["tests/test_imu.py"],
    ),
    (
        "x13",
        "scoring/trajectory_errors.py: per-second RPE over 2 s",
        "paper_repro/scoring/trajectory_errors.py",
        "per_second = relative_pose_error(gt, est, delta_s=1.0, max_diff_s=max_diff_s)",
        "per_second = relative_pose_error(gt, est, delta_s=2.0, max_diff_s=max_diff_s)",
        ["tests/test_evaluate.py"],
    ),
    # issue 42: the checks that guard the result itself
    (
        "ck1",
        "train/keras_objects.py: best checkpoint in max mode (the highest validation loss kept)",
        "paper_repro/train/keras_objects.py",
        'path, monitor=monitor, mode="min", save_best_only=True, initial_value_threshold=best_so_far',
        'path, monitor=monitor, mode="max", save_best_only=True, initial_value_threshold=best_so_far',
        ["tests/test_best_checkpoint.py"],
    ),
    (
        "ck2",
        "train/loop.py: the checkpoint callback built in place, Keras' max mode",
        "paper_repro/train/loop.py",
        "callbacks.append(best_validation_checkpoint(best_path, CHECKPOINT_MONITOR, bar))",
        "callbacks.append(keras.callbacks.ModelCheckpoint(str(best_path), monitor=CHECKPOINT_MONITOR, mode='max', save_best_only=True, save_weights_only=True))",
        ["tests/test_best_checkpoint.py::test_a_trained_run_keeps_the_model_of_least_validation_loss"],
    ),
    (
        "ck3",
        "train/loop.py: the best checkpoint monitors the training loss",
        "paper_repro/train/loop.py",
        "callbacks.append(best_validation_checkpoint(best_path, CHECKPOINT_MONITOR, bar))",
        'callbacks.append(best_validation_checkpoint(best_path, "loss", bar))',
        ["tests/test_best_checkpoint.py::test_a_trained_run_keeps_the_model_of_least_validation_loss"],
    ),
    (
        "ck4",
        "train/validation.py: the best weights never loaded (the last epoch kept)",
        "paper_repro/train/validation.py",
        "        model.load_weights(str(best_path))\n",
        "        pass\n",
        ["tests/test_best_checkpoint.py::test_a_trained_run_keeps_the_model_of_least_validation_loss"],
    ),
    (
        "ck5",
        "train/run_folder.py best_epoch: nanargmax",
        "paper_repro/train/run_folder.py",
        "return int(np.nanargmin(np.where(np.isfinite(val), val, np.nan))) + 1",
        "return int(np.nanargmax(np.where(np.isfinite(val), val, np.nan))) + 1",
        ["tests/test_best_checkpoint.py"],
    ),
    (
        "ck6",
        "train/run_folder.py best_so_far: a resumed run's bar is the worst epoch's loss",
        "paper_repro/train/run_folder.py",
        "    epoch = best_epoch(val)\n    return None if epoch is None else val[epoch - 1]\n",
        "    finite = [v for v in val if v == v]\n    return max(finite) if finite else None\n",
        ["tests/test_best_checkpoint.py"],
    ),
    (
        "sp1",
        "report/check.py check_splits: stamps compared as numbers with strings (never equal)",
        "paper_repro/report/check.py",
        "                shared = rows & trows\n",
        "                shared = {float(r) for r in rows} & trows\n",
        [
            "tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span",
            "tests/test_study.py::test_split_check_fails_a_test_sequence_that_trains_in_another_split",
        ],
    ),
    (
        "sp2",
        "report/check.py _synthetic_rows: a span's end without the trajectory's first stamp",
        "paper_repro/report/check.py",
        '    rows = read_data_lines(path)\n    t0 = float(rows[0].split()[0])\n    end = float("inf") if entry.duration_s is None else t0 + entry.start_s + entry.duration_s\n',
        '    rows = read_data_lines(path)\n    t0 = float(rows[0].split()[0])\n    end = float("inf") if entry.duration_s is None else entry.start_s + entry.duration_s\n',
        [
            "tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span",
            "tests/test_study.py::test_split_check_fails_a_test_sequence_that_trains_in_another_split",
        ],
    ),
    (
        "sp3",
        "tum/files.py read_data_lines: the span's end exclusive (a span sharing only its last stamp passes)",
        "paper_repro/tum/files.py",
        'rows = [r for r in rows if lo <= float(r.replace(",", " ").split()[0]) <= hi]',
        'rows = [r for r in rows if lo <= float(r.replace(",", " ").split()[0]) < hi]',
        [
            "tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span",
            "tests/test_study.py::test_split_check_fails_a_test_sequence_that_trains_in_another_split",
        ],
    ),
    (
        "sp4",
        "report/check.py check_splits: only validation sequences compared with the tests",
        "paper_repro/report/check.py",
        "    used = {n for s in cfg.splits.values() for n in (*s.train, *s.validation)}\n",
        "    used = {n for s in cfg.splits.values() for n in s.validation}\n",
        [
            "tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span",
            "tests/test_study.py::test_split_check_fails_a_test_sequence_that_trains_in_another_split",
        ],
    ),
    (
        "sp5",
        "report/check.py check_splits: the name check compares the tests with themselves less themselves",
        "paper_repro/report/check.py",
        'require(not tests & used, f"test sequence(s) {sorted(tests & used)} also train or validate a network")',
        'require(not tests & used - tests, f"test sequence(s) {sorted(tests & used)} also train or validate a network")',
        [
            "tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span",
            "tests/test_study.py::test_split_check_fails_a_test_sequence_that_trains_in_another_split",
        ],
    ),
    (
        "sp6",
        "report/check.py check_splits: stamps compared only for TUM data",
        "paper_repro/report/check.py",
        '    if cfg.data.source == "synthetic":\n        test_rows =',
        '    if cfg.data.source == "tum":\n        test_rows =',
        [
            "tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span",
            "tests/test_study.py::test_split_check_fails_a_test_sequence_that_trains_in_another_split",
        ],
    ),
    (
        "sp7",
        "report/check.py _synthetic_rows: a generated motion's span without its ends",
        "paper_repro/report/check.py",
        "keep = (stamps >= t0 + entry.start_s) & (stamps <= end)",
        "keep = (stamps > t0 + entry.start_s) & (stamps < end)",
        ["tests/test_study.py::test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span"],
    ),
    (
        "ca1",
        "predict/calibrate.py: gains fitted on the split's test sequences",
        "paper_repro/predict/calibrate.py",
        "    sequences = cfg.split(split).validation\n",
        "    sequences = cfg.split(split).test\n",
        ["tests/test_calibration.py::test_calibrate_fits_the_validation_sequences_gain_never_the_tests"],
    ),
    (
        "ca2",
        "predict/calibrate.py: gains fitted on validation and test sequences",
        "paper_repro/predict/calibrate.py",
        "    sequences = cfg.split(split).validation\n",
        "    sequences = (*cfg.split(split).validation, *cfg.split(split).test)\n",
        ["tests/test_calibration.py::test_calibrate_fits_the_validation_sequences_gain_never_the_tests"],
    ),
    (
        "ca3",
        "predict/calibrate.py: gains fitted on validation and training sequences",
        "paper_repro/predict/calibrate.py",
        "    sequences = cfg.split(split).validation\n",
        "    sequences = (*cfg.split(split).train, *cfg.split(split).validation)\n",
        ["tests/test_calibration.py::test_calibrate_fits_the_validation_sequences_gain_never_the_tests"],
    ),
    (
        "ca4",
        "predict/calibrate.py: the regression the wrong way round (true on the estimate)",
        "paper_repro/predict/calibrate.py",
        "    gains, fitted = fit_gains(est, true, cfg.calibrate.min_gain)\n",
        "    gains, fitted = fit_gains(true, est, cfg.calibrate.min_gain)\n",
        ["tests/test_calibration.py::test_calibrate_fits_the_validation_sequences_gain_never_the_tests"],
    ),
    (
        "dl1",
        "tum/download/sequence.py: sha256 checked only for bytes fetched in this run (kept or whole archives accepted)",
        "paper_repro/tum/download/sequence.py",
        "        check_digest(info, archive, digest, root / CHECKSUMS_FILE)\n",
        "        if fetched:\n            check_digest(info, archive, digest, root / CHECKSUMS_FILE)\n",
        [
            "tests/test_download.py::test_an_archive_already_in_place_is_verified_before_it_is_used",
            "tests/test_download.py::test_a_whole_partial_file_of_other_bytes_is_refused_on_resume",
        ],
    ),
    (
        "dl2",
        "tum/download/sequence.py: an archive kept from an earlier run used without verification",
        "paper_repro/tum/download/sequence.py",
        "        digest = sha256_file(archive)\n        check_digest(info, archive, digest, root / CHECKSUMS_FILE)\n        contents = check_archive(archive, info)\n",
        "        digest = sha256_file(archive)\n        if fetched:  # a kept archive trusted\n            check_digest(info, archive, digest, root / CHECKSUMS_FILE)\n        contents = check_archive(archive, info)\n",
        [
            "tests/test_download.py::test_an_archive_already_in_place_is_verified_before_it_is_used",
            "tests/test_download.py::test_a_whole_partial_file_of_other_bytes_is_refused_on_resume",
        ],
    ),
    (
        "dl3",
        "tum/download/checksums.py: SHA256SUMS consulted under the partial file's name",
        "paper_repro/tum/download/checksums.py",
        "    recorded = read_checksums(checksums).get(archive.name)\n",
        '    recorded = read_checksums(checksums).get(archive.name + ".part")\n',
        [
            "tests/test_download.py::test_an_archive_already_in_place_is_verified_before_it_is_used",
            "tests/test_download.py::test_a_whole_partial_file_of_other_bytes_is_refused_on_resume",
        ],
    ),
    (
        "dl4",
        "tum/download/sequence.py: a refused archive is kept (the next run refuses it again, never re-fetches)",
        "paper_repro/tum/download/sequence.py",
        "    except DownloadError as e:\n        path.unlink(missing_ok=True)\n",
        "    except DownloadError as e:\n",
        [
            "tests/test_download.py::test_an_archive_already_in_place_is_verified_before_it_is_used",
            "tests/test_download.py::test_a_whole_partial_file_of_other_bytes_is_refused_on_resume",
        ],
    ),
    (
        "dp1",
        "data/frame_cache.py: depth clipped at the Kinect's nominal 8 m",
        "paper_repro/data/frame_cache.py",
        "    clipped = np.clip(depth_m, 0.0, pre.depth_clip_m)\n",
        "    clipped = np.clip(depth_m, 0.0, 8.0)\n",
        [
            "tests/test_samples.py::test_every_profile_clips_depth_at_the_papers_10_m",
            "tests/test_samples.py::test_depth_preprocessing_clips_at_10_m_and_keeps_no_measurement_at_0",
            "tests/test_samples.py::test_cached_windows_hold_depth_clipped_at_10_m",
        ],
    ),
    (
        "dp2",
        "data/frame_cache.py: depth clipped 5 mm above the bound",
        "paper_repro/data/frame_cache.py",
        "    clipped = np.clip(depth_m, 0.0, pre.depth_clip_m)\n",
        "    clipped = np.clip(depth_m, 0.0, pre.depth_clip_m + 0.005)\n",
        [
            "tests/test_samples.py::test_every_profile_clips_depth_at_the_papers_10_m",
            "tests/test_samples.py::test_depth_preprocessing_clips_at_10_m_and_keeps_no_measurement_at_0",
            "tests/test_samples.py::test_cached_windows_hold_depth_clipped_at_10_m",
        ],
    ),
    (
        "dp3",
        "data/frame_cache.py: depth not clipped above (only below 0)",
        "paper_repro/data/frame_cache.py",
        "    clipped = np.clip(depth_m, 0.0, pre.depth_clip_m)\n",
        "    clipped = np.maximum(depth_m, 0.0)\n",
        ["tests/test_samples.py::test_cached_windows_hold_depth_clipped_at_10_m"],
    ),
    (
        "dp4",
        "data/frame_cache.py: depth clipped from 0.1 m (no measurement becomes 0.1 m)",
        "paper_repro/data/frame_cache.py",
        "    clipped = np.clip(depth_m, 0.0, pre.depth_clip_m)\n",
        "    clipped = np.clip(depth_m, 0.1, pre.depth_clip_m)\n",
        [
            "tests/test_samples.py::test_every_profile_clips_depth_at_the_papers_10_m",
            "tests/test_samples.py::test_depth_preprocessing_clips_at_10_m_and_keeps_no_measurement_at_0",
            "tests/test_samples.py::test_cached_windows_hold_depth_clipped_at_10_m",
        ],
    ),
    (
        "dp5",
        "experiments/base.toml: depth_clip_m = 8.0",
        "experiments/base.toml",
        "depth_clip_m = 10.0 ",
        "depth_clip_m = 8.0 ",
        [
            "tests/test_samples.py::test_every_profile_clips_depth_at_the_papers_10_m",
            "tests/test_samples.py::test_depth_preprocessing_clips_at_10_m_and_keeps_no_measurement_at_0",
            "tests/test_samples.py::test_cached_windows_hold_depth_clipped_at_10_m",
        ],
    ),
    (
        "as1",
        "tum/associate.py: ties go to the later second stamp",
        "paper_repro/tum/associate.py",
        "order = np.lexsort((second[jj], first[ii], diff))",
        "order = np.lexsort((-second[jj], first[ii], diff))",
        ["tests/test_associate.py"],
    ),
    (
        "as2",
        "tum/associate.py: ties go to the later first stamp",
        "paper_repro/tum/associate.py",
        "order = np.lexsort((second[jj], first[ii], diff))",
        "order = np.lexsort((second[jj], -first[ii], diff))",
        ["tests/test_associate.py"],
    ),
    (
        "as3",
        "tum/associate.py: ties in the order the candidates were found (by index, not by stamp)",
        "paper_repro/tum/associate.py",
        "order = np.lexsort((second[jj], first[ii], diff))",
        'order = np.argsort(diff, kind="stable")',
        ["tests/test_associate.py"],
    ),
    (
        "as4",
        "tum/associate.py: ties by position in the lists, not by stamp",
        "paper_repro/tum/associate.py",
        "order = np.lexsort((second[jj], first[ii], diff))",
        "order = np.lexsort((jj, ii, diff))",
        ["tests/test_associate.py"],
    ),
    (
        "as5",
        "data/samples.py select_frames: of two equally close frames, the later",
        "paper_repro/data/samples.py",
        "k = min(candidates, key=lambda c: abs(stamps_s[c] - target))",
        "k = min(candidates[::-1], key=lambda c: abs(stamps_s[c] - target))",
        ["tests/test_data_windows.py::test_select_frames_takes_the_earlier_of_two_equally_close_frames"],
    ),
    # the newer guarding checks
    (
        "tp1",
        "texture_pools/ids.py check_pool_ids: an id in two pools refused only when twice in one pool",
        "paper_repro/texture_pools/ids.py",
        "            if image_id in owner:\n",
        "            if image_id in owner and owner[image_id] == role:\n",
        ["tests/test_texture_pools.py::test_malformed_pools_are_clear_errors"],
    ),
    (
        "tp2",
        "texture_pools/ids.py check_pool_ids: one scene's images allowed in two pools",
        "paper_repro/texture_pools/ids.py",
        "                if other[0] != role:\n                    raise ConfigError(",
        "                if other[0] != role and other[1] == image_id:\n                    raise ConfigError(",
        ["tests/test_texture_pools.py::test_malformed_pools_are_clear_errors"],
    ),
    (
        "tp3",
        "texture_pools/images.py pixel_overlaps: pixels compared within each pool only",
        "paper_repro/texture_pools/images.py",
        "            other = seen.setdefault(digest, (role, name))\n",
        "            other = seen.setdefault(digest + role, (role, name))\n",
        ["tests/test_texture_pools.py::test_two_pools_holding_the_same_pixels_are_refused"],
    ),
    (
        "tp4",
        "texture_pools/check.py _recording_of: a test recording's margins inside out",
        "paper_repro/texture_pools/check.py",
        "if lo - 1.0 <= stamp <= hi + 1.0",
        "if lo + 1.0 <= stamp <= hi - 1.0",
        ["tests/test_texture_pools.py::test_a_frame_stamped_within_a_second_of_a_test_recording_is_refused"],
    ),
    (
        "tp5",
        "texture_pools/check.py check_texture_pools: only 480x640 frames checked by pixels, shape transposed",
        "paper_repro/texture_pools/check.py",
        "        if i.decoded.shape[:2] == (480, 640)\n",
        "        if i.decoded.shape[:2] == (640, 480)\n",
        [
            "tests/test_texture_pools.py::test_a_renamed_copy_of_a_test_frame_is_refused_by_its_pixels",
            "tests/test_texture_pools.py::test_a_copy_of_a_frame_beside_a_test_trajectory_is_refused_by_its_pixels",
        ],
    ),
    (
        "tp6",
        "texture_pools/check.py recordings_of_tests: the profile's own test sequences left out",
        "paper_repro/texture_pools/check.py",
        '        if entry.role == "test" or entry.name in tests:\n            path = _trajectory_file(entry, lookup)\n',
        '        if entry.role == "test" and entry.name not in tests:\n            path = _trajectory_file(entry, lookup)\n',
        [
            "tests/test_texture_pools.py::test_a_frame_of_a_tum_test_sequence_is_refused",
            "tests/test_texture_pools.py::test_a_frame_stamped_within_a_second_of_a_test_recording_is_refused",
        ],
    ),
    (
        "tp7",
        "texture_pools/check.py _test_frame_files: the frames beside test trajectories not searched",
        "paper_repro/texture_pools/check.py",
        "    for folder in sorted(folders):\n",
        "    for folder in sorted(folders - folders):\n",
        ["tests/test_texture_pools.py::test_a_copy_of_a_frame_beside_a_test_trajectory_is_refused_by_its_pixels"],
    ),
    (
        "tp8",
        "report/check.py check_pools: a pool error logged, the check passes",
        "paper_repro/report/check.py",
        "    except (TexturePoolError, ConfigError) as e:\n        raise CheckFailed(str(e)) from None\n",
        "    except (TexturePoolError, ConfigError) as e:\n        _logger.warning(str(e))\n        return\n",
        [
            "tests/test_texture_pools.py::test_a_config_written_before_the_pools_loads_and_check_refuses_it",
            "tests/test_texture_pools.py::test_two_pools_holding_the_same_pixels_are_refused",
        ],
    ),
    (
        "tp9",
        "report/check.py check_splits: the pools checked only for TUM data",
        "paper_repro/report/check.py",
        '    if cfg.data.source == "synthetic":\n        check_pools(cfg, lookup)\n',
        '    if cfg.data.source == "tum":\n        check_pools(cfg, lookup)\n',
        ["tests/test_texture_pools.py::test_the_split_check_checks_the_pools_of_synthetic_data"],
    ),
    (
        "pt1",
        "pretrain/run.py training_sequence_names: sequences held out elsewhere kept",
        "paper_repro/pretrain/run.py",
        "    names = dict.fromkeys(n for s in cfg.splits.values() for n in s.train if n not in held_out)\n",
        "    names = dict.fromkeys(n for s in cfg.splits.values() for n in s.train)\n",
        [
            "tests/test_pretrain.py::test_pretraining_sequences_are_those_no_split_holds_out",
            "tests/test_pretrain.py::test_pretrain_builds_its_training_pairs_and_rgb_mean_from_training_sequences_only",
        ],
    ),
    (
        "pt2",
        "pretrain/run.py training_sequence_names: only validation sequences held out",
        "paper_repro/pretrain/run.py",
        "    held_out = {n for s in cfg.splits.values() for n in (*s.validation, *s.test)}\n",
        "    held_out = {n for s in cfg.splits.values() for n in s.validation}\n",
        [
            "tests/test_pretrain.py::test_pretraining_sequences_are_those_no_split_holds_out",
            "tests/test_pretrain.py::test_pretrain_builds_its_training_pairs_and_rgb_mean_from_training_sequences_only",
        ],
    ),
    (
        "pt3",
        "pretrain/run.py: training pairs from the training and validation sequences",
        "paper_repro/pretrain/run.py",
        "            load_flow_pairs(cfg, train_names, both_ways=p.both_ways, strides=fine_to_coarse),\n",
        "            load_flow_pairs(cfg, train_names + val_names, both_ways=p.both_ways, strides=fine_to_coarse),\n",
        ["tests/test_pretrain.py::test_pretrain_builds_its_training_pairs_and_rgb_mean_from_training_sequences_only"],
    ),
    (
        "pt4",
        "pretrain/run.py validation_sequence_names: test sequences that validate elsewhere kept",
        "paper_repro/pretrain/run.py",
        "    return tuple(dict.fromkeys(n for s in cfg.splits.values() for n in s.validation if n not in tests))\n",
        "    return tuple(dict.fromkeys(n for s in cfg.splits.values() for n in s.validation))\n",
        [
            "tests/test_pretrain.py::test_pretraining_sequences_are_those_no_split_holds_out",
            "tests/test_pretrain.py::test_pretrain_builds_its_training_pairs_and_rgb_mean_from_training_sequences_only",
        ],
    ),
    (
        "pt5",
        "pretrain/run.py: the RGB mean of the validation pairs",
        "paper_repro/pretrain/run.py",
        "    rgb_mean = train_pairs.rgb.reshape(-1, 3).mean(axis=0)\n",
        "    rgb_mean = (val_pairs or train_pairs).rgb.reshape(-1, 3).mean(axis=0)\n",
        ["tests/test_pretrain.py::test_pretrain_builds_its_training_pairs_and_rgb_mean_from_training_sequences_only"],
    ),
    (
        "pt6",
        "pretrain/pairs.py build_flow_pairs: frame indices not offset per sequence (pairs across sequences)",
        "paper_repro/pretrain/pairs.py",
        "        offset += len(rgb)\n",
        "        offset += 0\n",
        ["tests/test_pretrain.py::test_build_flow_pairs_offsets_sequences_and_scores_zero_flow"],
    ),
    (
        "pt7",
        "pretrain/pairs.py sequence_pairs: pairs across segment breaks",
        "paper_repro/pretrain/pairs.py",
        "        ok = (segment[a] == segment[a + k]) & has_gt[a] & has_gt[a + k]\n",
        "        ok = has_gt[a] & has_gt[a + k]\n",
        ["tests/test_pretrain.py::test_sequence_pairs_stay_in_segments_and_reverse"],
    ),
    (
        "hc1",
        "report/check.py check_network_columns: identical trajectories not checked",
        "paper_repro/report/check.py",
        "    problems = network_purity_problems(record, configs) + identical_learned_trajectories(record)\n",
        "    problems = network_purity_problems(record, configs)\n",
        [
            "tests/test_honest_columns.py::test_check_network_columns_reads_each_networks_own_config_and_its_trajectories"
        ],
    ),
    (
        "hc2",
        "report/check.py check_network_columns: purity not checked",
        "paper_repro/report/check.py",
        "    problems = network_purity_problems(record, configs) + identical_learned_trajectories(record)\n",
        "    problems = identical_learned_trajectories(record)\n",
        [
            "tests/test_honest_columns.py::test_check_network_columns_reads_each_networks_own_config_and_its_trajectories"
        ],
    ),
    (
        "hc3",
        "report/check.py identical_learned_trajectories: fused compared with the RGB-D network of the next seed",
        "paper_repro/report/check.py",
        '        rgbd = by_seed.get((split, sequence, "rgbd", seed))\n',
        '        rgbd = by_seed.get((split, sequence, "rgbd", seed + 1))\n',
        ["tests/test_honest_columns.py::test_identical_seed_or_fused_and_rgbd_trajectories_fail_the_check"],
    ),
    (
        "hc4",
        "report/check.py network_config_path: the experiment's config, not the network's",
        "paper_repro/report/check.py",
        "    for folder in (shipped_run_dir(cfg, split, modality, seed), run_dir(cfg, split, modality, seed)):\n",
        "    for folder in ():\n",
        [
            "tests/test_honest_columns.py::test_check_network_columns_reads_each_networks_own_config_and_its_trajectories"
        ],
    ),
    (
        "hc5",
        "report/check.py same_trajectory: stamps compared, poses not",
        "paper_repro/report/check.py",
        "        np.abs(a.positions_xyz_m - b.positions_xyz_m).max(initial=0.0) <= tol\n",
        "        np.abs(a.positions_xyz_m - b.positions_xyz_m).max(initial=0.0) <= tol * 1e9\n",
        ["tests/test_honest_columns.py::test_identical_seed_or_fused_and_rgbd_trajectories_fail_the_check"],
    ),
    (
        "hc6",
        "config/removed.py classical_parts: a variant named for the networks it does not reach",
        "paper_repro/config/removed.py",
        "        if inputs is None or variant.acts_on <= inputs:\n",
        "        if inputs is None or variant.acts_on >= inputs:\n",
        ["tests/test_honest_columns.py::test_classical_inputs_name_each_part_for_the_networks_it_reaches"],
    ),
    (
        "hc7",
        "report/check.py check_network_columns: learned seeds skipped unless seed 0",
        "paper_repro/report/check.py",
        '        if e["seed"] is not None and e["method"] in LEARNED_TITLES:\n            key =',
        '        if e["seed"] == 0 and e["method"] in LEARNED_TITLES:\n            key =',
        [
            "tests/test_honest_columns.py::test_check_network_columns_reads_each_networks_own_config_and_its_trajectories"
        ],
    ),
    (
        "uf1",
        "user_files.py _inside: names compared without resolving links",
        "paper_repro/user_files.py",
        "    real, root = os.path.realpath(path), os.path.realpath(folder)\n",
        "    real, root = os.path.abspath(path), os.path.abspath(folder)\n",
        ["tests/test_user_files.py::test_links_are_resolved_for_outputs_inside_input_folders_and_for_missing_files"],
    ),
    (
        "uf2",
        "user_files.py refuse_overwriting_inputs: an output inside an input folder allowed",
        "paper_repro/user_files.py",
        "            if _same_file(out, inp) or _inside(out, inp):\n",
        "            if _same_file(out, inp):\n",
        [
            "tests/test_user_files.py::test_refuse_overwriting_inputs_refuses_only_inputs_and_what_is_inside_input_folders",
            "tests/test_user_files.py::test_links_are_resolved_for_outputs_inside_input_folders_and_for_missing_files",
        ],
    ),
    (
        "uf3",
        "user_files.py _same_file: a missing output compared by name, links not resolved",
        "paper_repro/user_files.py",
        "        return os.path.realpath(a) == os.path.realpath(b)\n",
        "        return os.path.abspath(a) == os.path.abspath(b)\n",
        ["tests/test_user_files.py::test_links_are_resolved_for_outputs_inside_input_folders_and_for_missing_files"],
    ),
    (
        "uf4",
        "user_files.py refuse_foreign_file: a dangling link replaced",
        "paper_repro/user_files.py",
        "    if force or not (path.exists() or path.is_symlink()):\n",
        "    if force or not path.exists():\n",
        ["tests/test_user_files.py::test_a_foreign_output_is_any_existing_entry_the_kit_did_not_write"],
    ),
    (
        "uf5",
        "user_files.py check_odometry_output: the calibration beside the model not an input",
        "paper_repro/user_files.py",
        "            inputs += [model, parent / MODEL_CONFIG, parent / MODEL_CALIBRATION]\n",
        "            inputs += [model, parent / MODEL_CONFIG]\n",
        ["tests/test_user_files.py::test_odometry_out_never_replaces_an_input"],
    ),
    (
        "uf6",
        "user_files.py check_odometry_output: the coverage sidecar not checked",
        "paper_repro/user_files.py",
        "    check_output(\n        coverage_path(out),\n",
        "    (lambda *a, **k: None)(\n        coverage_path(out),\n",
        ["tests/test_user_files.py::test_odometry_out_a_folder_or_its_sidecar_an_input_is_refused_up_front"],
    ),
    (
        "uf7",
        "user_files.py refuse_replacing_inputs: an input inside the output folder allowed",
        "paper_repro/user_files.py",
        "        if given is not None and (_same_file(os.fspath(given), out) or _inside(os.fspath(given), out)):\n",
        "        if given is not None and _same_file(os.fspath(given), out):\n",
        ["tests/test_user_files.py::test_synth_out_holding_its_own_trajectory_is_refused"],
    ),
    (
        "uf8",
        "user_files.py has_header_line: a mark anywhere in the file's first lines, not in a # comment",
        "paper_repro/user_files.py",
        '                    if line.startswith("#") and any(m in line for m in marks):\n',
        "                    if any(m in line for m in marks):\n",
        ["tests/test_user_files.py::test_a_foreign_output_is_any_existing_entry_the_kit_did_not_write"],
    ),
    (
        "uf9",
        "user_files.py refuse_foreign_file: any existing file replaced when it is not a regular file",
        "paper_repro/user_files.py",
        "    if path.is_file() and written_by_kit(path):\n        return\n",
        "    if not path.is_file() or written_by_kit(path):\n        return\n",
        ["tests/test_user_files.py::test_a_foreign_output_is_any_existing_entry_the_kit_did_not_write"],
    ),
]


def copy_of_the_working_tree(repo: Path = REPO) -> Path:
    """Tracked and untracked, not ignored, files of ``repo`` copied into ``<temporary folder>/<repo name>``, with a
    link ``<temporary folder>/shared`` to the checkout's ``../shared`` (the profiles and tests read it)."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=repo,
        capture_output=True,
        check=True,
    ).stdout.decode()
    root = Path(tempfile.mkdtemp(prefix="plant-bugs-"))
    copy = root / repo.name
    for rel in filter(None, listed.split("\0")):
        src = repo / rel
        if src.is_file():  # a file deleted but not yet committed is listed and absent
            (copy / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, copy / rel)
    shared = repo.parent / "shared"
    if shared.exists():
        (root / "shared").symlink_to(shared.resolve())
    return copy


def run_tests(copy: Path, tests: list[str], *, stop_at_first: bool) -> tuple[int, list[str], str]:
    """(pytest's exit status, the red test ids, the output's last lines) of ``tests`` in ``copy``, fast tier only."""
    env = {**os.environ, "PYTHONPATH": str(copy), "COLUMNS": "300"}  # wide: pytest cuts reasons to the width
    args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow", "-rfE"]
    proc = subprocess.run(
        [*args, *(["-x"] if stop_at_first else []), *tests],
        cwd=copy,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    # -rfE: one "FAILED <id> - <reason>" line per red test; the reason is kept short, to show why it is red
    red = [
        f"{m.group(1)} ({m.group(2)[:100]})" if m.group(2) else m.group(1)
        for m in re.finditer(r"^(?:FAILED|ERROR) (.+?)(?: - (.*))?$", proc.stdout, re.M)
    ]
    return proc.returncode, list(dict.fromkeys(red)), "\n".join(proc.stdout.splitlines()[-5:])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ids", nargs="*", help="plants to run (default: all)")
    parser.add_argument("--json", type=Path, help="also write the table as JSON")
    args = parser.parse_args(argv)
    known = [b[0] for b in BUGS]
    unknown = sorted(set(args.ids) - set(known))
    if unknown:
        parser.error(f"unknown plant(s) {', '.join(unknown)}; known: {', '.join(known)}")
    chosen = [b for b in BUGS if not args.ids or b[0] in args.ids]
    begun = time.monotonic()
    copy = copy_of_the_working_tree()
    rows: list[dict] = []
    try:
        every_test = list(dict.fromkeys(t for b in chosen for t in b[5]))
        code, red, tail = run_tests(copy, every_test, stop_at_first=False)
        if code != 0:  # 5: no test collected (all slow, or none found)
            print(
                f"plant_bugs: the named tests are not green on the unplanted kit (pytest exit {code}):", file=sys.stderr
            )
            print("\n".join(red) or tail, file=sys.stderr)
            return 2
        print(f"unplanted: {len(every_test)} test paths green", flush=True)
        for bid, what, rel, old, new, tests in chosen:
            path = copy / rel
            text = path.read_text()
            row = {"id": bid, "file": rel, "what": what, "tests": list(tests)}
            if text.count(old) != 1:
                row.update(result="stale", detail=f"its text occurs {text.count(old)} times in {rel}")
            else:
                path.write_text(text.replace(old, new))
                start = time.monotonic()
                try:
                    code, red, tail = run_tests(copy, list(tests), stop_at_first=True)
                finally:
                    path.write_text(text)
                caught = code in (1, 2) and bool(red)  # 2: red at collection (a plant that breaks an import)
                row.update(
                    result="caught" if caught else "MISSED",
                    detail=red[0] if caught else f"pytest exit {code}: {tail.splitlines()[-1] if tail else ''}",
                    seconds=round(time.monotonic() - start, 1),
                )
            rows.append(row)
            print(f"{bid}: {row['result']} ({row['detail']})", flush=True)
    finally:
        shutil.rmtree(copy.parent, ignore_errors=True)
    print()
    print("| plant | file | bug | result | s | first red test (why) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['id']} | {r['file']} | {r['what']} | {r['result']} | {r.get('seconds', '')} | {r['detail']} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    bad = [r["id"] for r in rows if r["result"] != "caught"]
    caught = len(rows) - len(bad)
    minutes = (time.monotonic() - begun) / 60
    print(
        f"\n{caught} of {len(rows)} plants caught in {minutes:.1f} min"
        + (f"; not caught or stale: {', '.join(bad)}" if bad else "")
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
