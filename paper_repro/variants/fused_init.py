"""``train.fused_init = "rgbd"``: the fused network starts as the trained RGB-D network (its encoders, the IMU's from
the imu one, and its pose LSTM and head), not from the single encoders. The fused network only: the other networks'
training key leaves the setting out."""

from __future__ import annotations

from collections.abc import Mapping

from paper_repro.variants.base import Deviation, Variant

# Each fused encoder -> the trained network it is copied from, by model.rgbd_fusion.
FUSED_FROM_RGBD = {
    "late": {"rgb": "rgbd", "depth": "rgbd", "imu": "imu"},
    "early": {"rgbd": "rgbd", "imu": "imu"},
}


class FusedInit(Variant):
    name = "fused_init"
    config_keys = ("train.fused_init",)
    deviation = Deviation(
        "train.fused_init",
        lambda c: c.train.fused_init,
        "the fused network starts as the trained RGB-D network, not from the single encoders",
    )

    def active(self, cfg) -> bool:
        return cfg.train.fused_init == "rgbd"

    def networks(self, cfg) -> tuple[str, ...]:
        return ("fused",)

    def training_key(self, cfg, modality: str | None, settings: dict, resolved: Mapping) -> None:
        if modality is not None and modality != "fused":  # only fused's training reads it
            settings["train"].pop("fused_init")

    def encoder_sources(self, cfg, modality: str, sources: dict[str, str]) -> dict[str, str]:
        return dict(FUSED_FROM_RGBD[cfg.model.rgbd_fusion])

    def pose_source(self, cfg, modality: str) -> tuple[str, str] | None:
        return ("rgbd", 'train.fused_init = "rgbd"')


VARIANT = FusedInit()
