"""Score trained networks on one validation sequence: ATE, per-frame RPE and the error-budget decomposition.

    python tools/validation_probe.py --sequence data/study/val_fr1_desk2 --out runs/probes/composed \\
        NAME=MODEL.keras [NAME=MODEL.keras ...]

Each model runs through ``paper-repro odometry`` (its own saved config), and its trajectory is scored against the
sequence's ground truth with :func:`paper_repro.scoring.trajectory_errors.evaluate_trajectory` and
:func:`paper_repro.scoring.motion_scores.decompose`; zero motion is scored on the same frames. Each record also holds
the least-squares scale of the estimate's translations on this sequence
(:func:`paper_repro.scoring.motion_scores.fitted_translation_scale`) and the ATE with the translations so scaled (fitted
and scored on the same sequence: an optimistic figure), and with ``--translation-scales`` the ATE at each scale given
(say, one fitted on another sequence). Writes ``validation.json`` and, beside it, each model's run files
(``config.toml``, ``history.csv``, ``summary.json``) under ``<out>/<NAME>/`` unless the model is under ``results/``
already. For choices made on validation sequences only (issue 13); never point it at a test sequence. A choice's
figures go into its row of results/study/selection/README.md, not its raw files.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from paper_repro.atomic import atomic_write_text
from paper_repro.config import ExperimentConfig, load_experiment
from paper_repro.errors import PaperReproError
from paper_repro.scoring.motion_scores import fitted_translation_scale, trajectory_scores, with_translation_scale
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.tum.files import Trajectory, read_groundtruth, read_trajectory

RESULTS = (Path(__file__).resolve().parent.parent / "results").resolve()


def refuse_test_sequence(sequence: Path, cfg: ExperimentConfig, model: str) -> None:
    """Refuse a sequence that some split of the model's experiment tests on: choices are made on validation."""
    for name, split in cfg.splits.items():
        if sequence.name in split.test:
            raise PaperReproError(
                f"{sequence}: a test sequence of split {name!r} of {model}'s experiment; "
                "score validation sequences only (choices made on test sequences would be tuned on them)"
            )


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--translation-scales",
        type=lambda s: [float(x) for x in s.split(",")],
        default=[],
        help="comma-separated scales: the ATE with each model's translations multiplied by each",
    )
    parser.add_argument("models", nargs="+", help="NAME=path/to/model.keras")
    args = parser.parse_args(argv)
    for spec in args.models:
        model = spec.split("=", 1)[-1]
        saved = Path(model).parent / "config.toml"
        if saved.is_file():
            refuse_test_sequence(args.sequence, load_experiment(saved), model)
    gt = read_groundtruth(args.sequence / "groundtruth.txt")
    records = {}
    with tempfile.TemporaryDirectory() as tmp:
        est = None
        for spec in args.models:
            name, model = spec.split("=", 1)
            path = Path(tmp) / f"{name}.txt"
            cli = [sys.executable, "-m", "paper_repro", "--quiet", "odometry", "--model", model]
            subprocess.run([*cli, "--sequence", str(args.sequence), "--out", str(path)], check=True)
            est = read_trajectory(path)
            scale = fitted_translation_scale(gt, est)
            records[name] = {
                "model": model,
                **trajectory_scores(gt, est),
                "translation_scale_fitted": scale,
                "ate_at_fitted_scale_m": absolute_trajectory_error(gt, with_translation_scale(est, scale)).ate_rmse_m,
                "ate_at_scale_m": {
                    f"{s:g}": absolute_trajectory_error(gt, with_translation_scale(est, s)).ate_rmse_m
                    for s in args.translation_scales
                },
            }
            if Path(model).resolve().is_relative_to(RESULTS):  # committed already: its path in the JSON traces it
                continue
            folder = args.out / name
            folder.mkdir(parents=True, exist_ok=True)
            for item in ("config.toml", "history.csv", "summary.json"):
                if (Path(model).parent / item).is_file():
                    shutil.copy2(Path(model).parent / item, folder / item)
        assert est is not None
        zero = Trajectory.from_poses(est.timestamps_s, np.tile(est.poses[0], (len(est), 1, 1)))
        records["zero motion"] = trajectory_scores(gt, zero, decomposed=False)
    report = {"sequence": str(args.sequence), "data_source": "synthetic", "models": records}
    atomic_write_text(args.out / "validation.json", json.dumps(report, indent=1) + "\n")
    for name, r in records.items():
        extra = (
            f" | rot only {r['ate_rotation_only_m']:.3f} trans only {r['ate_translation_only_m']:.3f} "
            f"gain t {r['gain_translation']:.2f} r {r['gain_rotation']:.2f}"
            if "gain_rotation" in r
            else ""
        )
        rpe = f"RPE {r['rpe_trans_m'] * 1e3:.1f} mm / {r['rpe_rot_deg']:.2f} deg"
        if "translation_scale_fitted" in r:
            scaled = "".join(f", x{s}: {a:.3f}" for s, a in r["ate_at_scale_m"].items())
            extra += f" | scale fit {r['translation_scale_fitted']:.2f}: ATE {r['ate_at_fitted_scale_m']:.3f}{scaled}"
        print(f"{name:24s} ATE {r['ate_rmse_m']:.3f} m, {rpe}{extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
