"""Would the gyro's rotations help the fused networks? A diagnostic on the validation sequences.

    python tools/gyro_rotation_probe.py --weights results/study/weights \\
        --out results/study/selection/gyro_rotation [--gyro-weights 0 0.5 1]

Each split's fused networks (every seed under ``--weights``) run through ``paper-repro odometry`` on that split's
validation sequences (``splits.<name>.validation`` of the experiment saved beside the model). Each trajectory's
per-pair rotations are then moved toward the rotation the gyro alone gives for that pair
(:func:`paper_repro.report.budget.gyro_relative_rotations`, the samples the networks get), by each weight of
``--gyro-weights`` (0: the network's own, 1: the gyro's), the translations kept, and the result scored (ATE).
Beside it, the ATE of the true motion with only the network's rotations or only its translations
(:func:`paper_repro.scoring.motion_scores.decompose`) says which of the two limits it. Writes ``gyro_rotation.json``.
The sequences come from the validation lists only, never a test sequence.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.atomic import atomic_write_text
from paper_repro.config import ExperimentConfig, load_experiment
from paper_repro.geometry import integrate_relative
from paper_repro.imu import imu_samples_per_step
from paper_repro.predict.run import run_odometry
from paper_repro.report.budget import gyro_relative_rotations
from paper_repro.scoring.motion_scores import decompose, paired_motions
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.tum.files import Trajectory, read_groundtruth, read_imu, read_trajectory


def toward_gyro(relative: np.ndarray, gyro: Rotation, pairs: np.ndarray, weight: float) -> np.ndarray:
    """(N, 4, 4) relative poses with the rotation of each pair ``pairs[k]`` moved toward ``gyro[k]`` by
    ``weight`` along the geodesic (0: unchanged, 1: the gyro's); translations and other pairs unchanged."""
    out = np.array(relative, dtype=np.float64, copy=True)
    own = Rotation.from_matrix(out[pairs, :3, :3])
    out[pairs, :3, :3] = (own * Rotation.from_rotvec(weight * (own.inv() * gyro).as_rotvec())).as_matrix()
    return out


def score_sequence(cfg: ExperimentConfig, model: Path, folder: Path, weights: list[float], work: Path) -> dict:
    """The scores of one network (trained with ``cfg``) on one sequence folder (see the module doc)."""
    est_path = work / f"{model.parent.parent.parent.name}-{model.parent.name}-{folder.name}.txt"
    run_odometry(model, folder, est_path)
    gt = read_groundtruth(folder / "groundtruth.txt")
    est, reference, est_rel, _ = paired_motions(gt, read_trajectory(est_path))
    samples = imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz)
    gyro, pairs = gyro_relative_rotations(read_imu(folder / "imu.txt"), reference.timestamps_s, samples)
    parts = decompose(gt, est)
    record = {
        "ate_m": parts.ate_rmse_m,
        "ate_rotation_only_m": parts.ate_rotation_only_m,
        "ate_translation_only_m": parts.ate_translation_only_m,
        "ate_toward_gyro_m": {},
    }
    for w in weights:
        poses = integrate_relative(toward_gyro(est_rel, gyro, pairs, w), est.poses[0])
        traj = Trajectory.from_poses(reference.timestamps_s, poses)
        record["ate_toward_gyro_m"][f"{w:g}"] = absolute_trajectory_error(gt, traj).ate_rmse_m
    return record


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", type=Path, required=True, help="<split>/fused/seed<k>/model.keras under it")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--gyro-weights", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for model in sorted(args.weights.glob("*/fused/seed*/model.keras")):
            split = model.parent.parent.parent.name
            cfg = load_experiment(model.parent / "config.toml")
            for sequence in cfg.split(split).validation:
                record = score_sequence(cfg, model, Path(cfg.data.root) / sequence, args.gyro_weights, Path(tmp))
                rows.append({"split": split, "seed": model.parent.name, "sequence": sequence, **record})
                print(json.dumps(rows[-1]), file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "gyro_rotation.json", json.dumps(rows, indent=2) + "\n")
    print(f"wrote {args.out / 'gyro_rotation.json'} ({len(rows)} records)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
