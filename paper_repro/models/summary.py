"""Table-I-style listings and parameter counts, read off built models (not restated from the config).

:func:`encoder_table` walks a CNN encoder's layers: one row per convolution with its kernel, stride,
output feature size (width x height, as Table I writes it), channels, whether a ReLU follows, and the
parameters of the convolution and its batch normalisation. :func:`parameter_counts` splits an odometry
model's parameters into encoders, input statistics, pose LSTM and head. :func:`model_summary` does both
for an experiment's ``[model]`` section at its configured input size; :func:`format_summary` prints it.
"""

from __future__ import annotations

import gc
from collections.abc import Sequence
from typing import Any

import keras

from paper_repro.modalities import MODALITIES, MODALITY_INPUTS
from paper_repro.models.encoders import ConvEncoder, DepthEncoder, IMUEncoder, RGBEncoder
from paper_repro.models.layers import ChannelNormalization
from paper_repro.models.odometry import build_model, imu_samples_per_step

BYTES_PER_WEIGHT = 4  # variables are float32 under every dtype policy (mixed policies compute in 16 bits)
MIB = 2**20


def encoder_table(encoder: ConvEncoder) -> list[dict]:
    """One row per convolution of ``encoder``, in order.

    Row keys: ``layer``, ``kernel``, ``stride``, ``feature_width``, ``feature_height``, ``channels``,
    ``batch_norm`` (bool), ``relu`` (bool: a ReLU follows), ``params`` (convolution + batch normalisation,
    moving statistics included).
    """
    rows: list[dict] = []
    for layer in encoder.layers:
        if isinstance(layer, keras.layers.Conv2D):
            _, height, width, channels = layer.output.shape
            kernel_h, kernel_w = layer.kernel_size
            stride_h, stride_w = layer.strides
            if kernel_h != kernel_w or stride_h != stride_w:
                raise ValueError(f"{layer.name}: only square kernels and strides are listed")
            rows.append(
                {
                    "layer": layer.name,
                    "kernel": kernel_h,
                    "stride": stride_h,
                    "feature_width": width,
                    "feature_height": height,
                    "channels": channels,
                    "padding": layer.padding,
                    "batch_norm": False,
                    "relu": False,
                    "params": layer.count_params(),
                }
            )
        elif isinstance(layer, keras.layers.BatchNormalization) and rows:
            rows[-1]["batch_norm"] = True
            rows[-1]["params"] += layer.count_params()
        elif isinstance(layer, keras.layers.ReLU) and rows:
            rows[-1]["relu"] = True
    return rows


def imu_table(encoder: IMUEncoder) -> list[dict]:
    """One row per LSTM layer of the IMU encoder: ``layer``, ``units``, ``params``."""
    return [
        {"layer": layer.name, "units": layer.units, "params": layer.count_params()}
        for layer in encoder.layers
        if isinstance(layer, keras.layers.LSTM)
    ]


def parameter_counts(model: keras.Model) -> dict:
    """Parameters of an :class:`~paper_repro.models.OdometryModel` by part.

    Keys: one per encoder (``rgb_encoder`` ...), ``input_statistics`` (RGB mean, IMU and pose mean and std),
    ``pose_lstm`` (all its layers), ``head`` (the pose ``Dense``), ``total`` (= their sum), ``trainable``,
    ``non_trainable``, ``pose_lstm_input_features`` (the length of the per-step feature vector),
    ``weights_mib`` (float32 weights) and ``adam_training_state_mib`` (weights, gradients and Adam's two
    moments of every trainable weight, plus the non-trainable ones: a lower bound on training memory that
    excludes activations).
    """
    counts: dict[str, Any] = {}
    pose_lstm = head = statistics = 0
    for layer in model.layers:
        n = layer.count_params() if layer.built else 0
        if isinstance(layer, ConvEncoder | IMUEncoder):
            counts[layer.name] = n
        elif isinstance(layer, ChannelNormalization):
            statistics += n
        elif isinstance(layer, keras.layers.LSTM) and layer.name.startswith("pose_lstm"):
            pose_lstm += n
        elif layer.name == "pose_head":
            head += n
        elif n:
            raise ValueError(f"parameter_counts: unexpected layer {layer.name!r} with {n} parameters")
    first_lstm = model.get_layer("pose_lstm_1")
    trainable = sum(_size(v) for v in model.trainable_weights)
    non_trainable = sum(_size(v) for v in model.non_trainable_weights)
    counts.update(
        {
            "input_statistics": statistics,
            "pose_lstm": pose_lstm,
            "head": head,
            "total": model.count_params(),
            "trainable": trainable,
            "non_trainable": non_trainable,
            "pose_lstm_input_features": int(first_lstm.input.shape[-1]),
            "weights_mib": model.count_params() * BYTES_PER_WEIGHT / MIB,
            "adam_training_state_mib": (4 * trainable + non_trainable) * BYTES_PER_WEIGHT / MIB,
        }
    )
    parts = sum(v for k, v in counts.items() if k.endswith("_encoder")) + statistics + pose_lstm + head
    if parts != counts["total"]:
        raise ValueError(f"parameter_counts: parts sum to {parts}, the model has {counts['total']}")
    return counts


def _size(variable) -> int:
    size = 1
    for d in variable.shape:
        size *= int(d)
    return size


