"""Inference with a trained odometry network's weights cast once: streaming and windowed modes.

:class:`InferenceNetwork` reads the weights of a trained :class:`~paper_repro.models.OdometryModel` once and
keeps them as its own variables in one dtype, ``"bfloat16"`` or ``"float32"`` (the same weights in full
precision, for accuracy checks). Nothing is cast per call: Keras' ``mixed_bfloat16`` policy keeps float32
variables and casts every one of them to bfloat16 on every call (2.4 GB read per frame pair for the paper's
fused network), while here each call reads the bfloat16 weights alone (1.2 GB).

What is computed is the Keras model's function at inference (dropout off), stage for stage of the model's own
:class:`~paper_repro.models.spec.NetworkGraph` (the stages the Keras model was built from), its weights read by
the graph's layer names:

- convolutions with batch normalisation folded into their kernel and bias (float32 arithmetic, then cast), so
  one convolution and one bias add per layer; "same" padding; ReLU after every layer but the last;
- the feature reduction (flatten or average pooling), the IMU encoder's LSTM, the concatenation;
- the stacked pose LSTM. For a window of ``T`` pairs, the input projection of every layer is computed for the
  whole window as one matrix product, ``(B * T, F) @ (F, 4U)``, so each input weight is read once per window;
  then the small recurrent part ``h @ (U, 4U)`` step by step. (Keras' LSTM on a CPU multiplies the input by
  the kernel step by step, reading the 143,488 x 4,000 kernel of the paper's fused network ``T`` times.)
  The LSTM weights may be stored transposed, ``(4U, F)`` (``weight_layout``, :data:`WEIGHT_LAYOUTS`): the
  same products with oneDNN reading the weights in the other order.
- the pose head and the de-standardisation, in float32.

In ``bfloat16`` the matrix products and convolutions take bfloat16 operands (oneDNN accumulates in float32
and rounds the result); the LSTM gates, the cell and hidden state, the LSTM biases, the pose head and the
input / output statistics stay float32. In ``float32`` the result equals the Keras model's to float32
rounding (tests/test_inference.py: rtol 1e-5, atol 1e-6).

Two modes, each a ``tf.function`` with a fixed input signature (batch ``None``):

- :meth:`InferenceNetwork.windowed`: inputs ``(B, T, ...)`` as the Keras model takes them, the LSTM state
  starting from zeros as in the Keras model; output ``(B, T, 6)``. ``network(inputs, training=False)`` is
  the same call, so :func:`paper_repro.predict.predict_relative` runs it in place of the Keras model.
  One traced function per window length.
- :meth:`InferenceNetwork.step`: one frame pair ``(B, ...)`` and the pose LSTM's state (``h, c`` of each layer) -> the
  pair's pose ``(B, 6)`` and the new state. :class:`~paper_repro.models.streaming.StreamingOdometry` carries the state
  from pair to pair. Stepping through ``T`` pairs from :meth:`InferenceNetwork.initial_state` gives the windowed (and
  Keras) output of those ``T`` pairs; what a stream over a whole sequence equals depends on where the state is reset
  (:class:`StreamingOdometry`). :meth:`InferenceNetwork.pipelined_step_function` is the same step split in two halves
  (the encoders, :meth:`~InferenceNetwork.pending_function`; the pose LSTM and head,
  :meth:`~InferenceNetwork.pending_pose_function`) and run one pair apart in one call: pair ``t``'s encoders beside
  pair ``t - 1``'s pose LSTM, so the memory-bound projection can overlap the convolutions
  (``StreamingOdometry(pipelined=True)``, one frame of latency).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import tensorflow as tf

from paper_repro.errors import ModelError
from paper_repro.models.inference_weights import ConvWeights, LSTMWeights, WeightStore, float32_value
from paper_repro.models.odometry import OdometryModel
from paper_repro.models.spec import NetworkGraph

INFERENCE_DTYPES: tuple[str, ...] = ("float32", "bfloat16")
# How the LSTM weights are stored: "ab" (F, 4U) as Keras holds them, "ba" (4U, F) multiplied with transpose_b.
# "auto": "ba". On this kit's 2-core AMX Xeon (make bench, results/bench-xeon-amx.json), the (1, F) @ (F, N)
# product of the paper's fused network read its weights at 31 GB/s in "ba" and 12 GB/s in "ab" in bfloat16,
# 28 and 21 GB/s in float32; the fused network ran faster in "ba" in every dtype and mode (streaming bf16 12.2
# against 6.3 pairs/s, windowed float32 4.85 against 4.29). The bench measures both (its choice says which).
WEIGHT_LAYOUTS: tuple[str, ...] = ("auto", "ab", "ba")

__all__ = ["INFERENCE_DTYPES", "WEIGHT_LAYOUTS", "InferenceNetwork"]


class InferenceNetwork:
    """A trained odometry network's inference function with its weights held once in ``dtype``.

    Args:
        model: a :class:`~paper_repro.models.OdometryModel` (any dtype policy: its variables are float32).
            Its weights are read once, here; the network keeps no reference to the model, so the model (and
            its float32 weights) can be dropped.
        dtype: ``"bfloat16"`` or ``"float32"`` (:data:`INFERENCE_DTYPES`), the dtype of every convolution and
            matrix-product weight.
        jit_compile: compile the traced functions with XLA.
        weight_layout: how the LSTM weights are stored (:data:`WEIGHT_LAYOUTS`); the same products either way.

    See the module docstring for what is computed and the two modes.
    """

    def __init__(self, model, dtype: str = "bfloat16", *, jit_compile: bool = False, weight_layout: str = "auto"):
        if not isinstance(model, OdometryModel):
            raise ModelError(f"expected a paper_repro OdometryModel. Received: {type(model).__name__}")
        if dtype not in INFERENCE_DTYPES:
            raise ModelError(f"dtype must be one of {', '.join(INFERENCE_DTYPES)}. Received: dtype={dtype!r}")
        if weight_layout not in WEIGHT_LAYOUTS:
            raise ModelError(
                f"weight_layout must be one of {', '.join(WEIGHT_LAYOUTS)}. Received: weight_layout={weight_layout!r}"
            )
        self.dtype = dtype
        self.weight_layout = "ba" if weight_layout == "auto" else weight_layout
        self.compute_dtype = tf.as_dtype(dtype)
        self.jit_compile = bool(jit_compile)
        self.modality = model.modality
        self.input_names = tuple(model.input_names)
        self.graph: NetworkGraph = model.network_graph  # the stages computed, the Keras model's own
        self.image_height, self.image_width = model.image_height, model.image_width
        self.imu_samples = model.imu_samples
        self.feature_reduction = model.feature_reduction
        self.source_name = model.name
        weights = WeightStore(self.compute_dtype, self.weight_layout)
        self._variables = weights.variables  # the store appends to this list
        self._read_weights(model, weights)
        n_features = sum(self.graph.feature_sizes().values())
        if self._pose_lstm[0].inputs != n_features:
            raise ModelError(
                f"{model.name}: {self.graph.pose.lstm_names[0]} takes {self._pose_lstm[0].inputs} features, the "
                f"encoders give {n_features}"
            )
        self._windowed_fns: dict[int, Any] = {}
        self._step_fns: dict[tuple[str, int], Any] = {}  # (kind, batch) -> traced streaming function

    def set_jit_compile(self, jit_compile: bool) -> None:
        """Trace the functions again, with XLA (``True``) or as plain graphs, on their next call."""
        self.jit_compile = bool(jit_compile)
        self._windowed_fns.clear()
        self._step_fns.clear()

    # ----------------------------------------------------------------------------------------------------
    # Weights (made by paper_repro.models.inference_weights.WeightStore) and state

    def _read_weights(self, model: OdometryModel, weights: WeightStore) -> None:
        """Each stage's weights, read from the Keras layers the graph names, in the graph's order."""
        graph = self.graph
        self._means: dict[str, tf.Variable] = {}  # per image input with its mean subtracted ("rgb")
        for image in graph.images:
            if image.mean is not None:
                self._means[image.name] = weights.keep(float32_value(model.get_layer(image.mean).mean), image.mean_name)
        self._convs: list[list[ConvWeights]] = [  # per branch: "rgb", "depth", or "rgbd" (early fusion)
            weights.conv_stack(model.get_layer(branch.encoder), branch) for branch in graph.convs
        ]
        self._imu_lstm: list[LSTMWeights] = []
        if graph.imu is not None:
            stats = model.get_layer(graph.imu.normalization)
            self._imu_mean = weights.keep(float32_value(stats.mean), f"{graph.imu.name}_mean")
            self._imu_std = weights.keep(float32_value(stats.std), f"{graph.imu.name}_std")
            encoder = model.get_layer(graph.imu.encoder)
            self._imu_lstm = [
                weights.lstm(encoder.get_layer(name), f"{graph.imu.name}_{name}") for name in graph.imu.lstm_names
            ]
        pose = graph.pose
        self._pose_lstm = [weights.lstm(model.get_layer(name), name) for name in pose.lstm_names]
        head = model.get_layer(pose.head)
        self._head_kernel = weights.keep(float32_value(head.kernel), f"{pose.head}_kernel")
        self._head_bias = weights.keep(float32_value(head.bias), f"{pose.head}_bias")
        statistics = model.get_layer(pose.statistics)
        self._pose_mean = weights.keep(float32_value(statistics.mean), f"{pose.statistics}_mean")
        self._pose_std = weights.keep(float32_value(statistics.std), f"{pose.statistics}_std")

    @property
    def variables(self) -> tuple[tf.Variable, ...]:
        """Every weight the network holds (and nothing else: it keeps no reference to the Keras model)."""
        return tuple(self._variables)

    def parameter_count(self) -> int:
        return int(sum(np.prod(v.shape) for v in self._variables))

    def weight_bytes(self) -> int:
        """Bytes of all weights, each read once per call of either mode."""
        return int(sum(np.prod(v.shape) * v.dtype.size for v in self._variables))

    @property
    def state_units(self) -> tuple[int, ...]:
        """The pose LSTM's units per layer; the state is ``(h_1, c_1, h_2, c_2, ...)``, each ``(B, units)``."""
        return tuple(lstm.units for lstm in self._pose_lstm)

    def initial_state(self, batch_size: int = 1) -> tuple[tf.Tensor, ...]:
        """The zero state the Keras model starts every window from: ``(h, c)`` of each pose LSTM layer, float32."""
        return tuple(tf.zeros((batch_size, u), tf.float32) for u in self.state_units for _ in range(2))

    # ----------------------------------------------------------------------------------------------------
    # Sizes and multiply-accumulates

    def macs_per_pair(self) -> int:
        """Multiply-accumulates per frame pair (convolutions, LSTMs, head), as ``bench.model_macs_per_pair``."""
        macs = 0
        for branch, convs in zip(self.graph.convs, self._convs, strict=True):
            h, w = branch.image_height, branch.image_width
            for conv in convs:
                h, w = -(-h // conv.stride), -(-w // conv.stride)
                kh, kw, c_in, c_out = conv.kernel.shape
                macs += h * w * c_out * kh * kw * c_in
        for lstm in self._imu_lstm:
            macs += self.imu_samples * 4 * lstm.units * (lstm.inputs + lstm.units)
        for lstm in self._pose_lstm:
            macs += 4 * lstm.units * (lstm.inputs + lstm.units)
        return int(macs + np.prod(self._head_kernel.shape))

    # ----------------------------------------------------------------------------------------------------
    # The computation (traced)

    def _input_shape(self, key: str) -> tuple[int, ...]:
        return self.graph.step_shape(key)

    def _features(self, inputs: Mapping[str, tf.Tensor]) -> tf.Tensor:
        """``(N, ...)`` per-pair inputs -> ``(N, F)`` features in the compute dtype (the pose LSTM's input)."""
        cdt = self.compute_dtype
        frames: dict[str, tf.Tensor] = {}
        for image in self.graph.images:
            x = inputs[image.name]
            if image.mean is not None:
                x = x - tf.tile(self._means[image.name], (image.mean_groups,))
            frames[image.name] = x
        parts = []
        for branch, convs in zip(self.graph.convs, self._convs, strict=True):
            stack = [frames[k] if branch.scale_of(k) is None else frames[k] * branch.scale_of(k) for k in branch.stack]
            x = tf.cast(stack[0] if len(stack) == 1 else tf.concat(stack, axis=-1), cdt)
            for conv in convs:
                x = tf.nn.conv2d(x, conv.kernel, strides=conv.stride, padding="SAME")
                x = tf.nn.bias_add(x, conv.bias)
                if conv.relu:
                    x = tf.nn.relu(x)
            if branch.reduction == "flatten":
                x = tf.reshape(x, (-1, int(np.prod(x.shape[1:]))))
            else:
                x = tf.cast(tf.reduce_mean(tf.cast(x, tf.float32), axis=(1, 2)), cdt)
            parts.append(x)
        if self.graph.imu is not None:
            x = tf.cast((inputs[self.graph.imu.name] - self._imu_mean) / self._imu_std, cdt)
            n = tf.shape(x)[0]
            for i, lstm in enumerate(self._imu_lstm):
                zeros = tf.zeros((n, lstm.units), tf.float32)
                hs, _, _ = self._lstm_layer(lstm, x, zeros, zeros)
                x = hs if i < len(self._imu_lstm) - 1 else hs[:, -1]
            parts.append(tf.cast(x, cdt))
        return parts[0] if len(parts) == 1 else tf.concat(parts, axis=-1)

    def _lstm_layer(self, lstm: LSTMWeights, x: tf.Tensor, h: tf.Tensor, c: tf.Tensor):
        """``x`` ``(B, T, F)`` (compute dtype, static T) -> hidden states ``(B, T, U)`` (compute dtype), h, c.

        The input projection of all T steps is one matrix product; the recurrent part runs step by step.
        """
        cdt = self.compute_dtype
        batch, steps, n_in = tf.shape(x)[0], x.shape[1], x.shape[2]
        ba = self.weight_layout == "ba"
        z_in = tf.matmul(tf.reshape(x, (-1, n_in)), lstm.kernel, transpose_b=ba)  # (B * T, 4U): each weight once
        z_in = tf.reshape(tf.cast(z_in, tf.float32) + lstm.bias, (batch, steps, 4 * lstm.units))
        outputs = []
        for t in range(steps):
            z = z_in[:, t] + tf.cast(tf.matmul(tf.cast(h, cdt), lstm.recurrent_kernel, transpose_b=ba), tf.float32)
            zi, zf, zc, zo = tf.split(z, 4, axis=1)
            c = tf.sigmoid(zf) * c + tf.sigmoid(zi) * tf.tanh(zc)
            h = tf.sigmoid(zo) * tf.tanh(c)
            outputs.append(h)
        return tf.cast(tf.stack(outputs, axis=1), cdt), h, c

    def _forward(self, inputs: Mapping[str, tf.Tensor], state: tuple[tf.Tensor, ...]):
        """``(B, T, ...)`` inputs (static T) and the pose LSTM state -> poses ``(B, T, 6)`` and the new state."""
        first = inputs[self.input_names[0]]
        batch, steps = tf.shape(first)[0], first.shape[1]
        folded = {k: tf.reshape(inputs[k], (-1, *self._input_shape(k))) for k in self.input_names}
        x = self._features(folded)
        return self._poses(tf.reshape(x, (batch, steps, x.shape[-1])), state)

    def _poses(self, x: tf.Tensor, state: tuple[tf.Tensor, ...]):
        """Features ``(B, T, F)`` (compute dtype) and the pose LSTM state -> poses ``(B, T, 6)`` and the new state:
        the stacked pose LSTM and the head."""
        batch, steps = tf.shape(x)[0], x.shape[1]
        new_state = []
        for i, lstm in enumerate(self._pose_lstm):
            x, h, c = self._lstm_layer(lstm, x, state[2 * i], state[2 * i + 1])
            new_state += [h, c]
        hidden = tf.reshape(tf.cast(x, tf.float32), (-1, self._pose_lstm[-1].units))
        pose = (tf.matmul(hidden, self._head_kernel) + self._head_bias) * self._pose_std + self._pose_mean
        return tf.reshape(pose, (batch, steps, self.graph.pose.size)), tuple(new_state)

    def _pending(self, pair: Mapping[str, tf.Tensor]) -> tuple[tf.Tensor, ...]:
        """One frame pair ``{name: (B, ...)}`` -> what its pose LSTM step needs: ``(features,)``, ``(B, F)`` in the
        compute dtype."""
        return (self._features(pair),)

    def _pending_pose(self, pending: tuple[tf.Tensor, ...], state: tuple[tf.Tensor, ...]):
        """:meth:`_pending`'s output and the state -> the pair's pose ``(B, 6)`` and the new state."""
        poses, new_state = self._poses(pending[0][:, None], state)
        return poses[:, 0], new_state

    # ----------------------------------------------------------------------------------------------------
    # The two modes

    def _spec(self, key: str, *lead: int | None, batch: int | None = None) -> tf.TensorSpec:
        return tf.TensorSpec((batch, *lead, *self._input_shape(key)), tf.float32, name=key)

    def windowed_function(self, steps: int):
        """The traced windowed function for windows of ``steps`` pairs: ``{name: (B, steps, ...)} -> (B, steps, 6)``."""
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ModelError(f"steps must be a positive integer. Received: steps={steps!r}")
        if steps not in self._windowed_fns:
            signature = [{k: self._spec(k, steps) for k in self.input_names}]

            def windowed(inputs):
                batch = tf.shape(inputs[self.input_names[0]])[0]
                zero = tuple(tf.zeros((batch, u), tf.float32) for u in self.state_units for _ in range(2))
                return self._forward(inputs, zero)[0]

            self._windowed_fns[steps] = tf.function(windowed, input_signature=signature, jit_compile=self.jit_compile)
        return self._windowed_fns[steps]

    def step_function(self, batch: int = 1):
        """The traced streaming step for ``batch`` streams: ``({name: (batch, ...)}, state) -> (pose (batch, 6),
        state)``. One traced function per batch size, with every shape static: on the 2-core AMX Xeon the
        paper's fused network steps ~8 % faster than with the batch left open (REPRODUCE.md section 8)."""

        def step(pair, state):
            poses, new_state = self._forward({k: v[:, None] for k, v in pair.items()}, state)
            return poses[:, 0], new_state

        return self._traced("step", batch, step, ("pair", "state"))

    def pipelined_step_function(self, batch: int = 1):
        """The traced pipelined streaming step: ``(pair t, pending t-1, state) -> (pose of pair t-1, pending t,
        state)``, where pending is what :meth:`pending_function` gives. The encoders of pair ``t`` and the pose
        LSTM of pair ``t - 1`` do not depend on each other, so TensorFlow's executor may run them at once: the
        memory-bound LSTM input projection beside the compute-bound convolutions. The poses are the step's
        (the same operations on the same values), each one call later."""

        def pipelined(pair, pending, state):
            pose, new_state = self._pending_pose(pending, state)
            return pose, self._pending(pair), new_state

        return self._traced("pipelined", batch, pipelined, ("pair", "pending", "state"))

    def pending_function(self, batch: int = 1):
        """The traced first half of a step: ``{name: (batch, ...)} -> pending`` (the pair's features)."""
        return self._traced("pending", batch, self._pending, ("pair",))

    def pending_pose_function(self, batch: int = 1):
        """The traced second half of a step: ``(pending, state) -> (pose (batch, 6), state)``."""
        return self._traced("pending_pose", batch, self._pending_pose, ("pending", "state"))

    def _traced(self, kind: str, batch: int, fn, arguments: tuple[str, ...]):
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ModelError(f"batch must be a positive integer. Received: batch={batch!r}")
        if (kind, batch) not in self._step_fns:
            specs = {
                "pair": {k: self._spec(k, batch=batch) for k in self.input_names},
                "pending": self._pending_spec(batch),
                "state": tuple(tf.TensorSpec((batch, u), tf.float32) for u in self.state_units for _ in range(2)),
            }
            signature = [specs[name] for name in arguments]
            self._step_fns[kind, batch] = tf.function(fn, input_signature=signature, jit_compile=self.jit_compile)
        return self._step_fns[kind, batch]

    def _pending_spec(self, batch: int) -> tuple[tf.TensorSpec, ...]:
        return (tf.TensorSpec((batch, self._pose_lstm[0].inputs), self.compute_dtype),)

    def _as_inputs(self, inputs: Mapping[str, Any]) -> dict[str, tf.Tensor]:
        missing = [k for k in self.input_names if k not in inputs]
        if missing:
            raise ModelError(f"the {self.modality} network needs the inputs {', '.join(missing)}")
        return {k: tf.convert_to_tensor(inputs[k], dtype=tf.float32) for k in self.input_names}

    def windowed(self, inputs: Mapping[str, Any]) -> tf.Tensor:
        """Poses ``(B, T, 6)`` float32 of windows ``{name: (B, T, ...)}``, the state starting from zeros.

        The Keras model's function (to float32 rounding in ``float32``).
        """
        inputs = self._as_inputs(inputs)
        return self.windowed_function(int(inputs[self.input_names[0]].shape[1]))(inputs)

    def __call__(self, inputs: Mapping[str, Any], training: bool = False) -> tf.Tensor:
        """:meth:`windowed`, called like the Keras model (``training`` must be false: inference only)."""
        if training:
            raise ModelError("an InferenceNetwork computes inference only; call it with training=False")
        return self.windowed(inputs)

    def step(self, pair: Mapping[str, Any], state: tuple[tf.Tensor, ...]) -> tuple[tf.Tensor, tuple]:
        """One frame pair ``{name: (B, ...)}`` and the state -> its pose ``(B, 6)`` and the next state."""
        inputs = self._as_inputs(pair)
        return self.step_function(int(inputs[self.input_names[0]].shape[0]))(inputs, tuple(state))

    def pending(self, pair: Mapping[str, Any]) -> tuple[tf.Tensor, ...]:
        """One frame pair ``{name: (B, ...)}`` -> its pending pose-LSTM input (:meth:`pending_function`)."""
        inputs = self._as_inputs(pair)
        return self.pending_function(int(inputs[self.input_names[0]].shape[0]))(inputs)

    def pending_pose(self, pending: tuple[tf.Tensor, ...], state: tuple[tf.Tensor, ...]) -> tuple[tf.Tensor, tuple]:
        """A pending pair and the state -> its pose ``(B, 6)`` and the next state (:meth:`pending_pose_function`)."""
        return self.pending_pose_function(int(pending[0].shape[0]))(tuple(pending), tuple(state))

    def pipelined_step(self, pair: Mapping[str, Any], pending: tuple[tf.Tensor, ...], state: tuple[tf.Tensor, ...]):
        """Pair ``t``, pair ``t - 1`` pending and the state -> pair ``t - 1``'s pose, pair ``t`` pending, the next
        state (:meth:`pipelined_step_function`)."""
        inputs = self._as_inputs(pair)
        fn = self.pipelined_step_function(int(inputs[self.input_names[0]].shape[0]))
        return fn(inputs, tuple(pending), tuple(state))
