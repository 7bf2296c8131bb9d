"""The Keras objects of training: the pose loss and the callback that reseeds dropout every epoch.

Defined and registered once, at import (``paper_repro>PoseLoss`` in saved models). This module imports Keras,
so :mod:`paper_repro.train` imports it only where it trains, and importing ``train`` alone never loads
TensorFlow.
"""

from __future__ import annotations

import keras
import numpy as np
from keras import ops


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
