"""The Keras objects of training: the pose loss, the callback that reseeds dropout every epoch, and Keras' backup
and checkpoint callbacks with their files replaced atomically and their disk space checked first.

A full disk stops training cleanly at an epoch's end (:class:`DiskSpaceGuard`, :func:`save_weights_atomically`):
one ``PATH: No space left on device (...)`` line, nothing half-written left, and the backup of the last epoch
that was saved kept for the resume.

Defined and registered once, at import (``paper_repro>PoseLoss`` in saved models). Used by the pose training
(:mod:`paper_repro.train.loop`) and the flow pretraining (:mod:`paper_repro.pretrain.run`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import keras
import numpy as np
import tensorflow as tf
from keras import ops

from paper_repro.atomic import atomic_write_text, naming_path, require_free_space
from paper_repro.errors import PaperReproError

WEIGHTS_SUFFIX = ".weights.h5"  # Keras' save_weights refuses any other ending
# HDF5's headers per saved variable: measured 1.33 kB (smoke rgb network with Adam, 53 variables) and 1.37 kB
# (smoke fused, 97); taken three times over.
HDF5_BYTES_PER_VARIABLE = 4096
WRITE_MARGIN_BYTES = 1 << 20  # what an epoch writes besides the weights: history.csv, tensorboard events, metadata
DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG)


def partial_path(path: str | os.PathLike) -> Path:
    """Where a weights file is written before it is renamed into place: ``x.weights.h5`` -> ``x.partial.weights.h5``."""
    path = Path(path)
    if not path.name.endswith(WEIGHTS_SUFFIX):
        raise ValueError(f"expected a *{WEIGHTS_SUFFIX} path. Received: {path}")
    return path.with_name(path.name[: -len(WEIGHTS_SUFFIX)] + ".partial" + WEIGHTS_SUFFIX)


def _itemsize(dtype) -> int:
    try:
        return np.dtype(keras.backend.standardize_dtype(dtype)).itemsize
    except TypeError:  # bfloat16, float8 types numpy does not name
        bits = re.search(r"(\d+)", str(dtype))
        return int(bits.group(1)) // 8 if bits else 4


def weights_file_bytes(model: keras.Model) -> int:
    """An upper bound on the size of ``model.save_weights``' file: every variable of the model and of its
    optimizer (Adam's moments, which the backup and checkpoint files hold too), HDF5's headers, and a margin."""
    variables = list(model.weights)
    optimizer = getattr(model, "optimizer", None)
    if optimizer is not None and optimizer.built:
        variables += list(optimizer.variables)
    elif optimizer is not None:  # before the first step: Adam's two moments of every trainable variable to come
        variables += 2 * list(model.trainable_variables)
    data = sum(int(np.prod(v.shape)) * _itemsize(v.dtype) for v in variables)
    return data + HDF5_BYTES_PER_VARIABLE * len(variables) + WRITE_MARGIN_BYTES


def save_weights_atomically(model: keras.Model, path: str | os.PathLike, *, what: str, hint: str = "") -> Path:
    """``model.save_weights`` to ``x.partial.weights.h5``, renamed onto ``path`` when complete.

    The free space is checked first (:func:`~paper_repro.atomic.require_free_space`): h5py on a disk that fills
    while it writes prints a traceback per object and crashes the process when the file is closed (exit 139, seen
    on a 260 kB tmpfs), so it must not start a file that cannot fit. Any failure removes the partial file, and a
    disk error names ``path``: nothing half-written is left looking complete.
    """
    path = Path(path)
    partial = partial_path(path)
    require_free_space(path, weights_file_bytes(model), what, hint)
    try:
        model.save_weights(str(partial), overwrite=True)
        os.replace(partial, path)
    except OSError as e:
        partial.unlink(missing_ok=True)
        if e.errno in DISK_ERRNOS:  # h5py's own message is a page of HDF5 internals
            raise OSError(e.errno, os.strerror(e.errno), str(path)) from None
        raise
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return path


def resume_hint(epochs_saved: int) -> str:
    """What a run stopped by a full disk keeps for its resume."""
    if epochs_saved:
        return f"the backup of epoch {epochs_saved} is kept: free some space and run again to resume from it"
    return "no epoch was backed up yet: free some space and run again"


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
    With ``component_std`` (``train.loss_scale = "standardized"``) each pair component's squared error is divided
    by its training variance first, as TartanVO normalises its targets; the composed term stays in m and rad.
    """

    def __init__(
        self,
        rotation_weight: float,
        composed_weight: float = 0.0,
        component_std: Sequence[float] | None = None,
        name: str = "pose_loss",
        **kwargs,
    ):
        super().__init__(name=name, **kwargs)
        self.rotation_weight = float(rotation_weight)
        self.composed_weight = float(composed_weight)
        # train.loss_scale = "standardized": each pair component's error divided by its training std
        self.component_std = None if component_std is None else [float(v) for v in component_std]
        if self.component_std is not None and (
            len(self.component_std) != 6 or not all(v > 0 for v in self.component_std)
        ):
            raise ValueError(f"component_std must be 6 positive numbers, got {self.component_std}")

    def call(self, y_true, y_pred):
        y_pred = ops.cast(y_pred, y_true.dtype)
        err = ops.square(y_true - y_pred)
        if self.component_std is not None:
            err = err / ops.cast(ops.square(ops.convert_to_tensor(self.component_std)), err.dtype)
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
            "component_std": self.component_std,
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


class DiskSpaceGuard(keras.callbacks.Callback):
    """Stop training cleanly when the disk of ``folder`` cannot take an epoch's backup (:func:`weights_file_bytes`):
    before the first epoch, and at each epoch's end before anything of the epoch is written. An ``OSError(ENOSPC)``
    naming the folder, which the command line prints as one line (exit 1). First in the callback list, so it runs
    before TensorBoard opens its writers (TensorFlow's error on a full disk is no OSError); ``epochs_saved`` is
    the epoch the run resumes after (0 for a fresh run), whose backup stays."""

    def __init__(self, folder: str | os.PathLike, epochs_saved: int = 0):
        super().__init__()
        self.folder = Path(folder)
        self.epochs_saved = epochs_saved

    def on_train_begin(self, logs=None):
        require_free_space(
            self.folder, weights_file_bytes(self.model), "an epoch's backup", resume_hint(self.epochs_saved)
        )

    def on_epoch_end(self, epoch, logs=None):
        require_free_space(self.folder, weights_file_bytes(self.model), f"saving epoch {epoch + 1}", resume_hint(epoch))


_TF_DISK_ERRORS = {os.strerror(n): n for n in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES)}


