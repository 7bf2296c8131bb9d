"""The networks of an experiment, built untrained at its input size (a trained one is loaded by
:func:`paper_repro.scoring.trained_network.load_trained`)."""

from __future__ import annotations

import dataclasses

from paper_repro import models
from paper_repro.config import DTypePolicy, ExperimentConfig
from paper_repro.train.keras_objects import PoseLoss

# The paper's procedure: the single-modality networks first, their encoders the fusion networks' start.
PRETRAINED_SOURCES = {"rgbd": ("rgb", "depth"), "fused": ("rgb", "depth", "imu")}
# model.rgbd_fusion = "early": the rgbd network's one RGB-D encoder trains from scratch and starts the fused one.
EARLY_FUSION_SOURCES = {"rgbd": (), "fused": ("rgbd", "imu")}
# train.fused_init = "rgbd": each fused encoder from the trained rgbd network (the IMU's from the imu one), by fusion.
FUSED_FROM_RGBD = {
    "late": {"rgb": "rgbd", "depth": "rgbd", "imu": "imu"},
    "early": {"rgbd": "rgbd", "imu": "imu"},
}


def encoder_sources(cfg: ExperimentConfig, modality: str) -> dict[str, str]:
    """Each encoder of ``modality``'s network -> the trained network it is copied from (empty for a network trained
    from scratch). With ``train.fused_init = "rgbd"`` and late fusion, the rgbd network holds the RGB and depth
    encoders."""
    if modality == "fused" and cfg.train.fused_init == "rgbd":
        return dict(FUSED_FROM_RGBD[cfg.model.rgbd_fusion])
    table = EARLY_FUSION_SOURCES if cfg.model.rgbd_fusion == "early" else PRETRAINED_SOURCES
    return {m: m for m in table.get(modality, ())}


def pretrained_sources(cfg: ExperimentConfig, modality: str) -> tuple[str, ...]:
    """The trained networks whose encoders initialise ``modality``'s (:func:`encoder_sources`' values, in order)."""
    return tuple(dict.fromkeys(encoder_sources(cfg, modality).values()))


def build_experiment_model(cfg: ExperimentConfig, modality: str, *, dtype_policy: DTypePolicy | None = None):
    """The untrained network of ``modality`` at ``cfg``'s input size (and dtype policy, unless given)."""
    model_cfg = cfg.model if dtype_policy is None else dataclasses.replace(cfg.model, dtype_policy=dtype_policy)
    return models.build_model(
        model_cfg,
        image_height=cfg.data.image_height,
        image_width=cfg.data.image_width,
        imu_samples=models.imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz),
        modality=modality,
    )


def pose_loss(rotation_weight: float):
    """The training loss, :class:`paper_repro.train.keras_objects.PoseLoss`."""
    return PoseLoss(rotation_weight)


def inference_model(model):
    """An uncompiled copy of ``model`` with its weights (what is saved: no optimizer state)."""
    clone = type(model).from_config(model.get_config())
    # Variable by variable: get_weights() would hold a numpy copy of every weight at once (2.4 GB for the paper
    # profile's fused network) on top of the two models.
    for target, source in zip(clone.weights, model.weights, strict=True):
        target.assign(source)
    return clone
