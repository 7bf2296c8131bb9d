"""The paper's per-step encoders: the RGB CNN (Table I), the depth CNN, and the IMU LSTM.

Each encoder sees one frame pair (one step) and returns its feature:

- :class:`RGBEncoder`: two consecutive RGB frames stacked on channels, ``(H, W, 6)`` (frame t then t+1),
  already mean-subtracted, -> the last convolution's map ``(H / s, W / s, C)`` where ``s`` is the product
  of the strides. The paper profile is Table I: 640x448x6 -> 10x7x1024 after conv6.
- :class:`DepthEncoder`: the two depth maps, ``(H, W, 2)``, metres in [0, depth_clip_m] -> the same size of
  map. The paper says only "6 layers"; the kit takes Table I without the stride-1 layers (REPRODUCE.md,
  section 2, "Design choices").
- :class:`IMUEncoder`: the ``S`` IMU samples between the two frames, ``(S, 6)`` ``[ax ay az gx gy gz]``
  (standardised) -> the last LSTM layer's final hidden state ``(units,)``.

Convolutions use "same" zero padding (paper), optional batch normalisation after each convolution, and a
ReLU after every layer except the last (paper: "all of them are followed by a ReLU except Conv6"). Layer
names are the paper's (``conv3_1``) and weights are created under the encoder's name scope, so weight paths
read ``rgb_encoder/conv3_1/kernel``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import keras

from paper_repro.errors import ModelError
from paper_repro.models.base import PaperModel, check_positive_int, resolve_dtype
from paper_repro.models.spec import conv_layer_specs, conv_steps, imu_lstm_names, total_stride

__all__ = ["ConvEncoder", "DepthEncoder", "IMUEncoder", "RGBDEncoder", "RGBEncoder", "conv_layer_specs"]


class ConvEncoder(PaperModel):
    """A plain CNN over one stacked frame pair; the base of :class:`RGBEncoder` and :class:`DepthEncoder`.

    Args:
        conv_layers: the layers in order, each ``{name, kernel, stride, channels}`` (or a ConvLayerConfig).
        image_height, image_width: input size in pixels; both must be divisible by the product of the strides
            so that every feature size is exact (the paper: 640x448, "dividable by 64").
        batch_norm: batch normalisation after each convolution (the convolutions then have no bias).
        input_channels: channels of the input; None: the class's (6 stacked RGB frames, 2 depth maps, 8 both).
        dtype: Keras' standard argument, a policy name or ``DTypePolicy`` ("float32", "mixed_bfloat16" or
            "mixed_float16"; None: Keras' global policy), given to every layer.

    Input ``(batch, image_height, image_width, input_channels)``, output
    ``(batch, image_height / s, image_width / s, last channels)`` in the policy's compute dtype.
    """

    input_channels: int = 0  # set by subclasses
    config_key: str = ""  # the config key of the layer list, for messages
    default_name: str = ""

    def __init__(
        self,
        conv_layers: Sequence[Any],
        *,
        image_height: int,
        image_width: int,
        batch_norm: bool,
        input_channels: int | None = None,
        dtype: str | keras.DTypePolicy | None = None,
        name: str | None = None,
        **kwargs,
    ):
        specs = conv_layer_specs(conv_layers, self.config_key)
        channels = type(self).input_channels if input_channels is None else input_channels
        check_positive_int(channels, "input_channels")
        check_positive_int(image_height, "image_height")
        check_positive_int(image_width, "image_width")
        dtype_policy = resolve_dtype(dtype)
        if not isinstance(batch_norm, bool):
            raise ModelError(f"batch_norm must be true or false. Received: batch_norm={batch_norm!r}")
        stride = total_stride(specs)
        if image_height % stride or image_width % stride:
            raise ModelError(
                f"image_height and image_width must be divisible by {stride}, the product of the strides of "
                f"{self.config_key}, so that every feature size is exact (the paper uses 640x448, divisible by 64). "
                f"Received: image_height={image_height}, image_width={image_width}"
            )
        name = name or self.default_name

        inputs = keras.Input(shape=(image_height, image_width, channels), name="frames")
        x = inputs
        with keras.name_scope(name):
            for step in conv_steps(specs, batch_norm):
                x = keras.layers.Conv2D(
                    step.channels,
                    step.kernel,
                    strides=step.stride,
                    padding="same",
                    use_bias=step.batch_norm is None,
                    name=step.name,
                    dtype=dtype_policy,
                )(x)
                if step.batch_norm is not None:
                    x = keras.layers.BatchNormalization(name=step.batch_norm, dtype=dtype_policy)(x)
                if step.relu is not None:  # the paper: ReLU after every layer except the last (Conv6)
                    x = keras.layers.ReLU(name=step.relu, dtype=dtype_policy)(x)
        super().__init__(inputs=inputs, outputs=x, name=name, **kwargs)
        self.dtype_policy = dtype_policy  # Functional.__init__ ignores dtype=

        self.conv_layers = specs
        self.input_channels = channels
        self.image_height = image_height
        self.image_width = image_width
        self.batch_norm = batch_norm

    @property
    def total_stride(self) -> int:
        return total_stride(self.conv_layers)

    def get_config(self) -> dict:
        config = super().get_config()
        config.update(
            {
                "conv_layers": [dict(s) for s in self.conv_layers],
                "image_height": self.image_height,
                "image_width": self.image_width,
                "batch_norm": self.batch_norm,
                "input_channels": self.input_channels,
                "dtype": resolve_dtype(self.dtype_policy),
            }
        )
        return config


@keras.saving.register_keras_serializable(package="paper_repro")
class RGBEncoder(ConvEncoder):
    """Table I: the CNN on two consecutive mean-subtracted RGB frames stacked on channels, ``(H, W, 6)``."""

    input_channels = 6
    config_key = "model.rgb_layers"
    default_name = "rgb_encoder"


@keras.saving.register_keras_serializable(package="paper_repro")
class DepthEncoder(ConvEncoder):
    """The depth CNN on two consecutive depth maps stacked on channels, ``(H, W, 2)``, metres."""

    input_channels = 2
    config_key = "model.depth_layers"
    default_name = "depth_encoder"


@keras.saving.register_keras_serializable(package="paper_repro")
class RGBDEncoder(ConvEncoder):
    """Early RGB-D fusion (a deviation, ``model.rgbd_fusion = "early"``): one CNN of Table I's pattern on the
    two RGB frames and the two depth maps stacked on channels, ``(H, W, 8)``, so that its first layers can pair
    each pixel's image motion with its depth. The paper fuses the RGB and depth CNNs only after conv6."""

    input_channels = 8
    config_key = "model.rgb_layers"
    default_name = "rgbd_encoder"


