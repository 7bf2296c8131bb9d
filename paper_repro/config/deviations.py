"""The paper's method choices an experiment departs from, in words, for the reports (Table II's header, csv, tex).

Every setting of the learned networks that differs from the paper's profile (``experiments/base.toml``: the paper's
values, and its own choices where the paper is silent) is one line of :func:`all_deviations`: the scale
(resolution, CNN widths, LSTM sizes) and the training (epochs, batch, window and its stride, the checkpoint rule,
augmentation) are :data:`DEVIATIONS` here; each method variant of REPRODUCE.md section 7
(pretrained encoders, gain calibration, where fusion happens, where the fused network starts, pairs of frames further
apart, the loss's scale) brings its own line from its module in :mod:`paper_repro.variants`. A new setting of the
scale or the training is one more entry of :data:`DEVIATIONS`; a new variant is a module there.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from paper_repro.config.loader import load_experiment
from paper_repro.config.schema import ExperimentConfig
from paper_repro.variants import registry
from paper_repro.variants.base import Deviation, Shown

PAPER_PROFILE = Path(__file__).resolve().parents[2] / "experiments" / "base.toml"


def _layers(layers) -> Any:
    return Shown(str([layer.channels for layer in layers]))


def _stride(c: ExperimentConfig) -> Any:
    splits = {n: s.window_stride for n, s in c.splits.items() if s.window_stride}
    return Shown(f"{c.train.window_stride}" + "".join(f", {n} = {v}" for n, v in splits.items()))


def _augment(c: ExperimentConfig) -> Any:
    a = c.train.augment
    names = ("flip_prob", "reverse_prob", "brightness", "contrast", "color", "noise_sigma")
    return Shown(", ".join(f"{n} {getattr(a, n):g}" for n in names if getattr(a, n)) or "none")


# One entry per setting of the learned networks a reader of Table II must know differs from the paper's, but the
# variants' (paper_repro.variants: each brings its own, placed among these by its ``after``).
DEVIATIONS: tuple[Deviation, ...] = (
    Deviation(
        "data.image_height x data.image_width",
        lambda c: Shown(f"{c.data.image_height}x{c.data.image_width}"),
        "the networks' frames (height x width), not the paper's {paper}",
    ),
    Deviation(
        "model.rgb_layers",
        lambda c: _layers(c.model.rgb_layers),
        "the RGB CNN's channels per layer, not Table I's {paper}",
    ),
    Deviation(
        "model.depth_layers",
        lambda c: _layers(c.model.depth_layers),
        "the depth CNN's channels per layer, not the paper profile's {paper}",
    ),
    Deviation(
        "model.feature_reduction",
        lambda c: c.model.feature_reduction,
        "conv6 reduced this way into the LSTM, not {paper} (DeepVO's)",
    ),
    Deviation(
        "model.batch_norm",
        lambda c: c.model.batch_norm,
        "batch normalisation after each convolution: not the paper's {paper}",
    ),
    Deviation(
        "model.imu_lstm_units x layers",
        lambda c: Shown(f"{c.model.imu_lstm_units}x{c.model.imu_lstm_layers}"),
        "the IMU LSTM, not the paper profile's {paper} (the paper gives no size)",
    ),
    Deviation(
        "model.pose_lstm_units x layers",
        lambda c: Shown(f"{c.model.pose_lstm_units}x{c.model.pose_lstm_layers}"),
        "the pose LSTM, not DeepVO's {paper} (the paper gives no size)",
    ),
    Deviation("model.dropout", lambda c: c.model.dropout, "dropout rate, not DeepVO's {paper}"),
    Deviation("train.epochs", lambda c: c.train.epochs, "training epochs, not the paper's {paper}"),
    Deviation(
        "train.modality_epochs",
        lambda c: Shown("{ " + ", ".join(f"{k} = {v}" for k, v in c.train.modality_epochs.items()) + " }"),
        "per-network epochs where they differ from train.epochs",
    ),
    Deviation("train.learning_rate", lambda c: c.train.learning_rate, "Adam's learning rate, not the paper's {paper}"),
    Deviation(
        "train.batch_size",
        lambda c: c.train.batch_size,
        "windows per batch, not the paper profile's {paper} (the paper is silent)",
    ),
    Deviation(
        "train.window",
        lambda c: c.train.window,
        "frame pairs per training window, not the paper profile's {paper} (the paper is silent)",
    ),
    Deviation(
        "train.window_stride",
        _stride,
        "training windows start this many pairs apart (per split where set), not every {paper}",
    ),
    Deviation(
        "train.rotation_weight",
        lambda c: c.train.rotation_weight,
        "the rotation term's weight in the loss, not the paper profile's {paper} (the paper is silent)",
    ),
    Deviation(
        "train.checkpoint",
        lambda c: c.train.checkpoint,
        "the checkpoint of least validation loss is kept, not the last epoch's (the paper trains its epochs through)",
    ),
    Deviation(
        "train.checkpoint_start",
        lambda c: c.train.checkpoint_start,
        "a network started from trained ones keeps its starting weights unless training lowers its validation ATE",
    ),
    Deviation(
        "train.augment",
        _augment,
        "training-time augmentation (mirror, time reversal, photometric; the paper mentions {paper})",
    ),
)


def all_deviations() -> tuple[Deviation, ...]:
    """Table II's deviations in order: :data:`DEVIATIONS` with the registered variants' lines among them."""
    return registry.deviations(DEVIATIONS)


@functools.lru_cache(maxsize=1)
def paper_profile() -> ExperimentConfig:
    """The paper's profile, every deviation's reference (``experiments/base.toml``)."""
    return load_experiment(PAPER_PROFILE)


def _shown(value) -> str:
    if isinstance(value, Shown):
        return str(value)
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"'
    return str(list(value))


def method_deviations(cfg: ExperimentConfig) -> list[str]:
    """One line per setting of the learned networks where ``cfg`` departs from the paper's profile: the setting,
    its value, and what it does (:func:`all_deviations`)."""
    paper = paper_profile()
    lines = []
    for d in all_deviations():
        value, reference = d.value(cfg), d.value(paper)
        if value != reference:
            lines.append(f"{d.key} = {_shown(value)}: {d.text.format(paper=_shown(reference))}")
    return lines
