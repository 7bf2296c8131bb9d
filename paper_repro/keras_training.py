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


def rotvec_to_matrix(r):
    """(..., 3) rotation vectors (rad) -> (..., 3, 3) rotation matrices (Rodrigues; its series near zero)."""
    theta2 = ops.sum(r * r, axis=-1)[..., None, None]
    theta = ops.sqrt(theta2 + 1e-12)
    small = theta2 < 1e-6
    a = ops.where(small, 1.0 - theta2 / 6.0, ops.sin(theta) / theta)
    b = ops.where(small, 0.5 - theta2 / 24.0, (1.0 - ops.cos(theta)) / ops.maximum(theta2, 1e-12))
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    zero = ops.zeros_like(x)
    k = ops.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1)
    k = ops.reshape(k, (*ops.shape(r)[:-1], 3, 3))
    eye = ops.eye(3, dtype=r.dtype)
    return eye + a * k + b * ops.matmul(k, k)


def composed_motions(poses):
    """(B, T, 6) relative ``[t, rotvec]`` per pair -> the window's first camera's pose of every later one:
    translations (B, T, 3) and rotations (B, T, 3, 3), chained ``R <- R R_k``, ``t <- t + R t_k``."""
    rotations = rotvec_to_matrix(poses[..., 3:])
    steps = poses.shape[1]
    r_c = rotations[:, 0]
    t_c = poses[:, 0, :3]
    ts, rs = [t_c], [r_c]
    for k in range(1, steps):
        t_c = t_c + ops.squeeze(ops.matmul(r_c, poses[:, k, :3, None]), -1)
        r_c = ops.matmul(r_c, rotations[:, k])
        ts.append(t_c)
        rs.append(r_c)
    return ops.stack(ts, axis=1), ops.stack(rs, axis=1)


@keras.saving.register_keras_serializable(package="paper_repro")
class PoseLoss(keras.losses.Loss):
    """MSE of the translation (m) plus ``rotation_weight`` times the MSE of the rotation (rad), per pair; plus
    ``composed_weight`` times the same on the window's composed motion (each pose in the window's first camera,
    :func:`composed_motions`; its rotation as the mean squared difference of the matrices).

    y_true, y_pred: (batch, T, 6) ``[t, r]``, ``r`` a rotation vector when ``composed_weight > 0``. DeepVO's loss
    with its weight kappa. The composed term penalises an error that repeats along the window (a bias, which
    integrates into ATE linearly) more than one that does not (REPRODUCE.md section 11, the error budget).
    """

    def __init__(self, rotation_weight: float, composed_weight: float = 0.0, name: str = "pose_loss", **kwargs):
        super().__init__(name=name, **kwargs)
        self.rotation_weight = float(rotation_weight)
        self.composed_weight = float(composed_weight)

    def call(self, y_true, y_pred):
        y_pred = ops.cast(y_pred, y_true.dtype)
        err = ops.square(y_true - y_pred)
        loss = ops.mean(err[..., :3], axis=-1) + self.rotation_weight * ops.mean(err[..., 3:], axis=-1)
        if self.composed_weight:
            t_true, r_true = composed_motions(y_true)
            t_pred, r_pred = composed_motions(y_pred)
            t_err = ops.mean(ops.square(t_true - t_pred), axis=-1)
            r_err = ops.mean(ops.square(r_true - r_pred), axis=(-2, -1))
            loss = loss + self.composed_weight * (t_err + self.rotation_weight * r_err)
        return loss

    def get_config(self):
        return {
            **super().get_config(),
            "rotation_weight": self.rotation_weight,
            "composed_weight": self.composed_weight,
        }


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
        except OSError as e:  # h5py's error for a truncated or corrupt file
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


def best_validation_checkpoint(
    path: str | os.PathLike, monitor: str, best_so_far: float | None = None
) -> AtomicModelCheckpoint:
    """``train.checkpoint = "best_validation"``: the weights of the epoch of least ``monitor`` (the validation
    loss) at ``path``, replaced only by an epoch strictly below every earlier one; ``best_so_far``: the least value
    of the epochs a resumed run has done already (None for a fresh run). ``mode="min"`` is spelled out rather than
    left to Keras' guess from the name."""
    return AtomicModelCheckpoint(
        path, monitor=monitor, mode="min", save_best_only=True, initial_value_threshold=best_so_far
    )
