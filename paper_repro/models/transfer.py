"""Weights set or copied into an odometry network: the training set's statistics, and the encoders or the pose
LSTM of trained networks (the paper's initialisation of the fused network from the single-modality ones).

Layers are found by the names of :mod:`paper_repro.models.spec` (:data:`~paper_repro.models.spec.ENCODER_NAMES`,
:data:`~paper_repro.models.spec.STATISTICS_NAMES`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import keras
import numpy as np

from paper_repro.errors import ModelError
from paper_repro.models.spec import ENCODER_NAMES, IMU_CHANNELS, POSE_SIZE, STATISTICS_NAMES

__all__ = ["initialize_from_pretrained", "initialize_pose_from", "set_input_statistics"]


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
