"""Which frame pairs carry a committed estimate's ATE: a diagnostic of what limits a result, never a choice.

    python tools/worst_pairs_probe.py --experiment experiments/study.toml --methods fused rgbd \\
        --counts 1 2 5 --out results/study/diagnostics

For each entry of the experiment's ``metrics.json`` with one of ``--methods`` (its trajectory and ground truth
as listed there, paths relative to the working directory), :func:`paper_repro.budget.worst_pairs` lists the
pairs with the largest translation error and the ATE with the worst ``k`` of them replaced by the true motion,
for each ``k`` of ``--counts``. Where the sequence has an ``imu.txt`` beside its ground truth, the rotation the
gyro gives for each of those pairs (:func:`paper_repro.budget.gyro_relative_rotations`, the samples a network
gets) is written beside the estimate's and the true one: whether the IMU could tell that pair failed. Writes
``worst_pairs.json``. It reads the test trajectories after the fact to say where an error comes from; nothing is
chosen on it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from paper_repro.bench.machine import machine_info
from paper_repro.budget import gyro_relative_rotations, paired_motions, worst_pairs
from paper_repro.config import load_experiment
from paper_repro.imu import IMU_FILE, imu_samples_per_step
from paper_repro.paths import results_dir
from paper_repro.report.probe import probe_report, write_report
from paper_repro.report.record import read_metrics
from paper_repro.tum.files import read_groundtruth, read_imu, read_trajectory


def gyro_angles_deg(cfg, imu_path: Path, gt, est, pairs: tuple[int, ...]) -> list[float | None]:
    """The gyro's rotation angle over each of ``pairs`` of ``est`` inside ``gt``'s span (None where the IMU does not
    cover the pair)."""
    stamps = paired_motions(gt, est)[0].timestamps_s
    samples = imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz)
    rotations, covered = gyro_relative_rotations(read_imu(imu_path), stamps, samples)
    angle = dict(zip(covered.tolist(), np.degrees(rotations.magnitude()).tolist(), strict=True))
    return [angle.get(i) for i in pairs]


def entry_record(cfg, entry: dict, counts: list[int]) -> dict:
    gt = read_groundtruth(entry["groundtruth"])
    est = read_trajectory(entry["trajectory"])
    worst = worst_pairs(gt, est, max(counts))
    columns = ("pair", "stamp_s", "trans_error_m", "rot_error_deg", "true_trans_m", "true_rot_deg", "est_rot_deg")
    rows = zip(
        worst.pairs,
        worst.stamps_s,
        worst.trans_error_m,
        worst.rot_error_deg,
        worst.true_trans_m,
        worst.true_rot_deg,
        worst.est_rot_deg,
        strict=True,
    )
    record = {
        "trajectory": entry["trajectory"],
        "ate_rmse_m": worst.ate_rmse_m,
        "ate_worst_true_m": {str(k): worst_pairs(gt, est, k).ate_worst_true_m for k in counts},
        "worst": [dict(zip(columns, row, strict=True)) for row in rows],
    }
    imu_path = Path(entry["groundtruth"]).parent / IMU_FILE
    if imu_path.is_file():
        for item, angle in zip(record["worst"], gyro_angles_deg(cfg, imu_path, gt, est, worst.pairs), strict=True):
            item["gyro_rot_deg"] = angle
    return record


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--methods", nargs="+", default=["fused", "rgbd"])
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 2, 5])
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    metrics = read_metrics(results_dir(cfg) / "metrics.json")
    report = probe_report(args.experiment, cfg, machine_info(), methods=args.methods, counts=args.counts)
    for entry in metrics["entries"]:
        if entry["method"] not in args.methods:
            continue
        name = f"{entry['sequence']} {entry['method']} seed {entry['seed']}"
        record = report["sequences"].setdefault(name, entry_record(cfg, entry, args.counts))
        fixed = ", ".join(f"{k} true {v:.3f}" for k, v in record["ate_worst_true_m"].items())
        top = record["worst"][0]
        print(
            f"{name}: ATE {record['ate_rmse_m']:.3f} m; with the worst pair(s) {fixed} m; worst pair "
            f"{top['pair']}: {1e3 * top['trans_error_m']:.0f} mm / {top['rot_error_deg']:.1f} deg off "
            f"(true {1e3 * top['true_trans_m']:.0f} mm / {top['true_rot_deg']:.1f} deg, estimate "
            f"{top['est_rot_deg']:.1f} deg, gyro {top.get('gyro_rot_deg') or float('nan'):.1f} deg)",
            flush=True,
        )
    path = write_report(args.out, "worst_pairs.json", report)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
