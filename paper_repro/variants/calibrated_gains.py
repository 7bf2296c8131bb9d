"""``calibrate.modalities``: these networks' per-pair motion is also divided by gains fitted on their split's
validation sequences (``paper-repro calibrate``, :mod:`paper_repro.scoring.gains`); each calibrated network's test
trajectory is written beside its raw one as the method ``<modality>_cal`` (the _cal columns of Table II). It changes
no training: no training key, no start, no loss."""

from __future__ import annotations

from paper_repro.variants.base import Deviation, Variant


class CalibratedGains(Variant):
    name = "calibrated_gains"
    config_keys = ("calibrate.modalities",)
    deviation = Deviation(
        "calibrate.modalities",
        lambda c: c.calibrate.modalities,
        "these networks' per-pair motion is also divided by gains fitted on validation "
        "(the _cal columns, beside the raw ones)",
    )

    def active(self, cfg) -> bool:
        return bool(cfg.calibrate.modalities)

    def networks(self, cfg) -> tuple[str, ...]:
        return tuple(cfg.calibrate.modalities)


VARIANT = CalibratedGains()