@contextlib.contextmanager
def tensorflow_disk_errors(folder: str | os.PathLike) -> Iterator[None]:
    """TensorFlow's errors for a full or read-only disk (TensorBoard's event writers raise
    ``ResourceExhaustedError: {{function_node ...}} PATH; No space left on device``) as ``OSError(errno, reason,
    PATH)``, one line on the command line; PATH is ``folder`` where the message names no file."""
    try:
        yield
    except tf.errors.OpError as e:
        for reason, number in _TF_DISK_ERRORS.items():
            if reason in e.message:
                named = re.search(rf"(/[^\s;]+); {re.escape(reason)}", e.message)
                raise OSError(number, reason, named.group(1) if named else str(folder)) from None
        raise


class NamedCSVLogger(keras.callbacks.CSVLogger):
    """Keras' CSVLogger whose write errors name its file (a full disk's ``write`` error names none)."""

    def on_epoch_end(self, epoch, logs=None):
        with naming_path(self.filename):
            super().on_epoch_end(epoch, logs)


class AtomicBackupAndRestore(keras.callbacks.BackupAndRestore):
    """Keras' BackupAndRestore, with each backup complete or absent.

    Keras writes ``latest.weights.h5`` in place, so a run killed while it writes (the paper profile's fused backup
    is ~7 GB, weights and Adam moments) leaves a truncated file that the next run cannot load. Here the weights
    go to ``latest.partial.weights.h5`` and are renamed over the old backup, then the epoch is written (atomically
    too). A run killed between the two renames resumes from the newer weights with the older epoch count and
    trains that epoch once more. A backup that still cannot be read (written by an older version of the kit) is
    an error naming it, rather than Keras' bare HDF5 message. The free space is checked before the weights are
    written (:func:`save_weights_atomically`).

    The backup is the epoch's commit: it comes last in the callback list, after the best checkpoint and the
    history row, so a run stopped before it resumes from the epoch before and redoes the rest the same way.
    """

    def _save_model(self):
        os.makedirs(self.backup_dir, exist_ok=True)
        epoch = self._current_epoch
        save_weights_atomically(
            self.model, self._weights_path, what=f"the backup of epoch {epoch}", hint=resume_hint(epoch - 1)
        )
        metadata = {"epoch": epoch, "batch": self._last_batch_seen}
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
    """Keras' ModelCheckpoint for one ``*.weights.h5`` file, written beside it and renamed into place
    (:func:`save_weights_atomically`, free space checked first), so the best weights so far survive a run killed
    or stopped by a full disk while it writes the next best."""

    def __init__(self, filepath: str | os.PathLike, **kwargs):
        self.final_path = Path(filepath)
        super().__init__(str(filepath), save_weights_only=True, **kwargs)

    def _save_model(self, epoch, batch, logs):
        if self._should_save_model(epoch, batch, logs, str(self.final_path)):
            save_weights_atomically(
                self.model, self.final_path, what=f"the best weights (epoch {epoch + 1})", hint=resume_hint(epoch)
            )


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
