"""Config keys added after runs were written: the value a resolved ``config.toml`` that lacks one loads with.

The dataclasses of :mod:`~paper_repro.config.schema` hold no values, so a profile that leaves out a key is refused
(``missing key ...``, naming the file). A resolved ``config.toml`` a run wrote before a key existed
(``results/*/config.toml``, ``runs/``) still loads: :func:`fill_added_keys` gives it what its run did, the
behaviour of before the key (the value the code default had then, not necessarily ``experiments/base.toml``'s).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

from paper_repro.config.synth_schema import legacy_texture_pools

# Dotted key -> its value in a resolved config written before it existed, applied in order where the key's table is
# there and the key is not. A table as the value: the whole table was added at once (its keys came with it).
ADDED_KEYS: dict[str, Any] = {
    "data.cache_workers": 1,  # one process built a frame cache (the values do not depend on it)
    "imu.bridge_max_gap_s": 0.0,  # no bridging of ground-truth gaps
    "synth.motions": [],  # no generated motions
    # every room textured from every TUM frame under synth.textures (what they rendered; `check` refuses it)
    "synth.texture_pools": {k: list(v) for k, v in dataclasses.asdict(legacy_texture_pools()).items()},
    "train.composed_weight": 0.0,
    "train.loss_scale": "physical",
    "train.checkpoint": "last",
    "train.modality_epochs": {},
    "train.fused_init": "encoders",
    "train.jit_compile": False,
    "train.checkpoint_start": False,
    "train.pretrained_encoders": [],
    "train.augment": {},  # no augmentation: each key of it zero
    "train.augment.flip_prob": 0.0,
    "train.augment.reverse_prob": 0.0,
    "train.augment.brightness": 0.0,
    "train.augment.contrast": 0.0,
    "train.augment.color": 0.0,
    "train.augment.noise_sigma": 0.0,
    "train.augment.frame_steps": [1],
    "baseline.flow_depth_image_height": 64,
    "baseline.flow_depth_image_width": 96,
    "baseline.flow_preset": "medium",
    "baseline.prior_min_depth_m": 0.1,
    "baseline.prior_border_px": 3,
    "baseline.prior_reweights": 3,
    "baseline.prior_residual_floor_px": 0.3,
    "baseline.prior_iterations": 16,
    "baseline.prior_warps": 1,
    "baseline.gyro_gate_deg": 4.0,
    "check.require_fused_below_zero": False,
    "model.rgbd_fusion": "late",
    "model.early_depth_scale": 1.0,
    # no budget goals, no calibration, no pretraining
    "budget": {
        "goal_ate_m": {},
        "rotation_rpe_deg": [0.01, 5.0],
        "translation_rpe_m": [1e-4, 0.1],
        "grid_points": 16,
        "draws": 16,
        "seed": 0,
    },
    "calibrate": {"modalities": [], "min_gain": 0.2},
    "pretrain": {
        "modalities": [],
        "out_dir": "",
        "frame_steps": [1],
        "both_ways": False,
        "output_stride": 4,
        "decoder_channels": 32,
        "scale_weights": [1.0],
        "epochs": 0,
        "batch_size": 1,
        "learning_rate": 1e-3,
        "seed": 0,
        "flip_prob": 0.0,
        "brightness": 0.0,
        "noise_sigma": 0.0,
    },
}


def fill_added_keys(tables: dict, *, resolved: bool) -> dict:
    """``tables`` (one config file's) with the keys of :data:`ADDED_KEYS` it lacks, where it is a ``resolved``
    config the kit wrote; a profile is returned as it is (a key it lacks is an error at the build)."""
    if not resolved:
        return tables
    out = copy.deepcopy(tables)
    for dotted, value in ADDED_KEYS.items():
        *parents, key = dotted.split(".")
        node: Any = out
        for name in parents:
            node = node.get(name) if isinstance(node, dict) else None
        if isinstance(node, dict) and key not in node:
            node[key] = copy.deepcopy(value)
    return out