def model_summary(config: Any, modalities: Sequence[str] = MODALITIES) -> dict:
    """Encoder listings and per-model parameter counts for an :class:`~paper_repro.config.ExperimentConfig`.

    Builds each encoder the ``modalities`` use, then each model in turn (freed before the next: the paper
    profile's fused model alone holds ~2.3 GB of float32 weights). Returns a JSON-ready dict:
    ``input`` (image size, IMU samples), ``encoders`` (name -> rows of :func:`encoder_table` /
    :func:`imu_table` plus the input shape) and ``models`` (modality -> :func:`parameter_counts`).
    """
    data, model_cfg = config.data, config.model
    height, width = data.image_height, data.image_width
    imu_samples = imu_samples_per_step(config.imu.rate_hz, data.frame_rate_hz)
    used = [k for k in ("rgb", "depth", "imu") if any(k in MODALITY_INPUTS[m] for m in modalities)]
    summary: dict[str, Any] = {
        "experiment": config.name,
        "input": {"image_width": width, "image_height": height, "imu_samples": imu_samples},
        "feature_reduction": model_cfg.feature_reduction,
        "dtype_policy": model_cfg.dtype_policy,
        "encoders": {},
        "models": {},
    }
    common = {"image_height": height, "image_width": width, "batch_norm": model_cfg.batch_norm}
    for key in used:
        if key == "imu":
            encoder = IMUEncoder(
                units=model_cfg.imu_lstm_units, num_layers=model_cfg.imu_lstm_layers, imu_samples=imu_samples
            )
            summary["encoders"][encoder.name] = {"input": [imu_samples, 6], "rows": imu_table(encoder)}
        else:
            cls, layers = (RGBEncoder, model_cfg.rgb_layers) if key == "rgb" else (DepthEncoder, model_cfg.depth_layers)
            channels = cls.input_channels
            encoder = cls(layers, input_channels=channels, **common)
            summary["encoders"][encoder.name] = {
                "input": [width, height, channels],
                "rows": encoder_table(encoder),
            }
        summary["encoders"][encoder.name]["params"] = encoder.count_params()
        del encoder
    for modality in modalities:
        model = build_model(
            model_cfg,
            image_height=height,
            image_width=width,
            imu_samples=imu_samples,
            modality=modality,
        )
        summary["models"][modality] = parameter_counts(model)
        del model
        gc.collect()
    return summary


def format_summary(summary: dict) -> str:
    """The summary as text: a Table-I-style listing per encoder, then one line of parameter counts per model."""
    lines = []
    for name, encoder in summary["encoders"].items():
        rows = encoder["rows"]
        if name == "imu_encoder":
            lines.append(f"{name}: input {encoder['input'][0]} samples x {encoder['input'][1]} channels")
            table: list[tuple[str, ...]] = [("layer", "units", "parameters")]
            table += [(r["layer"], str(r["units"]), f"{r['params']:,}") for r in rows]
        else:
            w, h, c = encoder["input"]
            lines.append(f"{name}: input {w} x {h} x {c} (width x height x channels)")
            table = [("layer", "kernel", "stride", "feature size", "channels", "BN", "ReLU", "parameters")]
            for r in rows:
                table.append(
                    (
                        r["layer"],
                        str(r["kernel"]),
                        str(r["stride"]),
                        f"{r['feature_width']} x {r['feature_height']}",
                        str(r["channels"]),
                        "yes" if r["batch_norm"] else "no",
                        "yes" if r["relu"] else "no",
                        f"{r['params']:,}",
                    )
                )
        lines += _align(table)
        lines.append(f"total {encoder['params']:,} parameters")
        lines.append("")
    models = summary["models"]
    if models:
        inp = summary["input"]
        lines.append(
            f"Parameters per model at {inp['image_width']} x {inp['image_height']}, {inp['imu_samples']} IMU samples "
            f"per step, feature reduction {summary['feature_reduction']!r}:"
        )
        names = ("rgb_encoder", "depth_encoder", "rgbd_encoder", "imu_encoder")
        encoders = [e for e in names if any(e in c for c in models.values())]
        table = [
            (
                "model",
                *encoders,
                "statistics",
                "LSTM input",
                "pose_lstm",
                "head",
                "total",
                "trainable",
                "weights MiB",
                "Adam state MiB",
            )
        ]
        for modality, c in models.items():
            table.append(
                (
                    modality,
                    *(f"{c[e]:,}" if e in c else "-" for e in encoders),
                    f"{c['input_statistics']:,}",
                    f"{c['pose_lstm_input_features']:,}",
                    f"{c['pose_lstm']:,}",
                    f"{c['head']:,}",
                    f"{c['total']:,}",
                    f"{c['trainable']:,}",
                    f"{c['weights_mib']:,.1f}",
                    f"{c['adam_training_state_mib']:,.1f}",
                )
            )
        lines += _align(table)
        lines.append(
            "weights MiB: float32 weights; Adam state MiB: weights + gradients + Adam's two moments "
            "(activations excluded)."
        )
    return "\n".join(lines).rstrip() + "\n"


def _align(table: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    out = []
    for row in table:
        cells = [row[0].ljust(widths[0])] + [cell.rjust(w) for cell, w in zip(row[1:], widths[1:], strict=True)]
        out.append("  ".join(cells).rstrip())
    return out
