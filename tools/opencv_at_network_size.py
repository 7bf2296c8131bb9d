"""Does a frame pair at the networks' input size hold the motion? OpenCV's odometry on the networks' own frames.

    python tools/opencv_at_network_size.py --experiment experiments/study.toml \\
        --out results/study/selection/opencv_64x96 val_fr2_coke val_fr1_desk2

Each sequence's 10 Hz frames are resized exactly as the networks get them (``data.preprocess_rgb`` /
``data.preprocess_depth_units``, ``data.image_height`` x ``data.image_width``), the camera is scaled to that
size (``Camera.resized``), and the kit's ``RGBDOdometry`` registers each consecutive pair (RGB_DEPTH: photometric +
ICP, the baseline's; DEPTH: ICP alone; RGB: photometric alone, with the first frame's depth). The chained
trajectory is scored like a network's (:func:`paper_repro.scoring.trajectory_errors.evaluate_trajectory`,
:func:`paper_repro.scoring.motion_scores.decompose`), with zero motion beside it. ``--size HxW`` runs another size.
Writes ``opencv.json``. A diagnostic for choices made on validation sequences (issue 13); never point it at a test
sequence.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from paper_repro import data, geometry
from paper_repro.baselines.opencv_rgbd import ODOMETRY_TYPES, OdometryError, RGBDOdometry
from paper_repro.bench.machine import machine_info
from paper_repro.config import load_experiment
from paper_repro.data.frame_cache import DEPTH_UNITS_PER_M
from paper_repro.report.probe import probe_report, write_report
from paper_repro.scoring.motion_scores import score_line, trajectory_scores, zero_motion_scores
from paper_repro.tum.files import Trajectory, read_groundtruth
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera, sequence_dir


def run_sequence(cfg, name: str, height: int, width: int) -> dict:
    folder = sequence_dir(cfg.data.root, name)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name)
    pre = data.Preprocessing(height, width, cfg.data.depth_clip_m)
    images = []
    for rgb_file, depth_file in zip(frames.rgb_files, frames.depth_files, strict=True):
        rgb = data.preprocess_rgb(load_rgb(folder / rgb_file), pre)
        depth_m = (
            data.preprocess_depth_units(load_depth(folder / depth_file), pre).astype(np.float32) / DEPTH_UNITS_PER_M
        )
        images.append((rgb, depth_m))
    gt = read_groundtruth(folder / "groundtruth.txt")
    stamps = frames.frame_stamps_s
    out: dict = {"frames": len(stamps), "size": [height, width]}
    camera = sequence_camera(folder, name).resized(height, width)
    for mode in ODOMETRY_TYPES:
        odometry = RGBDOdometry(camera, mode)
        prepared = [odometry.prepare(rgb, depth_m) for rgb, depth_m in images]
        relative = np.tile(np.eye(4), (len(stamps) - 1, 1, 1))
        failed = 0
        for k in range(1, len(stamps)):
            if frames.frame_segment[k] != frames.frame_segment[k - 1]:
                continue
            try:
                relative[k - 1] = odometry.relative_pose(prepared[k - 1], prepared[k])
            except OdometryError:
                failed += 1
        est = Trajectory.from_poses(stamps, geometry.integrate_relative(relative))
        out[mode] = {**trajectory_scores(gt, est), "failed_pairs": failed}
    out["zero motion"] = zero_motion_scores(gt, stamps)
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--size", default=None, help="HxW (default: the experiment's data.image_height x image_width)")
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    height, width = (cfg.data.image_height, cfg.data.image_width)
    if args.size:
        height, width = (int(v) for v in args.size.lower().split("x"))
    report = probe_report(args.experiment, cfg, machine_info())
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(cfg, name, height, width)
        zero = r["zero motion"]
        for mode in (*ODOMETRY_TYPES, "zero motion"):
            m = r[mode]
            print(
                f"{name} {height}x{width} {mode:11s}: {score_line(m)} (zero motion {zero['rpe_trans_m'] * 1e3:.1f} mm)"
            )
    write_report(args.out, "opencv.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
