"""Inference with a trained odometry network's weights cast once: streaming and windowed modes.

:class:`InferenceNetwork` reads the weights of a trained :class:`~paper_repro.models.OdometryModel` once and
keeps them as its own variables in one dtype, ``"bfloat16"`` or ``"float32"`` (the same weights in full
precision, for accuracy checks). Nothing is cast per call: Keras' ``mixed_bfloat16`` policy keeps float32
variables and casts every one of them to bfloat16 on every call (2.4 GB read per frame pair for the paper's
fused network), while here each call reads the bfloat16 weights alone (1.2 GB).

What is computed is the Keras model's function at inference (dropout off), layer for layer:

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
- :meth:`InferenceNetwork.step`: one frame pair ``(B, ...)`` and the pose LSTM's state (``h, c`` of each
  layer) -> the pair's pose ``(B, 6)`` and the new state. :class:`StreamingOdometry` carries the state from
  pair to pair. Stepping through ``T`` pairs from :meth:`InferenceNetwork.initial_state` gives the windowed
  (and Keras) output of those ``T`` pairs; what a stream over a whole sequence equals depends on where the
  state is reset (:class:`StreamingOdometry`). :meth:`InferenceNetwork.pipelined_step_function` is the same
  step split in two halves (the encoders, :meth:`~InferenceNetwork.pending_function`; the pose LSTM and head,
  :meth:`~InferenceNetwork.pending_pose_function`) and run one pair apart in one call: pair ``t``'s encoders
  beside pair ``t - 1``'s pose LSTM, so the memory-bound projection can overlap the convolutions
  (``StreamingOdometry(pipelined=True)``, one frame of latency).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import tensorflow as tf

from paper_repro.errors import ModelError
from paper_repro.models.inference_weights import ConvWeights, LSTMWeights, WeightStore, float32_value
from paper_repro.models.odometry import (
    DEPTH_CHANNELS,
    ENCODER_NAMES,
    IMU_CHANNELS,
    POSE_SIZE,
    RGB_CHANNELS,
    STATISTICS_NAMES,
    OdometryModel,
)

INFERENCE_DTYPES: tuple[str, ...] = ("float32", "bfloat16")
# How the LSTM weights are stored: "ab" (F, 4U) as Keras holds them, "ba" (4U, F) multiplied with transpose_b.
# "auto": "ba". On this kit's 2-core AMX Xeon (make bench, results/bench-xeon-amx.json), the (1, F) @ (F, N)
# product of the paper's fused network read its weights at 31 GB/s in "ba" and 12 GB/s in "ab" in bfloat16,
# 28 and 21 GB/s in float32; the fused network ran faster in "ba" in every dtype and mode (streaming bf16 12.2
# against 6.3 pairs/s, windowed float32 4.85 against 4.29). The bench measures both (its choice says which).
WEIGHT_LAYOUTS: tuple[str, ...] = ("auto", "ab", "ba")

__all__ = ["INFERENCE_DTYPES", "WEIGHT_LAYOUTS", "InferenceNetwork", "StreamingOdometry"]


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
        self.image_height, self.image_width = model.image_height, model.image_width
        self.imu_samples = model.imu_samples
        self.feature_reduction = model.feature_reduction
        self.source_name = model.name
        weights = WeightStore(self.compute_dtype, self.weight_layout)
        self._variables = weights.variables  # the store appends to this list

        self._rgb_mean = None
        if "rgb" in self.input_names:
            self._rgb_mean = weights.keep(float32_value(model.get_layer(STATISTICS_NAMES["rgb"]).mean), "rgb_mean")
        self._convs: dict[str, list[ConvWeights]] = {}  # per encoder: "rgb", "depth", or "rgbd" (early fusion)
        images: list[str] = [key for key in ("rgb", "depth") if key in self.input_names]
        self._early_depth_scale = None
        if model.rgbd_fusion == "early" and len(images) == 2:
            images, self._early_depth_scale = ["rgbd"], model.early_depth_scale
        for key in images:
            self._convs[key] = weights.conv_stack(model.get_layer(ENCODER_NAMES[key]), key)
        self._imu_lstm: list[LSTMWeights] = []
        if "imu" in self.input_names:
            stats = model.get_layer(STATISTICS_NAMES["imu"])
            self._imu_mean = weights.keep(float32_value(stats.mean), "imu_mean")
            self._imu_std = weights.keep(float32_value(stats.std), "imu_std")
            encoder = model.get_layer(ENCODER_NAMES["imu"])
            self._imu_lstm = [
                weights.lstm(encoder.get_layer(f"lstm_{i + 1}"), f"imu_lstm_{i + 1}") for i in range(encoder.num_layers)
            ]
        self._pose_lstm = [
            weights.lstm(model.get_layer(f"pose_lstm_{i + 1}"), f"pose_lstm_{i + 1}")
            for i in range(model.pose_lstm_layers)
        ]
        head = model.get_layer("pose_head")
        self._head_kernel = weights.keep(float32_value(head.kernel), "pose_head_kernel")
        self._head_bias = weights.keep(float32_value(head.bias), "pose_head_bias")
        pose = model.get_layer(STATISTICS_NAMES["pose"])
        self._pose_mean = weights.keep(float32_value(pose.mean), "pose_mean")
        self._pose_std = weights.keep(float32_value(pose.std), "pose_std")
        n_features = sum(self._feature_sizes().values())
        if self._pose_lstm[0].inputs != n_features:
            raise ModelError(
                f"{model.name}: pose_lstm_1 takes {self._pose_lstm[0].inputs} features, the encoders give {n_features}"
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

    def _map_size(self, key: str) -> tuple[int, int, int]:
        h, w = self.image_height, self.image_width
        for conv in self._convs[key]:
            h, w = -(-h // conv.stride), -(-w // conv.stride)
        return h, w, int(self._convs[key][-1].kernel.shape[-1])

    def _feature_sizes(self) -> dict[str, int]:
        sizes = {}
        for key in self._convs:
            h, w, c = self._map_size(key)
            sizes[key] = h * w * c if self.feature_reduction == "flatten" else c
        if self._imu_lstm:
            sizes["imu"] = self._imu_lstm[-1].units
        return sizes

    def macs_per_pair(self) -> int:
        """Multiply-accumulates per frame pair (convolutions, LSTMs, head), as ``bench.model_macs_per_pair``."""
        macs = 0
        for convs in self._convs.values():
            h, w = self.image_height, self.image_width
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
        if key == "imu":
            return (self.imu_samples, IMU_CHANNELS)
        return (self.image_height, self.image_width, RGB_CHANNELS if key == "rgb" else DEPTH_CHANNELS)

    def _features(self, inputs: Mapping[str, tf.Tensor]) -> tf.Tensor:
        """``(N, ...)`` per-pair inputs -> ``(N, F)`` features in the compute dtype (the pose LSTM's input)."""
        cdt = self.compute_dtype
        parts = []
        frames: dict[str, tf.Tensor] = {}
        for key in ("rgb", "depth"):
            if key not in self.input_names:
                continue
            x = inputs[key]
            if key == "rgb":
                x = x - tf.tile(self._rgb_mean, (2,))
            frames[key] = x
        if self._early_depth_scale is not None:
            frames = {"rgbd": tf.concat([frames["rgb"], frames["depth"] * self._early_depth_scale], axis=-1)}
        for key, convs in self._convs.items():
            x = tf.cast(frames[key], cdt)
            for conv in convs:
                x = tf.nn.conv2d(x, conv.kernel, strides=conv.stride, padding="SAME")
                x = tf.nn.bias_add(x, conv.bias)
                if conv.relu:
                    x = tf.nn.relu(x)
            if self.feature_reduction == "flatten":
                x = tf.reshape(x, (-1, int(np.prod(x.shape[1:]))))
            else:
                x = tf.cast(tf.reduce_mean(tf.cast(x, tf.float32), axis=(1, 2)), cdt)
            parts.append(x)
        if self._imu_lstm:
            x = tf.cast((inputs["imu"] - self._imu_mean) / self._imu_std, cdt)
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
        return tf.reshape(pose, (batch, steps, POSE_SIZE)), tuple(new_state)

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


class StreamingOdometry:
    """One frame pair per call, the pose LSTM state carried from the previous pair (what a robot at 10 Hz runs).

    Args:
        network: an :class:`InferenceNetwork`.
        batch_size: independent streams run together (1 for a robot).
        reset_every: reset the state to zeros every ``reset_every`` pairs; ``None`` carries it for ever.
        pipelined: run pair ``t``'s encoders and pair ``t - 1``'s pose LSTM in one call
            (:meth:`InferenceNetwork.pipelined_step_function`). A call then returns the pose of the pair before
            (``None`` on the first call after :meth:`flush`), one frame later (100 ms at 10 Hz); :meth:`flush`
            returns the last one. The poses are those of the plain stream.

    What a stream equals:

    - the first ``T`` poses after a reset are exactly :meth:`InferenceNetwork.windowed` (and the Keras model)
      on those ``T`` pairs;
    - with ``reset_every = train.window`` a stream over a segment equals :func:`paper_repro.predict.predict`'s
      windows on every pair except the segment's last, partial window (prediction moves that window back to
      end on the segment's last pair and runs it again from zeros; a live stream cannot know where the segment
      ends). :func:`paper_repro.predict.stream_relative` replays prediction's windows exactly, state reset at
      each window's first pair;
    - with ``reset_every = None`` the state runs on over the whole sequence: a different function from the one
      the network was trained on (windows of ``train.window`` pairs from a zero state).
    """

    def __init__(
        self,
        network: InferenceNetwork,
        *,
        batch_size: int = 1,
        reset_every: int | None = None,
        pipelined: bool = False,
    ):
        if reset_every is not None and (isinstance(reset_every, bool) or not isinstance(reset_every, int)):
            raise ModelError(f"reset_every must be a positive integer or None. Received: {reset_every!r}")
        if reset_every is not None and reset_every < 1:
            raise ModelError(f"reset_every must be a positive integer or None. Received: {reset_every!r}")
        self.network = network
        self.batch_size = batch_size
        self.reset_every = reset_every
        self.pipelined = bool(pipelined)
        self._pending: tuple[tuple[tf.Tensor, ...], bool] | None = None  # pipelined: a pair's input, fresh start
        self.state = network.initial_state(batch_size)
        self.pairs_since_reset = 0
        self._fresh = True

    def reset(self) -> None:
        """Start the next pair from the zero state (a new segment). A pair still pending (pipelined) keeps the
        state of the segment it belongs to."""
        self._fresh = True

    def _starts_fresh(self) -> bool:
        """Whether the pair now arriving starts from the zero state (a reset, or ``reset_every`` pairs since one)."""
        if self.reset_every is not None and self.pairs_since_reset == self.reset_every:
            self._fresh = True
        fresh, self._fresh = self._fresh, False
        self.pairs_since_reset = 1 if fresh else self.pairs_since_reset + 1
        return fresh

    def _state_for(self, fresh: bool) -> tuple[tf.Tensor, ...]:
        return self.network.initial_state(self.batch_size) if fresh else self.state

    def __call__(self, pair: Mapping[str, Any]) -> np.ndarray | None:
        """The pose ``(B, 6)`` of one frame pair ``{name: (B, ...)}`` (pipelined: of the pair before, or
        ``None`` when there is none); the state moves on one pair."""
        fresh = self._starts_fresh()
        if not self.pipelined:
            pose, self.state = self.network.step(pair, self._state_for(fresh))
            return pose.numpy()
        if self._pending is None:
            self._pending = (self.network.pending(pair), fresh)
            return None
        pending, pending_fresh = self._pending
        pose, next_pending, self.state = self.network.pipelined_step(pair, pending, self._state_for(pending_fresh))
        self._pending = (next_pending, fresh)
        return pose.numpy()

    def flush(self) -> np.ndarray | None:
        """Pipelined: the pose of the pair still pending (``None`` if there is none, and always when not
        pipelined, where no pair waits)."""
        if self._pending is None:
            return None
        pending, fresh = self._pending
        pose, self.state = self.network.pending_pose(pending, self._state_for(fresh))
        self._pending = None
        return pose.numpy()
