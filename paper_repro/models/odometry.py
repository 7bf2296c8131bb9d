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
stacked LSTM (``pose_lstm_1`` ...) -> dropout -> ``Dense(6)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import keras
import numpy as np

from paper_repro.config.schema import FEATURE_REDUCTIONS, RGBD_FUSIONS
from paper_repro.errors import ModelError
from paper_repro.imu.windows import imu_samples_per_step
from paper_repro.modalities import MODALITIES, MODALITY_INPUTS, network_inputs
from paper_repro.models.base import PaperModel, check_positive_int, resolve_dtype
from paper_repro.models.encoders import DepthEncoder, IMUEncoder, RGBDEncoder, RGBEncoder, conv_layer_specs
from paper_repro.models.layers import ChannelNormalization, FoldTime, UnfoldTime

# model.feature_reduction and model.rgbd_fusion: the choices are the config schema's Literal types (one list each)
RGB_CHANNELS = 6  # two RGB frames stacked
DEPTH_CHANNELS = 2  # two depth maps stacked
POSE_SIZE = 6  # [tx ty tz r1 r2 r3]
IMU_CHANNELS = 6  # [ax ay az gx gy gz]

# Layer names in the odometry model, used by set_input_statistics and initialize_from_pretrained.
ENCODER_NAMES: dict[str, str] = {
    "rgb": "rgb_encoder",
    "depth": "depth_encoder",
    "rgbd": "rgbd_encoder",  # model.rgbd_fusion = "early": one CNN on RGB and depth together
    "imu": "imu_encoder",
}
STATISTICS_NAMES: dict[str, str] = {
    "rgb": "rgb_normalization",
    "imu": "imu_normalization",
    "pose": "pose",
}
# Arguments of networks saved before issue 41 removed their variants, with the one value each may still hold (the
# paper's network): such a saved network loads as it is (OdometryModel.from_config).
REMOVED_ARGUMENTS: dict[str, Any] = {
    "rgb_input": "frames",
    "motion_prior": "none",
    "prior_solver": None,
    "prior_gyro_gate_deg": 0.0,
}

__all__ = [
    "FEATURE_REDUCTIONS",
    "MODALITIES",
    "MODALITY_INPUTS",
    "OdometryModel",
    "build_model",
    "imu_samples_per_step",
    "initialize_from_pretrained",
    "set_input_statistics",
]


