"""``model.rgbd_fusion = "early"``: RGB and depth are stacked into one CNN, not joined after two. The networks that
see both (rgbd, fused). Its graph is built in :mod:`paper_repro.models` (which reads ``model.rgbd_fusion``); here,
where its networks start: the rgbd network's one RGB-D encoder trains from scratch and starts the fused one."""

from __future__ import annotations

from paper_repro.variants.base import Deviation, Variant

EARLY_FUSION_SOURCES = {"rgbd": (), "fused": ("rgbd", "imu")}


class RGBDFusion(Variant):
    name = "rgbd_fusion"
    config_keys = ("model.rgbd_fusion",)
    deviation = Deviation(
        "model.rgbd_fusion",
        lambda c: c.model.rgbd_fusion,
        "RGB and depth are stacked into one CNN, not joined after two",
    )

    def active(self, cfg) -> bool:
        return cfg.model.rgbd_fusion == "early"

    def networks(self, cfg) -> tuple[str, ...]:
        return ("rgbd", "fused")

    def encoder_sources(self, cfg, modality: str, sources: dict[str, str]) -> dict[str, str]:
        return {m: m for m in EARLY_FUSION_SOURCES.get(modality, ())}


VARIANT = RGBDFusion()
