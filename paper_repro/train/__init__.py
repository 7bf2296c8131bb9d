"""Training one modality's pose network, as the paper does: Adam, 200 epochs, dropout and batch norm.

RGB, depth and IMU networks are trained separately, each with its own pose LSTM; the fused (and the
rgb+depth) network then starts from their encoders. Everything a run writes goes to
``runs/<experiment>/<split>/<modality>/seed<k>/``:

- ``model.keras`` (weights, architecture, the input statistics the model holds), written last;
- ``config.toml`` (the resolved experiment config), ``history.csv`` (loss per epoch), ``tensorboard/``;
- ``summary.json``: what was trained on, how long it took, the final loss, the model's sha256;
- ``backup/`` while training runs: Keras ``BackupAndRestore``, so a killed run resumes where it stopped.

Resuming is exact when ``train.deterministic`` is on: the batch order of each epoch depends only on
(seed, epoch) (:func:`paper_repro.data.epoch_orders`), the optimizer state is in the backup, and the
dropout seeds are reset from (seed, epoch) at the start of every epoch
(:class:`paper_repro.train.keras_objects.EpochSeeds`).

Modules: :mod:`~.loop` (one run: data, model, ``fit``, what is written), :mod:`~.datasets` (the training windows
in their per-epoch order, the validation windows), :mod:`~.validation` (the validation ATE, the starting weights'
score, the weights kept), :mod:`~.networks` (building a network for an experiment; a trained one is loaded by
:mod:`paper_repro.scoring.trained_network`), :mod:`~.run_folder` (what a run folder holds, the checks before
resuming or skipping it, ``--force``'s removal), :mod:`~.keras_objects` (the loss and callbacks), :mod:`~.distribute`
(devices, determinism, strategies). The method variants' hooks (a pretrained encoder, a frame step, a loss option)
come from :mod:`paper_repro.variants`.
"""

from paper_repro.train.datasets import AUGMENT_KEY_STRIDE
from paper_repro.train.loop import TrainResult, train, train_runs, window_stride
from paper_repro.train.networks import (
    PRETRAINED_SOURCES,
    build_experiment_model,
    encoder_sources,
    inference_model,
    pose_loss,
    pretrained_sources,
)
from paper_repro.train.run_folder import (
    RUN_ENTRIES,
    RUN_MARKERS,
    check_same_training,
    remove_run_folder,
    training_settings,
)

__all__ = [
    "AUGMENT_KEY_STRIDE",
    "PRETRAINED_SOURCES",
    "pretrained_sources",
    "encoder_sources",
    "RUN_ENTRIES",
    "RUN_MARKERS",
    "TrainResult",
    "build_experiment_model",
    "check_same_training",
    "inference_model",
    "pose_loss",
    "remove_run_folder",
    "train",
    "train_runs",
    "training_settings",
    "window_stride",
]
