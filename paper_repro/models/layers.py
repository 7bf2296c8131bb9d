"""Small layers the odometry models are assembled from: folding time into the batch, input statistics.

The encoders run once per time step. Rather than ``keras.layers.TimeDistributed`` (a Python loop over a
static time axis, or ``vectorized_map`` over a dynamic one, with batch-normalisation statistics taken per
step), the window is folded into the batch, ``(batch, T, ...) -> (batch * T, ...)``, the encoder runs once
on every frame pair, and the features are unfolded back to ``(batch, T, features)``. ``T`` may be ``None``.
"""

from __future__ import annotations

import keras
from keras import ops


@keras.saving.register_keras_serializable(package="paper_repro")
class FoldTime(keras.layers.Layer):
    """``(batch, T, *rest) -> (batch * T, *rest)``; ``rest`` must be static. Keeps the input's dtype."""

    def __init__(self, **kwargs):
        kwargs.setdefault("autocast", False)  # a reshape: never cast (a float32 image would be copied)
        super().__init__(**kwargs)

    def call(self, inputs):
        rest = tuple(inputs.shape[2:])
        if any(d is None for d in rest):
            raise ValueError(f"FoldTime needs static dimensions after the time axis. Received: shape={inputs.shape}")
        return ops.reshape(inputs, (-1, *rest))

    def compute_output_spec(self, inputs):
        batch, steps = inputs.shape[0], inputs.shape[1]
        merged = batch * steps if batch is not None and steps is not None else None
        return keras.KerasTensor((merged, *inputs.shape[2:]), dtype=inputs.dtype)


@keras.saving.register_keras_serializable(package="paper_repro")
class UnfoldTime(keras.layers.Layer):
    """``[(batch * T, *rest), reference (batch, T, ...)] -> (batch, T, *rest)``; batch and T from ``reference``."""

    def __init__(self, **kwargs):
        kwargs.setdefault("autocast", False)
        super().__init__(**kwargs)

    def call(self, inputs):
        folded, reference = inputs
        shape = ops.shape(reference)
        return ops.reshape(folded, (shape[0], shape[1], *folded.shape[1:]))

    def compute_output_spec(self, inputs):
        folded, reference = inputs
        return keras.KerasTensor((reference.shape[0], reference.shape[1], *folded.shape[1:]), dtype=folded.dtype)


@keras.saving.register_keras_serializable(package="paper_repro")
class ChannelNormalization(keras.layers.Layer):
    """``(x - mean) / std`` per channel, with the statistics held as non-trainable weights (saved with the model).

    The last axis holds ``groups`` consecutive blocks of ``channels`` values (two stacked RGB frames:
    ``channels=3, groups=2``); each block uses the same ``(channels,)`` statistics. With ``standardize=False``
    only the mean is held and subtracted (the paper's RGB preprocessing). With ``inverse=True`` the layer
    undoes a standardisation, ``x * std + mean`` (the pose head: the network predicts standardised motion).
    The statistics start as mean 0, std 1 (the identity) until
    :func:`paper_repro.models.set_input_statistics` sets them from training data.
    Computes in float32 whatever the model's policy, so 0..255 pixel values keep their precision.
    """

    def __init__(self, channels: int, groups: int = 1, standardize: bool = True, inverse: bool = False, **kwargs):
        kwargs["dtype"] = "float32"
        super().__init__(**kwargs)
        if not isinstance(channels, int) or channels < 1 or not isinstance(groups, int) or groups < 1:
            raise ValueError(
                f"channels and groups must be positive integers. Received: channels={channels!r}, groups={groups!r}"
            )
        self.channels = channels
        self.groups = groups
        self.standardize = bool(standardize)
        self.inverse = bool(inverse)

    def build(self, input_shape):
        if input_shape[-1] != self.channels * self.groups:
            raise ValueError(
                f"{self.name} expects {self.groups} x {self.channels} = {self.channels * self.groups} channels on the "
                f"last axis. Received: input_shape={tuple(input_shape)}"
            )
        self.mean = self.add_weight(name="mean", shape=(self.channels,), initializer="zeros", trainable=False)
        if self.standardize:
            self.std = self.add_weight(name="std", shape=(self.channels,), initializer="ones", trainable=False)

    def call(self, inputs):
        if self.inverse:  # standardised -> physical units: x * std + mean
            out = inputs * ops.tile(self.std, (self.groups,)) if self.standardize else inputs
            return out + ops.tile(self.mean, (self.groups,))
        out = inputs - ops.tile(self.mean, (self.groups,))
        if self.standardize:
            out = out / ops.tile(self.std, (self.groups,))
        return out

    def compute_output_shape(self, input_shape):
        return input_shape

    def get_config(self):
        config = super().get_config()
        config.pop("dtype", None)  # always float32, set by the constructor
        config.update(
            {"channels": self.channels, "groups": self.groups, "standardize": self.standardize, "inverse": self.inverse}
        )
        return config
