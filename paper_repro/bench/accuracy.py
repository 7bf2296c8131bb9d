"""The ``bf16`` section: each trained demo network's ATE under ``mixed_bfloat16`` and cast-once ``bfloat16``
against ``float32``, with the same weights, and its poses streamed (plain and pipelined) against windowed.

A network whose pose head is all zeros outputs the same motion whatever its other weights are: the pose statistics'
mean (or, for the motion-prior networks before issue 41, whose RGB-D and fused networks kept their zero-initialised
head, their prior: REPRODUCE.md section 11). Its ATE is the same under every dtype by construction, so such a
network is marked ``output_is_prior`` (the record's key since then) and the section's ``learned`` summary is taken
over the networks whose output depends on their weights.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from paper_repro.atomic import sha256_file
from paper_repro.bench.timing import log
from paper_repro.config import ExperimentConfig
from paper_repro.modalities import MODALITIES
from paper_repro.models import InferenceNetwork, with_dtype_policy
from paper_repro.paths import results_dir
from paper_repro.report.record import read_metrics
from paper_repro.scoring.relative_poses import predict_relative, stream_relative
from paper_repro.scoring.sequence_estimate import predicted_trajectory, sequence_source
from paper_repro.scoring.shipped_weights import trained_model_path
from paper_repro.scoring.trained_network import load_trained
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.tum.files import read_groundtruth
from paper_repro.tum.layout import sequence_dir


def bench_bf16_ate(cfg: ExperimentConfig) -> dict | None:
    """Per trained network of ``cfg`` (first split, first seed, first test sequence): the ATE of its trajectory
    in float32, under mixed_bfloat16 and with the weights cast once to bfloat16, and the largest difference
    between its streamed and windowed poses; ``learned``: the largest relative ATE difference over the networks
    whose output is not just their prior."""
    split = next(iter(cfg.splits))
    seed = cfg.train.seeds[0]
    sequence = cfg.split(split).test[0]
    modalities = [m for m in MODALITIES if trained_model_path(cfg, split, m, seed).is_file()]
    if not modalities:
        log(f"  bf16 ATE: no trained network of {cfg.name!r} (run make demo first); skipped")
        return None
    gt = read_groundtruth(sequence_dir(cfg.data.root, sequence) / "groundtruth.txt")
    networks = [_network_ate(cfg, split, seed, sequence, modality, gt) for modality in modalities]
    learned = [n for n in networks if not n["output_is_prior"]]
    out: dict[str, Any] = {"experiment": cfg.name, "sequence": sequence, "split": split, "seed": seed}
    out["networks"] = networks
    out["learned"] = {
        "modalities": [n["modality"] for n in learned],
        "max_relative_difference_mixed_bfloat16": max((n["relative_difference"] for n in learned), default=None),
        "max_relative_difference_bfloat16": max((n["relative_difference_bfloat16"] for n in learned), default=None),
    }
    return out


def _network_ate(cfg: ExperimentConfig, split: str, seed: int, sequence: str, modality: str, gt) -> dict:
    mp = trained_model_path(cfg, split, modality, seed)  # the run's, else the shipped copy (what predict loads)
    source = sequence_source(cfg, sequence, modality)
    model32 = load_trained(cfg, split, modality, seed)
    out: dict[str, Any] = {
        "modality": modality,
        "model": str(mp),
        "model_sha256": sha256_file(mp),
        "output_is_prior": output_is_prior(model32),
    }
    bf16 = InferenceNetwork(model32, "bfloat16")  # the weights cast once
    for policy, model in (
        ("float32", model32),
        ("mixed_bfloat16", with_dtype_policy(model32, "mixed_bfloat16")),
        ("bfloat16", bf16),
    ):
        traj = predicted_trajectory(cfg, model, source)
        out[f"ate_rmse_m_{policy}"] = absolute_trajectory_error(gt, traj, cfg.evaluate.max_diff_s).ate_rmse_m
    out["relative_difference"] = abs(out["ate_rmse_m_mixed_bfloat16"] / out["ate_rmse_m_float32"] - 1)
    out["relative_difference_bfloat16"] = abs(out["ate_rmse_m_bfloat16"] / out["ate_rmse_m_float32"] - 1)
    out["streamed_max_abs_diff_vs_windowed"] = {
        **_streamed_difference(cfg, InferenceNetwork(model32, "float32"), source),
        **_streamed_difference(cfg, bf16, source),
    }
    # Which trained model this was: the float32 ATE should be the one results/<experiment>/metrics.json reports.
    out["metrics_json_ate_rmse_m"] = _reported_ate(cfg, split, sequence, modality, seed)
    log(
        f"  bf16 ATE, {modality} on {sequence}: float32 {out['ate_rmse_m_float32']:.4f} m, mixed_bfloat16 "
        f"{out['ate_rmse_m_mixed_bfloat16']:.4f} m ({out['relative_difference']:.2%} apart), bfloat16 cast once "
        f"{out['ate_rmse_m_bfloat16']:.4f} m ({out['relative_difference_bfloat16']:.2%} apart)"
        + (" [output is its prior]" if out["output_is_prior"] else "")
        + "; streamed against windowed poses, max abs difference: "
        + ", ".join(f"{k} {v:.1e}" for k, v in out["streamed_max_abs_diff_vs_windowed"].items())
    )
    return out


def output_is_prior(model) -> bool:
    """Whether ``model``'s pose head is all zeros: its output is then the output statistics' mean (a motion prior's
    network's, its prior), whatever its other weights and the dtype they are computed in."""
    head = model.get_layer("pose_head")
    return not (np.any(np.asarray(head.kernel)) or np.any(np.asarray(head.bias)))


def _streamed_difference(cfg: ExperimentConfig, network: InferenceNetwork, source) -> dict[str, float]:
    """The largest difference between the network's relative poses over the sequence, streamed (plain and
    pipelined, replaying prediction's windows) and windowed as prediction runs it: the same function."""
    windowed = predict_relative(network, source, 0, cfg.train.window, cfg.predict.batch_size)
    return {
        f"{network.dtype}_{'pipelined' if piped else 'plain'}": float(
            abs(stream_relative(network, source, 0, cfg.train.window, pipelined=piped) - windowed).max()
        )
        for piped in (False, True)
    }


def _reported_ate(cfg: ExperimentConfig, split: str, sequence: str, method: str, seed: int) -> float | None:
    path = results_dir(cfg) / "metrics.json"
    if not path.is_file():
        return None
    for entry in read_metrics(path)["entries"]:
        if (entry["split"], entry["sequence"], entry["method"], entry["seed"]) == (split, sequence, method, seed):
            return entry["ate_rmse_m"]
    return None
