"""The method variants: deviations from the paper's method that a profile selects, one module each.

Each module declares a :class:`~paper_repro.variants.base.Variant`: its settings, its Table II line, which networks
it applies to, and the hooks it needs (its part of a run's training key, its frame step per training window, how it
starts a network, its loss options). The core asks :mod:`~paper_repro.variants.registry` and never branches on a
variant's name. A new variant is one module here (registered below), one profile that selects it, and one test.

Registered in Table II's order (a variant's line follows the one its deviation names in ``after``, or comes last):
:mod:`~.loss_scale`, :mod:`~.frame_steps`, :mod:`~.pretrained_encoders`, :mod:`~.calibrated_gains`,
:mod:`~.rgbd_fusion`, :mod:`~.fused_init` (after rgbd_fusion: its encoder sources override early fusion's).
"""

from __future__ import annotations

from paper_repro.variants import calibrated_gains, frame_steps, fused_init, loss_scale, pretrained_encoders, rgbd_fusion
from paper_repro.variants.base import Deviation, Shown, Variant
from paper_repro.variants.registry import (
    active_variants,
    config_keys,
    register,
    unregister,
    variant,
    variants,
)

for _module in (loss_scale, frame_steps, pretrained_encoders, calibrated_gains, rgbd_fusion, fused_init):
    register(_module.VARIANT)

__all__ = [
    "Deviation",
    "Shown",
    "Variant",
    "active_variants",
    "config_keys",
    "register",
    "unregister",
    "variant",
    "variants",
]
