"""The ``bf16`` section: a trained demo model's ATE under ``mixed_bfloat16`` and cast-once ``bfloat16``
against ``float32``, with the same weights."""

from __future__ import annotations

from typing import Any

from paper_repro.atomic import sha256_file
from paper_repro.bench.timing import log
from paper_repro.config import ExperimentConfig
from paper_repro.evaluate import absolute_trajectory_error
from paper_repro.models import InferenceNetwork, with_dtype_policy
from paper_repro.paths import results_dir
from paper_repro.predict import predicted_trajectory, sequence_source
from paper_repro.report.record import read_metrics
from paper_repro.train import load_trained
from paper_repro.tum.files import read_groundtruth
from paper_repro.tum.layout import sequence_dir
from paper_repro.weights import trained_model_path


def bench_bf16_ate(cfg: ExperimentConfig) -> dict | None:
    """ATE of the trained demo fused model's trajectory under mixed_bfloat16 and the cast-once bfloat16 path
    vs float32, same weights."""

    split = next(iter(cfg.splits))
    seed = cfg.train.seeds[0]
    mp = trained_model_path(cfg, split, "fused", seed)  # the run's, else the shipped copy (what predict loads)
    if not mp.is_file():
        log(f"  bf16 ATE: no trained fused model of {cfg.name!r} (run make demo first); skipped")
        return None
    sequence = cfg.split(split).test[0]
    source = sequence_source(cfg, sequence, "fused")
    gt = read_groundtruth(sequence_dir(cfg.data.root, sequence) / "groundtruth.txt")
    model32 = load_trained(cfg, split, "fused", seed)
    out: dict[str, Any] = {
        "experiment": cfg.name,
        "sequence": sequence,
        "model": str(mp),
        "model_sha256": sha256_file(mp),
    }
    for policy, model in (
        ("float32", model32),
        ("mixed_bfloat16", with_dtype_policy(model32, "mixed_bfloat16")),
        ("bfloat16", InferenceNetwork(model32, "bfloat16")),  # the weights cast once
    ):
        traj = predicted_trajectory(cfg, model, source)
        out[f"ate_rmse_m_{policy}"] = absolute_trajectory_error(gt, traj, cfg.evaluate.max_diff_s).ate_rmse_m
    out["relative_difference"] = abs(out["ate_rmse_m_mixed_bfloat16"] / out["ate_rmse_m_float32"] - 1)
    out["relative_difference_bfloat16"] = abs(out["ate_rmse_m_bfloat16"] / out["ate_rmse_m_float32"] - 1)
    # Which trained model this was: the float32 ATE should be the one results/<experiment>/metrics.json reports.
    out["metrics_json_ate_rmse_m"] = _reported_ate(cfg, split, sequence, "fused", seed)
    log(
        f"  bf16 ATE on {sequence}: float32 {out['ate_rmse_m_float32']:.4f} m, mixed_bfloat16 "
        f"{out['ate_rmse_m_mixed_bfloat16']:.4f} m ({out['relative_difference']:.2%} apart), bfloat16 cast once "
        f"{out['ate_rmse_m_bfloat16']:.4f} m ({out['relative_difference_bfloat16']:.2%} apart)"
    )
    return out


def _reported_ate(cfg: ExperimentConfig, split: str, sequence: str, method: str, seed: int) -> float | None:

    path = results_dir(cfg) / "metrics.json"
    if not path.is_file():
        return None
    for entry in read_metrics(path)["entries"]:
        if (entry["split"], entry["sequence"], entry["method"], entry["seed"]) == (split, sequence, method, seed):
            return entry["ate_rmse_m"]
    return None
