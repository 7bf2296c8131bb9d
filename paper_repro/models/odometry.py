"""The odometry networks: per-step encoders, a stacked pose LSTM and a dense head giving the relative pose.

One class, :class:`OdometryModel`, covers every variant in :data:`MODALITIES`:

- ``rgb``, ``depth``, ``imu``: one encoder, its own pose LSTM (the paper trains these first);
- ``fused``: the paper's model, the RGB, depth and IMU features "concatenated ... as a long vector to a pose
  LSTM", its encoders initialised from the trained single-modality models
  (:func:`initialize_from_pretrained`);
- ``rgbd``: the same without the IMU, for the ablation.

Inputs are a dict keyed by input name (the input layers have those names), over a window of ``T`` steps
(frame pairs); ``T`` is ``None`` in the graph, so any window length runs:

- ``"rgb"``: ``(batch, T, H, W, 6)`` float32, frames t and t+1 stacked on channels, values 0..255. The model
  subtracts the training set's per-channel mean, held as a non-trainable weight (saved with the model).
- ``"depth"``: ``(batch, T, H, W, 2)`` float32, metres clipped to [0, depth_clip_m], 0 = no measurement.
- ``"imu"``: ``(batch, T, S, 6)`` float32, ``[ax ay az gx gy gz]`` in m/s^2 and rad/s, the S samples between
  the two frames; standardised inside the model with non-trainable per-channel mean and std.

Output: ``(batch, T, 6)`` float32 (whatever the dtype policy), the relative pose of each step, named
``"pose"``: the same 6-vector as :func:`paper_repro.geometry.pose_to_vector`.

Per step: encoder -> feature reduction (``flatten``: conv6's 10x7x1024 map as 71,680 values, as DeepVO does;
``avgpool``: global average pooling to the channel count) -> concatenation of the modalities -> dropout ->
stacked LSTM (``pose_lstm_1`` ...) -> dropout -> ``Dense(6)`` -> de-standardisation.

The network is described once, by :class:`~paper_repro.models.spec.NetworkSpec` and the stages of its
:meth:`~paper_repro.models.spec.NetworkSpec.graph`; this module builds the Keras layers of each stage, and
:mod:`paper_repro.models.inference` computes the same stages from the same names.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import keras

from paper_repro.config.schema import FEATURE_REDUCTIONS, RGBD_FUSIONS
from paper_repro.errors import ModelError
from paper_repro.imu.windows import imu_samples_per_step
from paper_repro.modalities import MODALITIES, MODALITY_INPUTS, network_inputs
from paper_repro.models.base import PaperModel, resolve_dtype
from paper_repro.models.encoders import DepthEncoder, IMUEncoder, RGBDEncoder, RGBEncoder
from paper_repro.models.layers import ChannelNormalization, FoldTime, UnfoldTime
from paper_repro.models.spec import (
    DEPTH_CHANNELS,
    ENCODER_NAMES,
    IMU_CHANNELS,
    POSE_SIZE,
    RGB_CHANNELS,
    STATISTICS_NAMES,
    ConvBranch,
    IMUBranch,
    NetworkGraph,
    NetworkSpec,
    PoseStage,
)
from paper_repro.models.transfer import initialize_from_pretrained, initialize_pose_from, set_input_statistics

# Arguments of networks saved before issue 41 removed their variants, with the one value each may still hold (the
# paper's network): such a saved network loads as it is (OdometryModel.from_config).
REMOVED_ARGUMENTS: dict[str, Any] = {
    "rgb_input": "frames",
    "motion_prior": "none",
    "prior_solver": None,
    "prior_gyro_gate_deg": 0.0,
}

__all__ = [
    "DEPTH_CHANNELS",
    "ENCODER_NAMES",
    "FEATURE_REDUCTIONS",
    "IMU_CHANNELS",
    "MODALITIES",
    "MODALITY_INPUTS",
    "POSE_SIZE",
    "RGBD_FUSIONS",
    "RGB_CHANNELS",
    "STATISTICS_NAMES",
    "NetworkSpec",
    "OdometryModel",
    "build_model",
    "imu_samples_per_step",
    "initialize_from_pretrained",
    "initialize_pose_from",
    "set_input_statistics",
    "with_dtype_policy",
]

_ENCODER_CLASSES = {"rgb": RGBEncoder, "depth": DepthEncoder, "rgbd": RGBDEncoder}
_SPEC_FIELDS = tuple(f.name for f in dataclasses.fields(NetworkSpec))


def _image_inputs(graph: NetworkGraph, inputs: dict) -> dict[str, keras.KerasTensor]:
    """Adds each image input to ``inputs``; returns it prepared for its CNN (the RGB mean subtracted)."""
    frames = {}
    for image in graph.images:
        x = inputs[image.name] = keras.Input(shape=(None, *graph.step_shape(image.name)), name=image.name)
        if image.mean is not None:  # the paper: "subtracting the mean RGB values of the training set"
            x = ChannelNormalization(3, groups=image.mean_groups, standardize=False, name=image.mean)(x)
        frames[image.name] = x
    return frames


def _conv_branch(branch: ConvBranch, frames: dict, inputs: dict, dtype_policy: str) -> keras.KerasTensor:
    """``(batch, T, F)`` features of one CNN branch: its inputs stacked, the encoder per step, the reduction."""
    stack = []
    for key in branch.stack:
        x = frames[key]
        if branch.scale_of(key) is not None:
            x = keras.layers.Rescaling(branch.scale_of(key), name=f"{key}_scale", dtype="float32")(x)
        stack.append(x)
    x = stack[0]
    if len(stack) > 1:
        x = keras.layers.Concatenate(name=f"{branch.key}_stack", dtype="float32")(stack)
    encoder = _ENCODER_CLASSES[branch.key](
        list(branch.layers),
        image_height=branch.image_height,
        image_width=branch.image_width,
        batch_norm=branch.batch_norm,
        input_channels=branch.input_channels,
        dtype=dtype_policy,
        name=branch.encoder,
    )
    y = encoder(FoldTime(name=f"{branch.key}_fold_time")(x))
    if branch.reduction == "flatten":
        y = keras.layers.Flatten(name=f"{branch.key}_flatten", dtype=dtype_policy)(y)
    else:
        y = keras.layers.GlobalAveragePooling2D(name=f"{branch.key}_avgpool", dtype=dtype_policy)(y)
    return UnfoldTime(name=f"{branch.key}_unfold_time")([y, inputs[branch.reference]])


def _imu_branch(imu: IMUBranch, graph: NetworkGraph, inputs: dict, dtype_policy: str) -> keras.KerasTensor:
    x = inputs[imu.name] = keras.Input(shape=(None, *graph.step_shape(imu.name)), name=imu.name)
    x = ChannelNormalization(IMU_CHANNELS, name=imu.normalization)(x)
    encoder = IMUEncoder(
        units=imu.units, num_layers=imu.layers, imu_samples=imu.samples, dtype=dtype_policy, name=imu.encoder
    )
    y = encoder(FoldTime(name=f"{imu.name}_fold_time")(x))
    return UnfoldTime(name=f"{imu.name}_unfold_time")([y, inputs[imu.name]])


def _pose_stage(pose: PoseStage, features: list, dtype_policy: str) -> keras.KerasTensor:
    x = features[0]
    if len(features) > 1:  # the paper: "concatenated all of features as a long vector to a pose LSTM"
        x = keras.layers.Concatenate(name="feature_concat", dtype=dtype_policy)(features)
    x = keras.layers.Dropout(pose.dropout, name="feature_dropout", dtype=dtype_policy)(x)
    for units, name in zip(pose.units, pose.lstm_names, strict=True):
        x = keras.layers.LSTM(units, return_sequences=True, name=name, dtype=dtype_policy)(x)
    x = keras.layers.Dropout(pose.dropout, name="pose_dropout", dtype=dtype_policy)(x)
    # float32 head: the pose and the loss stay in full precision under mixed policies. The head predicts
    # the motion standardised by the training set's per-component mean and std, and the last layer
    # ("pose") maps it back to metres and radians: translations of 1-3 cm per 10 Hz step and rotations of
    # a few hundredths of a radian then start at the right scale instead of a random one.
    x = keras.layers.Dense(pose.size, name=pose.head, dtype="float32")(x)
    return ChannelNormalization(pose.size, inverse=True, name=pose.statistics)(x)


def build_graph(graph: NetworkGraph, dtype_policy: str) -> tuple[dict[str, keras.KerasTensor], keras.KerasTensor]:
    """The Keras inputs and the pose output of ``graph``'s stages, every layer under ``dtype_policy`` but the
    input statistics and the pose head (float32)."""
    inputs: dict[str, keras.KerasTensor] = {}
    frames = _image_inputs(graph, inputs)
    features = [_conv_branch(branch, frames, inputs, dtype_policy) for branch in graph.convs]
    if graph.imu is not None:
        features.append(_imu_branch(graph.imu, graph, inputs, dtype_policy))
    return inputs, _pose_stage(graph.pose, features, dtype_policy)


@keras.saving.register_keras_serializable(package="paper_repro")
class OdometryModel(PaperModel):
    """Encoders per step, a stacked pose LSTM, and a dense head: relative pose per step (see the module doc).

    Args:
        modality: one of :data:`MODALITIES`; picks the inputs and encoders.
        rgb_layers, depth_layers: the CNN layer lists (``{name, kernel, stride, channels}``); each is used
            only when the modality has that input, but always validated and kept in the config.
        batch_norm: batch normalisation after every convolution.
        feature_reduction: "flatten" or "avgpool", applied to each CNN's last map.
        imu_lstm_units, imu_lstm_layers: the IMU encoder.
        pose_lstm_units, pose_lstm_layers: the stacked pose LSTM (return sequences).
        dropout: rate on the features entering the pose LSTM and on its output, in [0, 1).
        image_height, image_width: frame size in pixels.
        imu_samples: IMU samples per step (the paper: 10).
        rgbd_fusion: where a model with RGB and depth joins them: "late" (the paper: an RGB CNN and a depth CNN,
            their conv6 features concatenated) or "early" (a deviation: one :class:`RGBDEncoder` over the RGB
            frames and the depth maps stacked on channels, with ``rgb_layers``).
        early_depth_scale: "early" only: depth enters beside the mean-subtracted RGB levels as metres x this.
        spec: the arguments above as one :class:`~paper_repro.models.spec.NetworkSpec` (then give none of
            them); the model is built from ``spec.graph()``.
        dtype: Keras' standard argument, a policy name or ``DTypePolicy`` ("float32", "mixed_bfloat16" or
            "mixed_float16"; None: Keras' global policy) for every layer; the input statistics and the pose head
            stay float32.
    """

    def __init__(
        self,
        *,
        spec: NetworkSpec | None = None,
        dtype: str | keras.DTypePolicy | None = None,
        name: str | None = None,
        **kwargs,
    ):
        arguments = {k: kwargs.pop(k) for k in _SPEC_FIELDS if k in kwargs}
        if spec is None:
            spec = NetworkSpec(**arguments)
        elif arguments:
            raise ModelError(f"give either spec or its arguments. Received: spec and {', '.join(arguments)}")
        dtype_policy = resolve_dtype(dtype)
        graph = spec.graph()
        inputs, pose = build_graph(graph, dtype_policy)
        super().__init__(inputs=inputs, outputs=pose, name=name or f"{spec.modality}_odometry", **kwargs)
        # Functional.__init__ ignores dtype=; the model's own policy is what makes compile() wrap the optimizer
        # in a LossScaleOptimizer under mixed_float16.
        self.dtype_policy = dtype_policy
        self.spec = spec
        self.network_graph = graph  # what InferenceNetwork computes
        for key, value in spec.arguments().items():  # model.modality, model.image_height ...
            setattr(self, key, value)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The keys of the input dict this model reads, e.g. ``("rgb", "depth", "imu")`` for ``fused``."""
        return network_inputs(self.modality)

    @classmethod
    def from_config(cls, config: dict):
        """The network of ``config``; one saved before issue 41 may still name a removed variant's argument
        (:data:`REMOVED_ARGUMENTS`), at the value that left it off (any other is refused: that network is gone)."""
        config = dict(config)
        for key, neutral in REMOVED_ARGUMENTS.items():
            value = config.pop(key, neutral)
            if value != neutral:
                raise ModelError(
                    f"{config.get('name', 'this network')} was saved with {key}={value!r}, a network variant removed "
                    f"in issue 41 (the learned networks read no classical input; the variant is in git history). "
                    f"Received: {key}={value!r}; expected {neutral!r} or none"
                )
        return super().from_config(config)

    def get_config(self) -> dict:
        config = super().get_config()
        config.update(self.spec.arguments())
        config["dtype"] = resolve_dtype(self.dtype_policy)
        return config


def with_dtype_policy(model: OdometryModel, dtype_policy: str) -> OdometryModel:
    """The same network with the same weights under another dtype policy (a bf16 inference path, say).

    Variables stay float32 under every policy, so the weights copy over exactly; only the computation changes.
    """
    config = model.get_config()
    config["dtype"] = dtype_policy
    clone = OdometryModel.from_config(config)
    clone.set_weights(model.get_weights())
    return clone


def build_model(
    model_cfg: Any,
    *,
    image_height: int,
    image_width: int,
    imu_samples: int,
    modality: str,
) -> keras.Model:
    """The :class:`OdometryModel` of ``modality`` from the ``[model]`` config section.

    ``model_cfg`` is a :class:`paper_repro.config.ModelConfig`; the image size comes from ``[data]`` and
    ``imu_samples`` from :func:`imu_samples_per_step`. Raises :class:`ModelError` with a "Received: ..." message on
    an unknown modality or an inconsistent config.
    """
    spec = NetworkSpec.from_config(
        model_cfg, image_height=image_height, image_width=image_width, imu_samples=imu_samples, modality=modality
    )
    return OdometryModel(spec=spec, dtype=model_cfg.dtype_policy)
