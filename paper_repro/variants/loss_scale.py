"""``train.loss_scale = "standardized"``: each pose component's error over its training std in the loss (TartanVO's
normalisation), not in metres and radians. Every network; no cache key of its own (the train section is one); it
changes the loss only (:class:`paper_repro.train.keras_objects.PoseLoss`'s ``component_std``)."""

from __future__ import annotations

from collections.abc import Mapping

from paper_repro.modalities import MODALITIES
from paper_repro.variants.base import Deviation, Variant


class LossScale(Variant):
    name = "loss_scale"
    config_keys = ("train.loss_scale",)
    deviation = Deviation(
        "train.loss_scale",
        lambda c: c.train.loss_scale,
        "each pose component's error over its training std in the loss, not in metres and radians ({paper})",
        after="train.rotation_weight",
    )

    def active(self, cfg) -> bool:
        return cfg.train.loss_scale == "standardized"

    def networks(self, cfg) -> tuple[str, ...]:
        return MODALITIES

    def loss_options(self, cfg, stats: Mapping) -> dict:
        return {"component_std": stats["pose_std"].tolist()}


VARIANT = LossScale()
