"""The networks of an experiment, built untrained at its input size (a trained one is loaded by
:func:`paper_repro.scoring.trained_network.load_trained`)."""

from __future__ import annotations

import dataclasses

from paper_repro import models
from paper_repro.config import DTypePolicy, ExperimentConfig
from paper_repro.train.keras_objects import PoseLoss
from paper_repro.variants import registry as variants

# The paper's procedure: the single-modality networks first, their encoders the fusion networks' start.
PRETRAINED_SOURCES = {"rgbd": ("rgb", "depth"), "fused": ("rgb", "depth", "imu")}


def encoder_sources(cfg: ExperimentConfig, modality: str) -> dict[str, str]:
    """Each encoder of ``modality``'s network -> the trained network it is copied from (empty for a network trained
    from scratch): the paper's procedure, as the active variants change it
    (:meth:`paper_repro.variants.Variant.encoder_sources`: early fusion, the fused network started from rgbd)."""
    return variants.encoder_sources(cfg, modality, {m: m for m in PRETRAINED_SOURCES.get(modality, ())})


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
