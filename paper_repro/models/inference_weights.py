"""The weights of an :class:`~paper_repro.models.inference.InferenceNetwork`, read once from the Keras model.

Each weight becomes one non-trainable variable in its final dtype and layout: convolutions with batch
normalisation folded into kernel and bias, LSTM kernels (optionally transposed, the ``"ba"`` layout), biases
and statistics in float32. A large weight is cast in row blocks so no second full-size copy is made.
"""

from __future__ import annotations

import dataclasses

import tensorflow as tf

from paper_repro.errors import ModelError
from paper_repro.models.spec import ConvBranch

# Above this many elements a weight is cast to the inference dtype in row blocks, so the paper's 574 M-weight
# LSTM kernel never needs a second float32 copy (2.3 GB) while it is cast.
_CAST_BLOCK_ELEMENTS = 1 << 24


@dataclasses.dataclass(frozen=True)
class ConvWeights:
    """One convolution of an encoder, batch normalisation folded in."""

    kernel: tf.Variable  # (k, k, c_in, c_out), batch normalisation folded in
    bias: tf.Variable  # (c_out,)
    stride: int
    relu: bool


@dataclasses.dataclass(frozen=True)
class LSTMWeights:
    """One LSTM layer: kernels in the compute dtype, bias in float32."""

    kernel: tf.Variable  # (F, 4U) in the "ab" layout, (4U, F) in "ba"; compute dtype
    recurrent_kernel: tf.Variable  # (U, 4U) or (4U, U); compute dtype
    bias: tf.Variable  # (4U,), float32
    inputs: int  # F
    units: int  # U


def float32_value(variable) -> tf.Tensor:
    """A Keras variable's value as a float32 tensor (no numpy copy)."""
    return tf.convert_to_tensor(variable.value if hasattr(variable, "value") else variable, dtype=tf.float32)


def check_lstm(layer) -> None:
    """Raise :class:`ModelError` unless ``layer`` is an LSTM the inference path computes (Keras' defaults)."""
    cell = getattr(layer, "cell", layer)
    activation = getattr(cell.activation, "__name__", "")
    recurrent = getattr(cell.recurrent_activation, "__name__", "")
    if activation != "tanh" or recurrent != "sigmoid" or not cell.use_bias:
        raise ModelError(
            f"{layer.name}: the inference path computes an LSTM with tanh, sigmoid and a bias (Keras' defaults). "
            f"Received: activation={activation!r}, recurrent_activation={recurrent!r}, use_bias={cell.use_bias}"
        )


class WeightStore:
    """The variables of one inference network, made in order from the Keras model's weights.

    Args:
        compute_dtype: the dtype of every convolution and matrix-product weight.
        weight_layout: ``"ab"`` or ``"ba"``, how the LSTM kernels are stored.
    """

    def __init__(self, compute_dtype: tf.DType, weight_layout: str):
        self.compute_dtype = compute_dtype
        self.weight_layout = weight_layout
        self.variables: list[tf.Variable] = []

    def keep(
        self, value: tf.Tensor, name: str, dtype: tf.DType = tf.float32, *, transpose: bool = False
    ) -> tf.Variable:
        """A variable holding ``value`` cast to ``dtype`` (and transposed); a large weight is cast in row blocks,
        so no full-size float32 copy of it is made while it is cast or transposed."""
        value = tf.convert_to_tensor(value)
        large = value.shape.rank == 2 and value.shape.num_elements() > _CAST_BLOCK_ELEMENTS
        if large and (value.dtype != dtype or transpose):
            shape = value.shape[::-1] if transpose else value.shape
            filled = tf.Variable(tf.zeros(shape, dtype), trainable=False)
            rows = max(1, _CAST_BLOCK_ELEMENTS // int(value.shape[1]))
            for start in range(0, value.shape[0], rows):
                block = tf.cast(value[start : start + rows], dtype)
                if transpose:
                    filled[:, start : start + rows].assign(tf.transpose(block))
                else:
                    filled[start : start + rows].assign(block)
            # Keep a fresh copy: a variable filled by slice assignments is read ~3.5x slower by the matrix-vector
            # product (the paper's 574 M-weight kernel in bfloat16, "ba": 142 against 37 ms per call, 8 against
            # 31 GB/s, on the 2-core AMX Xeon; REPRODUCE.md section 8). It costs one transient copy in the target
            # dtype, never a float32 copy of a bfloat16 weight.
            variable = tf.Variable(tf.identity(filled), trainable=False, name=name)
            del filled
        else:
            value = tf.cast(value, dtype)
            variable = tf.Variable(tf.transpose(value) if transpose else value, trainable=False, name=name)
        self.variables.append(variable)
        return variable

    def conv_stack(self, encoder, branch: ConvBranch) -> list[ConvWeights]:
        """The convolutions of ``branch`` (a :class:`~paper_repro.models.spec.ConvBranch`) read from its Keras
        ``encoder``, batch normalisation folded in."""
        layers = []
        for step in branch.steps:
            conv = encoder.get_layer(step.name)
            kernel = float32_value(conv.kernel)
            bias = float32_value(conv.bias) if conv.use_bias else tf.zeros(kernel.shape[-1])
            if step.batch_norm is not None:  # inference batch norm: x * gamma / sqrt(var + eps) + (beta - mean * ...)
                bn = encoder.get_layer(step.batch_norm)
                inv = tf.math.rsqrt(float32_value(bn.moving_variance) + bn.epsilon)
                if bn.scale:
                    inv = inv * float32_value(bn.gamma)
                shift = float32_value(bn.beta) if bn.center else tf.zeros_like(inv)
                kernel = kernel * inv
                bias = (bias - float32_value(bn.moving_mean)) * inv + shift
            name = f"{branch.key}_{step.name}"
            layers.append(
                ConvWeights(
                    kernel=self.keep(kernel, f"{name}_kernel", self.compute_dtype),
                    bias=self.keep(bias, f"{name}_bias", self.compute_dtype),
                    stride=step.stride,
                    relu=step.relu is not None,
                )
            )
        return layers

    def lstm(self, layer, name: str) -> LSTMWeights:
        check_lstm(layer)
        cell = layer.cell
        ba = self.weight_layout == "ba"
        return LSTMWeights(
            kernel=self.keep(float32_value(cell.kernel), f"{name}_kernel", self.compute_dtype, transpose=ba),
            recurrent_kernel=self.keep(
                float32_value(cell.recurrent_kernel), f"{name}_recurrent_kernel", self.compute_dtype, transpose=ba
            ),
            bias=self.keep(float32_value(cell.bias), f"{name}_bias"),
            inputs=int(cell.kernel.shape[0]),
            units=int(cell.units),
        )
