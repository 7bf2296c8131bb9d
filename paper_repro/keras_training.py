"""The Keras objects of training: the pose loss, the callback that reseeds dropout every epoch, and Keras' backup
and checkpoint callbacks with their files replaced atomically.

Defined and registered once, at import (``paper_repro>PoseLoss`` in saved models). This module imports Keras,
so :mod:`paper_repro.train` imports it only where it trains, and importing ``train`` alone never loads
TensorFlow.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import keras
import numpy as np
from keras import ops

from paper_repro.atomic import atomic_write_text
from paper_repro.errors import PaperReproError

WEIGHTS_SUFFIX = ".weights.h5"  # Keras' save_weights refuses any other ending


def partial_path(path: str | os.PathLike) -> Path:
    """Where a weights file is written before it is renamed into place: ``x.weights.h5`` -> ``x.partial.weights.h5``."""
    path = Path(path)
    if not path.name.endswith(WEIGHTS_SUFFIX):
        raise ValueError(f"expected a *{WEIGHTS_SUFFIX} path. Received: {path}")
    return path.with_name(path.name[: -len(WEIGHTS_SUFFIX)] + ".partial" + WEIGHTS_SUFFIX)


@keras.saving.register_keras_serializable(package="paper_repro")
class PoseLoss(keras.losses.Loss):
    """MSE of the translation (m) plus ``rotation_weight`` times the MSE of the rotation (rad).

    y_true, y_pred: (batch, T, 6) ``[t, r]``. DeepVO's loss with its weight kappa.
    """

    def __init__(self, rotation_weight: float, name: str = "pose_loss", **kwargs):
        super().__init__(name=name, **kwargs)
        self.rotation_weight = float(rotation_weight)

    def call(self, y_true, y_pred):
        y_pred = ops.cast(y_pred, y_true.dtype)
        err = ops.square(y_true - y_pred)
        return ops.mean(err[..., :3], axis=-1) + self.rotation_weight * ops.mean(err[..., 3:], axis=-1)

    def get_config(self):
        return {**super().get_config(), "rotation_weight": self.rotation_weight}


class EpochSeeds(keras.callbacks.Callback):
    """Set every dropout seed generator from (seed, epoch) when an epoch begins.

    Keras does not save seed-generator states in its backups, so without this a resumed run would
    draw different dropout masks than an uninterrupted one.
    """

    def __init__(self, seed: int):
        super().__init__()
        self.seed = seed

    def on_epoch_begin(self, epoch, logs=None):
        k = 0
        for v in self.model.non_trainable_variables:
            if v.path.endswith("seed_generator_state"):
                v.assign(np.array([self.seed * 1_000_003 + k, epoch << 32], dtype=v.dtype))
                k += 1


class AtomicBackupAndRestore(keras.callbacks.BackupAndRestore):
    """Keras' BackupAndRestore, with each backup complete or absent.

    Keras writes ``latest.weights.h5`` in place, so a run killed while it writes (the paper profile's fused backup
    is ~7 GB, weights and Adam moments) leaves a truncated file that the next run cannot load. Here the weights
    go to ``latest.partial.weights.h5`` and are renamed over the old backup, then the epoch is written (atomically
    too). A run killed between the two renames resumes from the newer weights with the older epoch count and
    trains that epoch once more. A backup that still cannot be read (written by an older version of the kit) is
    an error naming it, rather than Keras' bare HDF5 message.
    """

    def _save_model(self):
        os.makedirs(self.backup_dir, exist_ok=True)
        partial = partial_path(self._weights_path)
        self.model.save_weights(filepath=str(partial), overwrite=True)
        os.replace(partial, self._weights_path)
        metadata = {"epoch": self._current_epoch, "batch": self._last_batch_seen}
        atomic_write_text(self._training_metadata_path, json.dumps(metadata))

    def on_train_begin(self, logs=None):
        try:
            super().on_train_begin(logs)
        except (OSError, ValueError) as e:
            raise PaperReproError(
                f"{self._weights_path}: the backup of an interrupted run cannot be read ({e}); delete "
                f"{self.backup_dir} to start the run over (or train with --force)"
            ) from None


class AtomicModelCheckpoint(keras.callbacks.ModelCheckpoint):
    """Keras' ModelCheckpoint for one ``*.weights.h5`` file, written beside it and renamed into place, so the best
    weights so far survive a run killed while it writes the next best."""

    def __init__(self, filepath: str | os.PathLike, **kwargs):
        self.final_path = Path(filepath)
        super().__init__(str(partial_path(filepath)), save_weights_only=True, **kwargs)

    def _save_model(self, epoch, batch, logs):
        super()._save_model(epoch, batch, logs)
        if os.path.exists(self.filepath):
            os.replace(self.filepath, self.final_path)
