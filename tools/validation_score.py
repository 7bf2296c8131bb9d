"""Score trained runs on their split's VALIDATION sequences only (never the test ones): ATE, per-frame RPE, and
the same for zero motion, as a JSON line per run. For choosing settings on validation (issue 38).

    python tools/validation_score.py --experiment experiments/study.toml [--set k=v ...] --split fr2 \
        --modality rgb --seed 0 [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", required=True)
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--split", action="append", required=True)
    parser.add_argument("--modality", action="append", required=True)
    parser.add_argument("--seed", type=int, action="append")
    parser.add_argument("--out")
    args = parser.parse_args(argv)

    from paper_repro.config import load_experiment
    from paper_repro.scoring.sequence_estimate import predict_sequence, prediction_source
    from paper_repro.scoring.trained_network import load_trained
    from paper_repro.scoring.trajectory_errors import evaluate_trajectory
    from paper_repro.tum.files import Trajectory, read_groundtruth
    from paper_repro.tum.layout import sequence_dir

    cfg = load_experiment(args.experiment, args.set)
    rows = []
    for split in args.split:
        for modality in args.modality:
            for seed in args.seed or cfg.train.seeds:
                model = load_trained(cfg, split, modality, seed)
                for sequence in cfg.split(split).validation:
                    folder = sequence_dir(cfg.data.root, sequence)
                    source = prediction_source(cfg, folder, tuple(model.input_names), sequence)
                    est = predict_sequence(cfg, model, source, None, "").trajectory
                    gt = read_groundtruth(folder / "groundtruth.txt")
                    zero = Trajectory.from_poses(est.timestamps_s, np.tile(np.eye(4), (len(est), 1, 1)))
                    m, z = evaluate_trajectory(gt, est), evaluate_trajectory(gt, zero)
                    row = {
                        "split": split,
                        "modality": modality,
                        "seed": seed,
                        "sequence": sequence,
                        "ate_m": round(m["ate_rmse_m"], 4),
                        "zero_ate_m": round(z["ate_rmse_m"], 4),
                        "rpe_trans_ratio": round(m["rpe_trans_m"] / z["rpe_trans_m"], 3),
                        "rpe_rot_ratio": round(m["rpe_rot_deg"] / z["rpe_rot_deg"], 3),
                        "rpe_trans_mm": round(1000 * m["rpe_trans_m"], 2),
                        "rpe_rot_deg": round(m["rpe_rot_deg"], 3),
                    }
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