@keras.saving.register_keras_serializable(package="paper_repro")
class IMUEncoder(PaperModel):
    """A stacked LSTM over the IMU samples of one frame interval.

    Args:
        units: hidden units of every LSTM layer.
        num_layers: stacked LSTM layers (``lstm_1`` ... ``lstm_n``).
        imu_samples: samples per frame interval (the paper: 100 Hz IMU / 10 Hz frames = 10).
        dtype: as for the CNNs.

    Input ``(batch, imu_samples, 6)`` standardised ``[ax ay az gx gy gz]``; output ``(batch, units)``, the last
    layer's hidden state after the last sample.
    """

    def __init__(
        self,
        *,
        units: int,
        num_layers: int,
        imu_samples: int,
        dtype: str | keras.DTypePolicy | None = None,
        name: str = "imu_encoder",
        **kwargs,
    ):
        check_positive_int(units, "imu_lstm_units")
        check_positive_int(num_layers, "imu_lstm_layers")
        check_positive_int(imu_samples, "imu_samples")
        dtype_policy = resolve_dtype(dtype)

        inputs = keras.Input(shape=(imu_samples, 6), name="samples")
        x = inputs
        with keras.name_scope(name):
            for i, lstm_name in enumerate(imu_lstm_names(num_layers)):
                x = keras.layers.LSTM(units, return_sequences=i < num_layers - 1, name=lstm_name, dtype=dtype_policy)(x)
        super().__init__(inputs=inputs, outputs=x, name=name, **kwargs)
        self.dtype_policy = dtype_policy

        self.units = units
        self.num_layers = num_layers
        self.imu_samples = imu_samples

    def get_config(self) -> dict:
        config = super().get_config()
        config.update(
            {
                "units": self.units,
                "num_layers": self.num_layers,
                "imu_samples": self.imu_samples,
                "dtype": resolve_dtype(self.dtype_policy),
            }
        )
        return config
