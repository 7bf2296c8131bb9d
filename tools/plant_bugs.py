"""Plant plausible data-path bugs one at a time and check that the fast tests catch each (issue 18).

Each bug is an exact one-line (or few-line) replacement in a library file, asserted to match once. It is planted
in a temporary copy of the repository's committed files (a sibling folder, so ``../shared`` resolves as for the
checkout; the working tree is never touched), the listed fast test files are run, and the copy is restored.
A bug that no test catches is a failure of this script (exit status 1).

    python tools/plant_bugs.py            # every bug; writes results/planted_bugs.json
    python tools/plant_bugs.py 2 5 x9     # some of them

About 10-20 minutes for all of them on a 2-core CPU.
"""

# ruff: noqa: E501  (the planted lines are quoted whole)
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# (id, what, file, old text, planted text, test files that must turn red)
BUGS = [
    (
        "1a",
        "train/loop.py: RGB mean from the test split's caches",
        "paper_repro/train/loop.py",
        "    stats = data.input_statistics(samples, image_caches)\n",
        "    _test = data.load_split_samples(cfg, split_cfg.test)\n"
        "    _test_caches = [data.build_frame_cache(s, pre, cfg.data.cache_dir) for s in _test] if needs_images else []\n"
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
        "    _test_caches = [data.build_frame_cache(s, pre, cfg.data.cache_dir) for s in _test] if needs_images else []\n"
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
        "evaluate.py: association window 10x --max-diff",
        "paper_repro/evaluate.py",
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
        "evaluate.py: rpe_trans_m_per_s = the rotation figure",
        "paper_repro/evaluate.py",
        'metrics["rpe_trans_m_per_s"] = per_second.trans_rmse_m',
        'metrics["rpe_trans_m_per_s"] = per_second.rot_rmse_deg',
        ["tests/test_evaluate.py"],
    ),
    (
        "7b",
        "evaluate.py: ate_mean_m = the median",
        "paper_repro/evaluate.py",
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
        "predict/relative.py: relative motions chained the wrong way round",
        "paper_repro/predict/relative.py",
        "rel[pair_first] = geometry.vector_to_pose(rel_vectors, rotation)",
        "rel[pair_first] = geometry.invert(geometry.vector_to_pose(rel_vectors, rotation))",
        ["tests/test_odometry.py"],
    ),
    (
        "x6",
        "predict/sequence.py: fallback ignored for pairs without IMU",
        "paper_repro/predict/sequence.py",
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
        "rgbd_odometry.py: OpenCV's Rt returned as is",
        "paper_repro/rgbd_odometry.py",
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
        "evaluate.py: per-second RPE over 2 s",
        "paper_repro/evaluate.py",
        "per_second = relative_pose_error(gt, est, delta_s=1.0, max_diff_s=max_diff_s)",
        "per_second = relative_pose_error(gt, est, delta_s=2.0, max_diff_s=max_diff_s)",
        ["tests/test_evaluate.py"],
    ),
]


def _copy_of_the_repository() -> Path:
    copy = REPO.parent / f".plant-{REPO.name}"
    if copy.exists():
        shutil.rmtree(copy)
    copy.mkdir()
    archive = subprocess.run(["git", "archive", "HEAD"], cwd=REPO, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(copy)], input=archive, check=True)
    return copy


def main(only: list[str]) -> int:
    copy = _copy_of_the_repository()
    results, missed = [], []
    try:
        for bid, what, rel, old, new, tests in BUGS:
            if only and bid not in only:
                continue
            path = copy / rel
            text = path.read_text()
            if text.count(old) != 1:
                raise SystemExit(f"plant_bugs: {bid}: the text to replace occurs {text.count(old)} times in {rel}")
            path.write_text(text.replace(old, new))
            try:
                proc = subprocess.run(
                    [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests],
                    cwd=copy,
                    env={"PYTHONPATH": str(copy), "PATH": "/usr/bin:/bin"},
                    capture_output=True,
                    text=True,
                    timeout=1800,
                )
            finally:
                path.write_text(text)
            failed = sorted(set(re.findall(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, re.M)))
            results.append({"id": bid, "what": what, "file": rel, "tests": tests, "failed": failed})
            print(f"{bid}: {what}: {len(failed)} test(s) red", flush=True)
            if not failed:
                missed.append(bid)
    finally:
        shutil.rmtree(copy, ignore_errors=True)
    out = REPO / "results" / "planted_bugs.json"
    if not only:
        out.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {out}")
    if missed:
        print(f"plant_bugs: no test caught {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