def _check_modality(modality: str) -> str:
    if modality not in MODALITIES:
        raise ModelError(f"modality must be one of {', '.join(MODALITIES)}. Received: modality={modality!r}")
    return modality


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
        dtype: Keras' standard argument, a policy name or ``DTypePolicy`` ("float32", "mixed_bfloat16" or
            "mixed_float16"; None: Keras' global policy) for every layer; the input statistics and the pose head
            stay float32.
    """

    def __init__(
        self,
        *,
        modality: str,
        rgb_layers: Sequence[Any],
        depth_layers: Sequence[Any],
        batch_norm: bool,
        feature_reduction: str,
        imu_lstm_units: int,
        imu_lstm_layers: int,
        pose_lstm_units: int,
        pose_lstm_layers: int,
        dropout: float,
        image_height: int,
        image_width: int,
        imu_samples: int,
        rgbd_fusion: str = "late",
        early_depth_scale: float = 1.0,
        dtype: str | keras.DTypePolicy | None = None,
        name: str | None = None,
        **kwargs,
    ):
        _check_modality(modality)
        if rgbd_fusion not in RGBD_FUSIONS:
            raise ModelError(
                f"rgbd_fusion must be one of {', '.join(RGBD_FUSIONS)}. Received: rgbd_fusion={rgbd_fusion!r}"
            )
        if (
            isinstance(early_depth_scale, bool)
            or not isinstance(early_depth_scale, int | float)
            or early_depth_scale <= 0
        ):
            raise ModelError(
                f"early_depth_scale must be a positive number. Received: early_depth_scale={early_depth_scale!r}"
            )
        rgb_layers = conv_layer_specs(rgb_layers, "model.rgb_layers")
        depth_layers = conv_layer_specs(depth_layers, "model.depth_layers")
        if feature_reduction not in FEATURE_REDUCTIONS:
            raise ModelError(
                f"feature_reduction must be one of {', '.join(FEATURE_REDUCTIONS)}. "
                f"Received: feature_reduction={feature_reduction!r}"
            )
        check_positive_int(pose_lstm_units, "pose_lstm_units")
        check_positive_int(pose_lstm_layers, "pose_lstm_layers")
        check_positive_int(imu_samples, "imu_samples")
        if isinstance(dropout, bool) or not isinstance(dropout, int | float) or not 0.0 <= dropout < 1.0:
            raise ModelError(f"dropout must be a number in [0, 1). Received: dropout={dropout!r}")
        dtype_policy = resolve_dtype(dtype)
        used = MODALITY_INPUTS[modality]
        name = name or f"{modality}_odometry"

        inputs: dict[str, keras.KerasTensor] = {}
        frames: dict[str, keras.KerasTensor] = {}  # each image input, prepared for its CNN
        channels_of = {"rgb": RGB_CHANNELS, "depth": DEPTH_CHANNELS}
        for key, channels in channels_of.items():
            if key not in used:
                continue
            x = inputs[key] = keras.Input(shape=(None, image_height, image_width, channels), name=key)
            # the paper: "subtracting the mean RGB values of the training set"
            if key == "rgb":
                x = ChannelNormalization(3, groups=2, standardize=False, name=STATISTICS_NAMES["rgb"])(x)
            frames[key] = x
        early = rgbd_fusion == "early" and len(frames) == 2
        if early:
            depth = keras.layers.Rescaling(early_depth_scale, name="depth_scale", dtype="float32")(frames["depth"])
            frames = {"rgbd": keras.layers.Concatenate(name="rgbd_stack", dtype="float32")([frames["rgb"], depth])}
        encoder_classes = {"rgb": RGBEncoder, "depth": DepthEncoder, "rgbd": RGBDEncoder}
        encoder_channels = {**channels_of, "rgbd": channels_of["rgb"] + channels_of["depth"]}
        features = []
        for key, x in frames.items():
            encoder = encoder_classes[key](
                depth_layers if key == "depth" else rgb_layers,
                image_height=image_height,
                image_width=image_width,
                batch_norm=batch_norm,
                input_channels=encoder_channels[key],
                dtype=dtype_policy,
                name=ENCODER_NAMES[key],
            )
            y = encoder(FoldTime(name=f"{key}_fold_time")(x))
            if feature_reduction == "flatten":
                y = keras.layers.Flatten(name=f"{key}_flatten", dtype=dtype_policy)(y)
            else:
                y = keras.layers.GlobalAveragePooling2D(name=f"{key}_avgpool", dtype=dtype_policy)(y)
            reference = inputs["rgb" if key == "rgbd" else key]  # for the batch and time sizes
            features.append(UnfoldTime(name=f"{key}_unfold_time")([y, reference]))
        if "imu" in used:
            x = inputs["imu"] = keras.Input(shape=(None, imu_samples, IMU_CHANNELS), name="imu")
            x = ChannelNormalization(IMU_CHANNELS, name=STATISTICS_NAMES["imu"])(x)
            encoder = IMUEncoder(
                units=imu_lstm_units,
                num_layers=imu_lstm_layers,
                imu_samples=imu_samples,
                dtype=dtype_policy,
                name=ENCODER_NAMES["imu"],
            )
            y = encoder(FoldTime(name="imu_fold_time")(x))
            features.append(UnfoldTime(name="imu_unfold_time")([y, inputs["imu"]]))

        x = features[0]
        if len(features) > 1:  # the paper: "concatenated all of features as a long vector to a pose LSTM"
            x = keras.layers.Concatenate(name="feature_concat", dtype=dtype_policy)(features)
        x = keras.layers.Dropout(dropout, name="feature_dropout", dtype=dtype_policy)(x)
        for i in range(pose_lstm_layers):
            x = keras.layers.LSTM(
                pose_lstm_units, return_sequences=True, name=f"pose_lstm_{i + 1}", dtype=dtype_policy
            )(x)
        x = keras.layers.Dropout(dropout, name="pose_dropout", dtype=dtype_policy)(x)
        # float32 head: the pose and the loss stay in full precision under mixed policies. The head predicts
        # the motion standardised by the training set's per-component mean and std, and the last layer
        # ("pose") maps it back to metres and radians: translations of 1-3 cm per 10 Hz step and rotations of
        # a few hundredths of a radian then start at the right scale instead of a random one.
        x = keras.layers.Dense(POSE_SIZE, name="pose_head", dtype="float32")(x)
        pose = ChannelNormalization(POSE_SIZE, inverse=True, name=STATISTICS_NAMES["pose"])(x)
        super().__init__(inputs=inputs, outputs=pose, name=name, **kwargs)
        # Functional.__init__ ignores dtype=; the model's own policy is what makes compile() wrap the optimizer
        # in a LossScaleOptimizer under mixed_float16.
        self.dtype_policy = dtype_policy

        self.modality = modality
        self.rgb_layers = rgb_layers
        self.depth_layers = depth_layers
        self.batch_norm = batch_norm
        self.feature_reduction = feature_reduction
        self.imu_lstm_units = imu_lstm_units
        self.imu_lstm_layers = imu_lstm_layers
        self.pose_lstm_units = pose_lstm_units
        self.pose_lstm_layers = pose_lstm_layers
        self.dropout = float(dropout)
        self.image_height = image_height
        self.image_width = image_width
        self.imu_samples = imu_samples
        self.rgbd_fusion = rgbd_fusion
        self.early_depth_scale = float(early_depth_scale)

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
        config.update(
            {
                "modality": self.modality,
                "rgb_layers": [dict(s) for s in self.rgb_layers],
                "depth_layers": [dict(s) for s in self.depth_layers],
                "batch_norm": self.batch_norm,
                "feature_reduction": self.feature_reduction,
                "imu_lstm_units": self.imu_lstm_units,
                "imu_lstm_layers": self.imu_lstm_layers,
                "pose_lstm_units": self.pose_lstm_units,
                "pose_lstm_layers": self.pose_lstm_layers,
                "dropout": self.dropout,
                "image_height": self.image_height,
                "image_width": self.image_width,
                "imu_samples": self.imu_samples,
                "rgbd_fusion": self.rgbd_fusion,
                "early_depth_scale": self.early_depth_scale,
                "dtype": resolve_dtype(self.dtype_policy),
            }
        )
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
    _check_modality(modality)
    return OdometryModel(
        modality=modality,
        rgb_layers=model_cfg.rgb_layers,
        depth_layers=model_cfg.depth_layers,
        batch_norm=model_cfg.batch_norm,
        feature_reduction=model_cfg.feature_reduction,
        imu_lstm_units=model_cfg.imu_lstm_units,
        imu_lstm_layers=model_cfg.imu_lstm_layers,
        pose_lstm_units=model_cfg.pose_lstm_units,
        pose_lstm_layers=model_cfg.pose_lstm_layers,
        dropout=model_cfg.dropout,
        image_height=image_height,
        image_width=image_width,
        imu_samples=imu_samples,
        rgbd_fusion=model_cfg.rgbd_fusion,
        early_depth_scale=model_cfg.early_depth_scale,
        dtype=model_cfg.dtype_policy,
    )


def _statistic(value: Any, name: str, shape: tuple[int, ...], positive: bool = False) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ModelError(f"{name} must be {shape} finite numbers. Received: {name} of shape {array.shape}: {value!r}")
    if positive and not np.all(array > 0):
        raise ModelError(f"{name} must be positive. Received: {name}={array.tolist()}")
    return array.astype(np.float32)


def _layer_or_none(model: keras.Model, name: str) -> keras.layers.Layer | None:
    try:
        return model.get_layer(name)
    except ValueError:
        return None


def set_input_statistics(
    model: keras.Model,
    *,
    rgb_mean: Any = None,
    imu_mean: Any = None,
    imu_std: Any = None,
    pose_mean: Any = None,
    pose_std: Any = None,
) -> tuple[str, ...]:
    """Set the non-trainable input (and output) statistics of ``model`` from the training set.

    Args:
        rgb_mean: ``(3,)`` per-channel mean of the training RGB frames, 0..255 units, R G B order.
        imu_mean, imu_std: ``(6,)`` per-channel mean and standard deviation (> 0) of the training IMU samples,
            ``[ax ay az gx gy gz]`` in m/s^2 and rad/s.
        pose_mean, pose_std: ``(6,)`` per-component mean and standard deviation (> 0) of the training targets,
            ``[t (m), rotation (rad)]``; the head's output is de-standardised with them.

    A statistic the model has no input for (``rgb_mean`` on the depth model) is ignored, so one call can
    serve every modality. Returns the weight paths set.
    """
    updates = []
    if rgb_mean is not None:
        updates.append(("rgb", "mean", _statistic(rgb_mean, "rgb_mean", (3,))))
    if imu_mean is not None:
        updates.append(("imu", "mean", _statistic(imu_mean, "imu_mean", (IMU_CHANNELS,))))
    if imu_std is not None:
        updates.append(("imu", "std", _statistic(imu_std, "imu_std", (IMU_CHANNELS,), positive=True)))
    if pose_mean is not None:
        updates.append(("pose", "mean", _statistic(pose_mean, "pose_mean", (POSE_SIZE,))))
    if pose_std is not None:
        updates.append(("pose", "std", _statistic(pose_std, "pose_std", (POSE_SIZE,), positive=True)))
    done = []
    for key, attr, value in updates:
        layer = _layer_or_none(model, STATISTICS_NAMES[key])
        if layer is None:
            continue
        variable = getattr(layer, attr)
        variable.assign(value)
        done.append(variable.path)
    return tuple(done)


def _relative_path(path: str, layer_name: str) -> str:
    # Paths start at the layer (``rgb_encoder/conv1/kernel``) unless a caller built it inside a name scope.
    start = path.find(f"{layer_name}/")
    return path[start:] if start >= 0 else path


def _copy_weights(target: keras.layers.Layer, source: keras.layers.Layer, what: str) -> list[str]:
    target_vars = {_relative_path(v.path, target.name): v for v in target.weights}
    source_vars = {_relative_path(v.path, source.name): v for v in source.weights}
    if set(target_vars) != set(source_vars):
        only_target = sorted(set(target_vars) - set(source_vars))
        only_source = sorted(set(source_vars) - set(target_vars))
        raise ModelError(
            f"cannot initialise {target.name} from the pretrained {what} model: the weights differ "
            f"(only in the target: {only_target[:3]}; only in the source: {only_source[:3]}). "
            "Build both from the same [model] layer lists."
        )
    for path, variable in target_vars.items():
        if tuple(variable.shape) != tuple(source_vars[path].shape):
            raise ModelError(
                f"cannot initialise {path} from the pretrained {what} model: shape {tuple(variable.shape)} in the "
                f"target, {tuple(source_vars[path].shape)} in the source. Build both from the same [model] config "
                "and image size."
            )
    for path, variable in target_vars.items():
        variable.assign(source_vars[path].value)
    return sorted(target_vars)


def initialize_from_pretrained(model: keras.Model, sources: Mapping[str, keras.Model]) -> tuple[str, ...]:
    """Copy every encoder weight and the input statistics of ``model`` from trained single-modality models.

    The paper: RGB, depth and IMU "are trained as separated model and also using the pretrained model parameter
    as the initial weights for the fusion system". ``model`` is a ``fused`` or ``rgbd`` :class:`OdometryModel`;
    ``sources`` maps each of its inputs (``"rgb"``, ``"depth"``, ``"imu"``) to a model holding that encoder
    (normally the trained single-modality model). Every encoder weight, batch-normalisation statistics included,
    and the RGB mean / IMU mean and std are copied; the pose LSTM and head keep their fresh initialisation
    (their input size differs). Raises :class:`ModelError` if a source is missing or extra, lacks the encoder,
    or any shape differs. Returns the weight paths copied.
    """
    wanted = tuple(k for k in ENCODER_NAMES if _layer_or_none(model, ENCODER_NAMES[k]) is not None)
    missing = [k for k in wanted if k not in sources]
    extra = sorted(set(sources) - set(wanted))
    if missing or extra:
        raise ModelError(
            f"{model.name} needs exactly one pretrained model for each of its encoders ({', '.join(wanted)}). "
            f"Received: sources for {', '.join(sorted(sources)) or 'none'}"
        )
    copied: list[str] = []
    for key in wanted:
        source = sources[key]
        source_encoder = _layer_or_none(source, ENCODER_NAMES[key])
        if source_encoder is None:
            raise ModelError(
                f"the pretrained model given for {key!r} ({source.name}) has no layer {ENCODER_NAMES[key]!r}"
            )
        copied += _copy_weights(model.get_layer(ENCODER_NAMES[key]), source_encoder, key)
        stats_key = "rgb" if key == "rgbd" else key  # the early RGB-D encoder reads the mean-subtracted RGB
        target_stats = _layer_or_none(model, STATISTICS_NAMES[stats_key]) if stats_key in STATISTICS_NAMES else None
        if target_stats is not None:
            source_stats = _layer_or_none(source, STATISTICS_NAMES[stats_key])
            if source_stats is None:
                raise ModelError(
                    f"the pretrained model given for {key!r} ({source.name}) has no layer "
                    f"{STATISTICS_NAMES[stats_key]!r}"
                )
            copied += _copy_weights(target_stats, source_stats, key)
    return tuple(copied)


def initialize_pose_from(model: keras.Model, source: keras.Model) -> tuple[str, ...]:
    """Start ``model``'s pose LSTM and head as ``source``'s (``train.fused_init = "rgbd"``).

    ``source`` is a network whose inputs ``model`` has too and whose features come first in ``model``'s
    concatenation (the rgbd network for the fused one). Every pose LSTM layer, the head and the pose statistics are
    copied; the first layer's input weights of the features ``source`` lacks (the IMU's) start at zero. With its
    encoders copied from ``source`` as well (:func:`initialize_from_pretrained`), ``model`` then computes exactly
    what ``source`` computes, whatever the other inputs hold, and training adds them from there. Raises
    :class:`ModelError` if the inputs or the pose LSTM differ. Returns the weight paths copied.
    """
    source_inputs, model_inputs = [t.name for t in source.inputs], [t.name for t in model.inputs]
    if not set(source_inputs) < set(model_inputs):
        raise ModelError(
            f"cannot start {model.name}'s pose LSTM from {source.name}: its inputs ({', '.join(source_inputs)}) "
            f"must be some of {model.name}'s ({', '.join(model_inputs)}), not all"
        )
    names = [layer.name for layer in model.layers if layer.name.startswith("pose_lstm_")]
    if names != [layer.name for layer in source.layers if layer.name.startswith("pose_lstm_")]:
        raise ModelError(f"cannot start {model.name}'s pose LSTM from {source.name}: the pose LSTM layers differ")
    copied: list[str] = []
    for name in names[1:] + ["pose_head", STATISTICS_NAMES["pose"]]:
        copied += _copy_weights(model.get_layer(name), source.get_layer(name), source.name)
    target, first = model.get_layer(names[0]), source.get_layer(names[0])
    (kernel, recurrent, _), (src_kernel, src_recurrent, src_bias) = target.get_weights(), first.get_weights()
    if recurrent.shape != src_recurrent.shape or kernel.shape[0] <= src_kernel.shape[0]:
        raise ModelError(
            f"cannot start {target.name} from {source.name}'s: input weights {kernel.shape} against "
            f"{src_kernel.shape}, recurrent {recurrent.shape} against {src_recurrent.shape}; expected the same units "
            "and more input features in the target"
        )
    kernel = np.zeros_like(kernel)
    kernel[: src_kernel.shape[0]] = src_kernel  # the source's features come first in feature_concat
    target.set_weights([kernel, src_recurrent, src_bias])
    return tuple(copied + [v.path for v in target.weights])
