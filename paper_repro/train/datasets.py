"""The datasets of one training run: the training windows in their per-epoch order with their augmentation draws,
and the validation windows."""

from __future__ import annotations

import dataclasses

import numpy as np

from paper_repro import data
from paper_repro.config import ExperimentConfig
from paper_repro.data.pipeline import make_dataset
from paper_repro.variants import registry as variants

AUGMENT_KEY_STRIDE = 1 << 32  # keys of epoch e: e * stride + slot (an epoch has far fewer than 2^32 windows)


def _augments(aug) -> bool:
    """Whether any per-window transform is on (a variant's setting under train.augment is the variant's own)."""
    owned = variants.config_keys()
    return any(getattr(aug, f.name) for f in dataclasses.fields(aug) if f"train.augment.{f.name}" not in owned)


def window_source(cfg: ExperimentConfig, samples, caches, inputs: tuple[str, ...]) -> data.WindowSource:
    """The training windows' source of ``samples``: the config's window and rotation."""
    return data.WindowSource(samples, caches, cfg.train.window, inputs, cfg.train.rotation)


def validation_data(cfg: ExperimentConfig, split_cfg, inputs):
    """(dataset, steps, windows) over the split's validation sequences, in order, no augmentation; or None.

    Windows do not overlap (stride = window): each validation pair counts once per epoch.
    """
    if not split_cfg.validation:
        return None
    samples = data.load_split_samples(cfg, split_cfg.validation)
    needs_images = "rgb" in inputs or "depth" in inputs
    caches: list[data.FrameCache | None] = (
        [data.training_frame_cache(s, cfg) for s in samples] if needs_images else [None] * len(samples)
    )
    windows = data.training_windows(samples, cfg.train.window, cfg.train.window)
    batch = min(cfg.train.batch_size, len(windows))
    steps = len(windows) // batch
    source = window_source(cfg, samples, caches, inputs)
    order = np.arange(steps * batch)
    return make_dataset(source, windows, order, batch, cfg.train.prefetch), steps, len(windows)


def training_dataset(
    cfg: ExperimentConfig, source: data.WindowSource, windows, *, seed: int, initial: int, epochs: int, steps: int
):
    """The training windows of the epochs still to run (after ``initial``), each epoch in its order of (seed, epoch),
    with each window's augmentation and frame step (a variant's, :meth:`paper_repro.variants.Variant.frame_step`)
    drawn from its key."""
    # Epochs still to run; a backup taken after the last epoch still needs a (never consumed) dataset.
    epochs_left = range(min(initial, epochs - 1), epochs)
    order = data.epoch_orders(len(windows), cfg.train.batch_size, seed, epochs_left, cfg.train.shuffle)
    # A window's augmentation key is (epoch, slot in the epoch): a resumed run draws what an uninterrupted one does.
    keys = np.concatenate([e * AUGMENT_KEY_STRIDE + np.arange(steps * cfg.train.batch_size) for e in epochs_left])
    augment = None
    if _augments(cfg.train.augment):

        def augment(arrays, key):
            rng = np.random.default_rng([seed, int(key)])
            return data.augment_window(arrays, rng, cfg.train.augment, cfg.train.rotation)

    return make_dataset(
        source,
        windows,
        order,
        cfg.train.batch_size,
        cfg.train.prefetch,
        augment=augment,
        keys=keys,
        frame_step=variants.frame_step(cfg, seed),
    )
