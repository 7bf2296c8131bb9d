"""Where the motion prior breaks down, and whether the gyro sees it: a diagnostic on training and validation sequences.

    python tools/prior_gyro_probe.py --experiment experiments/study.toml --out results/study/selection/prior_gyro \\
        gen_fr1_handheld4 gen_fr1_handheld5 gen_fr2_handheld5 val_fr1_desk2

For each sequence its frame cache is built (or read) as training builds it and its priors solved as the networks
get them (:func:`paper_repro.report.probe.probe_priors`). Each pair's prior is compared with the true motion (its
error; pairs across a gap between segments are left out) and with the rotation the gyro samples a network gets
give for that pair (:func:`paper_repro.budget.gyro_relative_rotations`): the angle between the prior's rotation and
the gyro's. A pair whose prior is more than ``--failed-mm`` off counts as failed. Writes ``prior_gyro.json`` with
every failed pair and the spread of the gyro disagreement on the others: whether a gate on that disagreement could
tell a failed pair from a good one. Never point it at a test sequence.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.bench.machine import machine_info
from paper_repro.budget import gyro_relative_rotations
from paper_repro.config import load_experiment
from paper_repro.data.gyro_gate import gyro_disagreement_deg
from paper_repro.imu import IMU_FILE, imu_samples_per_step
from paper_repro.report.probe import probe_priors, probe_report, write_report
from paper_repro.tum.files import read_imu
from paper_repro.tum.layout import sequence_dir


def run_sequence(cfg, name: str, failed_mm: float) -> dict:
    probed = probe_priors(cfg, name)
    frames = probed.frames
    prior = geometry.vector_to_pose(probed.motion.astype(np.float64), "rotvec")
    true = geometry.relative_poses(frames.frame_poses)
    error = geometry.invert(true) @ prior
    error_mm = 1e3 * np.linalg.norm(error[:, :3, 3], axis=1)
    error_deg = np.degrees(geometry.rotation_angle_rad(error))
    true_deg = np.degrees(geometry.rotation_angle_rad(true))
    samples_per_step = imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz)
    gyro, covered = gyro_relative_rotations(
        read_imu(sequence_dir(cfg.data.root, name) / IMU_FILE), np.asarray(frames.frame_stamps_s), samples_per_step
    )
    disagreement = np.full(len(prior), np.nan)
    disagreement[covered] = gyro_disagreement_deg(probed.motion[covered], gyro.as_rotvec())
    failed = (error_mm > failed_mm) & probed.same_segment  # a pair across a gap is no motion, not a failure
    good = ~failed & probed.same_segment & np.isfinite(disagreement)
    return {
        "pairs": int(np.sum(probed.same_segment)),
        "failed": [
            {
                "pair": int(i),
                "error_mm": float(error_mm[i]),
                "error_deg": float(error_deg[i]),
                "true_deg": float(true_deg[i]),
                "gyro_vs_prior_deg": float(disagreement[i]),
            }
            for i in np.flatnonzero(failed)
        ],
        "good_gyro_vs_prior_deg": {
            "median": float(np.median(disagreement[good])),
            "p99": float(np.percentile(disagreement[good], 99)),
            "max": float(np.max(disagreement[good])),
        },
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--failed-mm", type=float, default=50.0, help="a prior this far off counts as failed")
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    report = probe_report(args.experiment, cfg, machine_info(), failed_mm=args.failed_mm)
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(cfg, name, args.failed_mm)
        good = r["good_gyro_vs_prior_deg"]
        failed = ", ".join(
            f"{f['pair']}: {f['error_mm']:.0f} mm / {f['error_deg']:.1f} deg off, gyro {f['gyro_vs_prior_deg']:.1f}"
            for f in r["failed"]
        )
        print(
            f"{name}: {r['pairs']} pairs, {len(r['failed'])} failed ({failed or 'none'}); the others' gyro "
            f"disagreement median {good['median']:.2f}, p99 {good['p99']:.2f}, max {good['max']:.2f} deg",
            flush=True,
        )
    print(f"wrote {write_report(args.out, 'prior_gyro.json', report)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
