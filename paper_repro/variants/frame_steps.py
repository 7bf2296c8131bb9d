"""``train.augment.frame_steps``: training pairs also span frames further apart than consecutive (larger steps,
larger flows). Every network; per training window, a frame step drawn from the window's key on a stream of its own
(not the augmentation's), so a resumed run draws what an uninterrupted one does. The frame caches hold every frame
and need no key of it; a run's training key holds it with the train section."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from paper_repro.modalities import MODALITIES
from paper_repro.variants.base import Deviation, Variant

FRAME_STEP_STREAM = 1  # frame steps draw from rng([seed, key, FRAME_STEP_STREAM]), not augment's rng([seed, key])


class FrameSteps(Variant):
    name = "frame_steps"
    config_keys = ("train.augment.frame_steps",)
    deviation = Deviation(
        "train.augment.frame_steps",
        lambda c: c.train.augment.frame_steps,
        "training pairs also span frames further apart than consecutive",
    )

    def active(self, cfg) -> bool:
        return set(cfg.train.augment.frame_steps) != {1}

    def networks(self, cfg) -> tuple[str, ...]:
        return MODALITIES

    def frame_step(self, cfg, seed: int) -> Callable[[int], int] | None:
        steps_drawn = cfg.train.augment.frame_steps

        def frame_step(key):  # its own stream of the window's key, apart from augment's draws
            return int(np.random.default_rng([seed, int(key), FRAME_STEP_STREAM]).choice(steps_drawn))

        return frame_step


VARIANT = FrameSteps()
