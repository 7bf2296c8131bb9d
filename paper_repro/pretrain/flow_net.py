"""A FlowNetS-style flow network around the kit's own encoder, to pretrain it (the paper's Table I is FlowNetS's
encoder; DeepVO starts its CNN from FlowNetS trained on FlyingChairs).

:func:`build_flow_network` takes an :class:`~paper_repro.models.encoders.RGBEncoder` or
:class:`~paper_repro.models.encoders.DepthEncoder` (built as the odometry networks build it, so its weights load
into theirs by name) and adds FlowNetS's refinement: from the last map, at each finer resolution of the
encoder down to ``output_stride``, a flow prediction (3x3 convolution to ``(u, v)``), an up-convolution of the
features (4x4, stride 2, ReLU), the prediction upsampled, and the encoder's map of that resolution, concatenated.
Outputs: one ``(batch, H / s, W / s, 2)`` flow per stride ``s``, coarse to fine, in pixels of the input size.
"""

from __future__ import annotations

import keras
from keras import ops

from paper_repro.errors import ModelError
from paper_repro.models.encoders import ConvEncoder


def encoder_levels(encoder: ConvEncoder) -> list[tuple[int, str]]:
    """``(stride, layer name)`` of the last layer at each resolution of the encoder, fine to coarse; each name is
    that layer's activation (ReLU), or its own output for the last layer (no ReLU after conv6)."""
    levels: dict[int, str] = {}
    stride = 1
    specs = encoder.conv_layers
    for i, spec in enumerate(specs):
        stride *= spec["stride"]
        last = i == len(specs) - 1
        if last:
            levels[stride] = f"{spec['name']}_bn" if encoder.batch_norm else spec["name"]
        else:
            levels[stride] = f"{spec['name']}_relu"
    return sorted(levels.items())


@keras.saving.register_keras_serializable(package="paper_repro")
class MaskedEPE(keras.losses.Loss):
    """Mean end-point error (pixels) over the valid cells of each sample: y_true ``(..., 3)`` ``[u, v, valid]``,
    y_pred ``(..., 2)``. A sample without a valid cell counts 0."""

    def __init__(self, name: str = "masked_epe", **kwargs):
        super().__init__(name=name, **kwargs)

    def call(self, y_true, y_pred):
        y_true = ops.cast(y_true, "float32")
        y_pred = ops.cast(y_pred, "float32")
        valid = y_true[..., 2]
        error = ops.sqrt(ops.sum(ops.square(y_true[..., :2] - y_pred), axis=-1) + 1e-8)
        axes = tuple(range(1, len(valid.shape)))
        return ops.sum(error * valid, axis=axes) / ops.maximum(ops.sum(valid, axis=axes), 1.0)


def build_flow_network(encoder: ConvEncoder, *, decoder_channels: int, output_stride: int) -> keras.Model:
    """The flow network of ``encoder`` (see the module doc); outputs named ``flow<s>`` for each stride ``s``."""
    levels = encoder_levels(encoder)
    strides = [s for s, _ in levels]
    if output_stride not in strides or output_stride == strides[-1]:
        raise ModelError(
            f"output_stride must be one of the encoder's finer strides {strides[:-1]}. "
            f"Received: output_stride={output_stride}"
        )
    if isinstance(decoder_channels, bool) or not isinstance(decoder_channels, int) or decoder_channels < 1:
        raise ModelError(f"decoder_channels must be a positive integer. Received: {decoder_channels!r}")
    features = keras.Model(
        encoder.inputs, [encoder.get_layer(name).output for _, name in levels], name=f"{encoder.name}_levels"
    )
    inputs = keras.Input(shape=(encoder.image_height, encoder.image_width, encoder.input_channels), name="frames")
    maps = dict(zip(strides, features(inputs), strict=True))
    coarse_to_fine = [s for s in reversed(strides) if s >= output_stride]
    x = maps[coarse_to_fine[0]]
    outputs = []
    for i, stride in enumerate(coarse_to_fine):
        flow = keras.layers.Conv2D(2, 3, padding="same", name=f"predict_flow{stride}", dtype="float32")(x)
        outputs.append(keras.layers.Identity(name=f"flow{stride}")(flow))
        if i == len(coarse_to_fine) - 1:
            break
        finer = coarse_to_fine[i + 1]
        factor = stride // finer
        up = keras.layers.Conv2DTranspose(
            decoder_channels, 2 * factor, strides=factor, padding="same", name=f"upconv{finer}"
        )(x)
        up = keras.layers.ReLU(name=f"upconv{finer}_relu")(up)
        up_flow = keras.layers.UpSampling2D(factor, interpolation="bilinear", name=f"upflow{finer}")(flow)
        x = keras.layers.Concatenate(name=f"concat{finer}")([maps[finer], up, up_flow])
    return keras.Model(inputs, outputs, name=f"{encoder.name}_flow")


def flow_output_strides(encoder: ConvEncoder, output_stride: int) -> list[int]:
    """The strides of :func:`build_flow_network`'s outputs, coarse to fine."""
    return [s for s, _ in reversed(encoder_levels(encoder)) if s >= output_stride]
