"""Would gains fitted on validation (paper_repro.scoring.gains) lower the ATE? Validation sequences only.

    python tools/calibration_probe.py --experiment experiments/study.toml --out results/study/selection/calibration

Each shipped network of the study (``results/study/weights``) runs over its split's validation sequences through
``paper-repro odometry``, uncalibrated (trajectories kept in ``--est-dir`` and reused). Two checks, for each
``--min-gains`` value (a component fitted below it keeps a divisor of 1):

- *held out within a sequence*: the gains fitted on one half of a validation sequence's pairs, scored on the other
  half (its own rigid alignment), and the other way round; the mean of the two ATEs against the raw estimate's;
- *across sequences* (splits with two validation sequences): the gains fitted on all of one, scored on the other.

Writes ``heldout.json``, ``cross_sequence.json`` and ``README.md`` (medians) under ``--out``. Never pointed at a
test sequence: the sequences are the splits' validation lists.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from paper_repro.atomic import atomic_write_text
from paper_repro.config import load_experiment
from paper_repro.geometry import integrate_relative, pose_to_vector, vector_to_pose
from paper_repro.modalities import MODALITIES
from paper_repro.paths import shipped_run_dir
from paper_repro.scoring.gains import calibrated_trajectory, fit_gains
from paper_repro.scoring.motion_scores import paired_motions
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.tum.files import Trajectory, read_groundtruth, read_trajectory
from paper_repro.tum.layout import sequence_dir


def _ate_of_rows(gt: Trajectory, ref: Trajectory, vectors: np.ndarray, rows: np.ndarray) -> float:
    """ATE of the pairs ``rows`` (consecutive) of ``vectors`` chained from the true pose at their first frame."""
    poses = integrate_relative(vector_to_pose(vectors[rows]), ref.poses[rows[0]])
    stamps = ref.timestamps_s[rows[0] : rows[-1] + 2]
    return absolute_trajectory_error(gt, Trajectory.from_poses(stamps, poses)).ate_rmse_m


def _estimate(model: Path, folder: Path, out: Path) -> Trajectory:
    if not out.is_file():
        cli = [sys.executable, "-m", "paper_repro", "--quiet", "odometry", "--model", str(model)]
        subprocess.run([*cli, "--sequence", str(folder), "--out", str(out)], check=True)
    return read_trajectory(out)


def _median_table(records: list[dict], key_raw: str, key_cal: str, min_gains: list[float]) -> list[str]:
    lines = ["| network | n | raw | " + " | ".join(f"min_gain {g:g}" for g in min_gains) + " |"]
    lines.append("|---|---:|---:|" + "---:|" * len(min_gains))
    for modality in MODALITIES:
        rs = [r for r in records if r["modality"] == modality]
        if not rs:
            continue
        raw = np.median([r[key_raw] for r in rs])
        cells = []
        for g in min_gains:
            cal = [r[key_cal][f"{g:g}"] for r in rs]
            better = sum(c < r[key_raw] for c, r in zip(cal, rs, strict=True))
            cells.append(f"{np.median(cal):.3f} ({better} lower)")
        lines.append(f"| {modality} | {len(rs)} | {raw:.3f} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--est-dir",
        type=Path,
        help="where the raw validation trajectories are kept (default: runs/<experiment>/calibration_probe)",
    )
    parser.add_argument(
        "--min-gains", default="0,0.05,0.1,0.15,0.2,0.3", type=lambda s: [float(x) for x in s.split(",")]
    )
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    est_dir = args.est_dir or Path(cfg.train.runs_root) / cfg.name / "calibration_probe"
    est_dir.mkdir(parents=True, exist_ok=True)
    heldout, cross = [], []
    for split, split_cfg in cfg.splits.items():
        gts = {s: read_groundtruth(sequence_dir(cfg.data.root, s) / "groundtruth.txt") for s in split_cfg.validation}
        for modality in MODALITIES:
            for seed in cfg.train.seeds:
                model = shipped_run_dir(cfg, split, modality, seed) / "model.keras"
                vectors = {}
                for seq, gt in gts.items():
                    est = _estimate(
                        model, sequence_dir(cfg.data.root, seq), est_dir / f"{split}_{modality}_seed{seed}_{seq}.txt"
                    )
                    _, ref, est_rel, true_rel = paired_motions(gt, est)
                    ev, tv = pose_to_vector(est_rel), pose_to_vector(true_rel)
                    vectors[seq] = (est, ev, tv)
                    halves = [np.arange(0, len(ev) // 2), np.arange(len(ev) // 2, len(ev))]
                    raw = float(np.mean([_ate_of_rows(gt, ref, ev, h) for h in halves]))
                    cal = {}
                    for g in args.min_gains:
                        ates = []
                        for fit, score in ((0, 1), (1, 0)):
                            gains, _ = fit_gains(ev[halves[fit]], tv[halves[fit]], g)
                            ates.append(_ate_of_rows(gt, ref, ev / gains, halves[score]))
                        cal[f"{g:g}"] = float(np.mean(ates))
                    zero = float(np.mean([_ate_of_rows(gt, ref, np.zeros_like(ev), h) for h in halves]))
                    heldout.append(
                        {
                            "split": split,
                            "sequence": seq,
                            "modality": modality,
                            "seed": seed,
                            "pairs": len(ev),
                            "ate_raw_m": raw,
                            "ate_calibrated_m": cal,
                            "ate_zero_m": zero,
                        }
                    )
                    print(
                        f"{split} {seq} {modality} seed {seed}: held out raw {raw:.3f}, calibrated "
                        + ", ".join(f"{k}: {v:.3f}" for k, v in cal.items()),
                        flush=True,
                    )
                for fit_seq in vectors:
                    for score_seq in vectors:
                        if fit_seq == score_seq:
                            continue
                        est = vectors[score_seq][0]
                        raw = absolute_trajectory_error(gts[score_seq], est).ate_rmse_m
                        cal = {}
                        for g in args.min_gains:
                            gains, _ = fit_gains(vectors[fit_seq][1], vectors[fit_seq][2], g)
                            cal[f"{g:g}"] = absolute_trajectory_error(
                                gts[score_seq], calibrated_trajectory(est, gains)
                            ).ate_rmse_m
                        cross.append(
                            {
                                "split": split,
                                "fitted_on": fit_seq,
                                "scored_on": score_seq,
                                "modality": modality,
                                "seed": seed,
                                "ate_raw_m": raw,
                                "ate_calibrated_m": cal,
                            }
                        )
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "heldout.json", json.dumps(heldout, indent=1) + "\n")
    atomic_write_text(args.out / "cross_sequence.json", json.dumps(cross, indent=1) + "\n")
    lines = [
        f"# Gains fitted on validation: the probe (`tools/calibration_probe.py`, experiment `{cfg.name}`)",
        "",
        "Synthetic validation sequences only. Median ATE (m) over the splits' validation sequences and seeds; in "
        "brackets, how many calibrated estimates have a lower ATE than the raw one.",
        "",
        "## Held out within each sequence (fit on one half of its pairs, score the other; mean of both ways)",
        "",
        *_median_table(heldout, "ate_raw_m", "ate_calibrated_m", args.min_gains),
        "",
        "## Across sequences (fit on one validation sequence, score the other)",
        "",
        *_median_table(cross, "ate_raw_m", "ate_calibrated_m", args.min_gains),
        "",
    ]
    atomic_write_text(args.out / "README.md", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
