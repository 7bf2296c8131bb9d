"""Ranges and choices of single values, and the checks across keys, applied while a config is built.

Every float must be finite; counts, rates, sizes, probabilities and names are checked per dotted key (:data:`RULES`),
fixed-length arrays per :data:`PAIRS` and :data:`VECTORS`. The string choices are the ``Literal`` types of
:mod:`paper_repro.config.schema`, checked by the loader.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from pathlib import Path
from typing import Any

from paper_repro.config.schema import ExperimentConfig
from paper_repro.config.synth_schema import legacy_texture_pools
from paper_repro.errors import ConfigError
from paper_repro.modalities import MODALITIES
from paper_repro.texture_pools import check_pool_ids


@dataclasses.dataclass(frozen=True)
class Rule:
    ok: typing.Callable[[Any], bool]
    expected: str


def _ge(lo: float) -> Rule:
    return Rule(lambda v: v >= lo, f">= {lo}")


def _gt(lo: float) -> Rule:
    return Rule(lambda v: v > lo, f"> {lo}")


def _between(lo: float, hi: float, *, open_hi: bool = False) -> Rule:
    if open_hi:
        return Rule(lambda v: lo <= v < hi, f"in [{lo}, {hi})")
    return Rule(lambda v: lo <= v <= hi, f"in [{lo}, {hi}]")


def choice(*choices: str) -> Rule:
    return Rule(lambda v: v in choices, f"one of {', '.join(repr(c) for c in choices)}")


def is_path_component(name: str) -> bool:
    """A name usable as one folder name: not empty, not '.' or '..', no path separator or NUL."""
    return bool(name) and name not in (".", "..") and not re.search(r"[/\\\0]", name)


NAME = Rule(is_path_component, "a single folder name (not empty, '.' or '..'; no '/', '\\')")
POSITIVE, NON_NEGATIVE, COUNT, PROBABILITY = _gt(0), _ge(0), _ge(1), _between(0, 1)

# Dotted keys with array indices dropped ("synth.sequences.name" is every sequence's name; an array of
# numbers has its items checked); "splits.*" stands for every split.
RULES: dict[str, Rule] = {
    "name": NAME,
    "seed": NON_NEGATIVE,
    "data.frame_rate_hz": POSITIVE,
    "data.max_diff_s": POSITIVE,
    "data.image_height": COUNT,
    "data.image_width": COUNT,
    "data.depth_clip_m": POSITIVE,
    "data.cache_workers": COUNT,
    "imu.rate_hz": POSITIVE,
    "imu.sigma_acc": NON_NEGATIVE,
    "imu.sigma_gyro": NON_NEGATIVE,
    "imu.max_gap_s": POSITIVE,
    "imu.seed": NON_NEGATIVE,
    "imu.position_cutoff_hz": POSITIVE,
    "imu.rotation_cutoff_hz": POSITIVE,
    "imu.edge_trim_s": NON_NEGATIVE,
    "imu.check_bandwidth_hz": POSITIVE,
    "imu.check_max_offset_s": NON_NEGATIVE,
    "synth.rate_hz": POSITIVE,
    "synth.seed": NON_NEGATIVE,
    "synth.max_gap_s": POSITIVE,
    "synth.workers": COUNT,
    "synth.png_compression": _between(0, 9),
    "synth.scene.room_margin_m": NON_NEGATIVE,
    "synth.scene.floor_below_m": NON_NEGATIVE,
    "synth.scene.ceiling_above_m": NON_NEGATIVE,
    "synth.scene.min_room_height_m": POSITIVE,
    "synth.scene.n_desks": NON_NEGATIVE,
    "synth.scene.n_shelves": NON_NEGATIVE,
    "synth.scene.n_boxes": NON_NEGATIVE,
    "synth.scene.clearance_m": NON_NEGATIVE,
    "synth.scene.furniture_distance_m": POSITIVE,
    "synth.scene.texel_m": POSITIVE,
    "synth.scene.photo_tile_m": POSITIVE,
    "synth.scene.photo_fraction": PROBABILITY,
    "synth.scene.ambient": PROBABILITY,
    "synth.sensor.depth_min_m": NON_NEGATIVE,
    "synth.sensor.depth_max_m": POSITIVE,
    "synth.sensor.focal_baseline_px_m": POSITIVE,
    "synth.sensor.disparity_sigma_px": NON_NEGATIVE,
    "synth.sensor.disparity_step_px": NON_NEGATIVE,
    "synth.sensor.edge_jump_rel": POSITIVE,
    "synth.sensor.edge_hole_px": NON_NEGATIVE,
    "synth.sensor.edge_dropout_px": NON_NEGATIVE,
    "synth.sensor.edge_dropout_prob": PROBABILITY,
    "synth.sensor.depth_offset_s": NON_NEGATIVE,
    "synth.sensor.stamp_jitter_s": NON_NEGATIVE,
    "synth.sensor.rgb_noise_sigma": NON_NEGATIVE,
    "synth.sensor.rgb_blur_sigma_px": NON_NEGATIVE,
    "synth.sequences.name": NAME,
    "synth.sequences.start_s": NON_NEGATIVE,
    "synth.sequences.duration_s": POSITIVE,
    "synth.motions.name": NAME,
    "synth.motions.duration_s": POSITIVE,
    "synth.motions.speed_m_s": POSITIVE,
    "synth.motions.turn_rate_deg_s": POSITIVE,
    "synth.motions.seed": NON_NEGATIVE,
    "splits.*.train": NAME,
    "splits.*.test": NAME,
    "splits.*.validation": NAME,
    "splits.*.window_stride": NON_NEGATIVE,
    "train.epochs": COUNT,
    "train.batch_size": COUNT,
    "train.learning_rate": POSITIVE,
    "train.window": COUNT,
    "train.window_stride": COUNT,
    "train.rotation_weight": NON_NEGATIVE,
    "train.composed_weight": NON_NEGATIVE,
    "train.seeds": NON_NEGATIVE,
    "train.cpu_replicas": COUNT,
    "train.prefetch": COUNT,
    "train.modality_epochs.*": COUNT,
    "train.augment.flip_prob": PROBABILITY,
    "train.augment.reverse_prob": PROBABILITY,
    "train.augment.brightness": PROBABILITY,
    "train.augment.contrast": PROBABILITY,
    "train.augment.color": PROBABILITY,
    "train.augment.noise_sigma": NON_NEGATIVE,
    "train.augment.frame_steps": COUNT,
    "predict.batch_size": COUNT,
    "evaluate.max_diff_s": POSITIVE,
    "baseline.opencv_rate_hz": POSITIVE,
    "baseline.flow_depth_image_height": COUNT,
    "baseline.flow_depth_image_width": COUNT,
    "baseline.flow_finest_scale": NON_NEGATIVE,
    "baseline.flow_gradient_iterations": COUNT,
    "baseline.flow_refinement_iterations": NON_NEGATIVE,
    "baseline.prior_min_depth_m": NON_NEGATIVE,
    "baseline.prior_border_px": NON_NEGATIVE,
    "baseline.prior_reweights": NON_NEGATIVE,
    "baseline.prior_residual_floor_px": POSITIVE,
    "baseline.prior_iterations": NON_NEGATIVE,
    "baseline.prior_warps": NON_NEGATIVE,
    "baseline.prior_warp_finest_scale": NON_NEGATIVE,
    "baseline.gyro_gate_deg": NON_NEGATIVE,
    "check.opencv_max_ate_m": POSITIVE,
    "budget.goal_ate_m.*": POSITIVE,
    "budget.rotation_rpe_deg": POSITIVE,
    "budget.translation_rpe_m": POSITIVE,
    "budget.grid_points": _ge(2),
    "budget.draws": COUNT,
    "budget.seed": NON_NEGATIVE,
    "calibrate.modalities": choice(*MODALITIES),
    "calibrate.min_gain": POSITIVE,
    "figure5.method": choice(*MODALITIES),
    "figure5.every_k_frames": COUNT,
    "figure5.pixel_step": COUNT,
    "figure5.voxel_m": POSITIVE,
    "figure5.max_depth_m": POSITIVE,
    "figure5.max_plot_points": COUNT,
    "figure5.point_size": POSITIVE,
    "figure5.dpi": COUNT,
    "figure5.seed": NON_NEGATIVE,
    "model.rgb_layers.kernel": COUNT,
    "model.rgb_layers.stride": COUNT,
    "model.rgb_layers.channels": COUNT,
    "model.depth_layers.kernel": COUNT,
    "model.depth_layers.stride": COUNT,
    "model.depth_layers.channels": COUNT,
    "model.imu_lstm_units": COUNT,
    "model.imu_lstm_layers": COUNT,
    "model.pose_lstm_units": COUNT,
    "model.pose_lstm_layers": COUNT,
    "model.dropout": _between(0, 1, open_hi=True),
    "model.early_depth_scale": POSITIVE,
}
# Arrays of a fixed length: [min, max] ranges (min <= max) and 3-vectors
PAIRS = (
    "synth.scene.room_margin_m",
    "synth.scene.floor_below_m",
    "synth.scene.ceiling_above_m",
    "synth.scene.furniture_distance_m",
    "synth.scene.photo_tile_m",
    "synth.sensor.depth_offset_s",
    "budget.rotation_rpe_deg",
    "budget.translation_rpe_m",
)
VECTORS = ("imu.bias_acc", "imu.bias_gyro", "imu.gravity_world")
NON_EMPTY = ("train.seeds", "train.augment.frame_steps", "splits.*.train", "splits.*.test")


def _rule_key(key: str) -> str:
    key = re.sub(r"\[\d+\]", "", key)
    if key.startswith("splits."):
        key = re.sub(r"^splits\.[^.]+", "splits.*", key)
    if key.startswith("train.modality_epochs."):
        key = "train.modality_epochs.*"
    if key.startswith("budget.goal_ate_m."):
        key = "budget.goal_ate_m.*"
    return key


def check_value(value: Any, key: str, path: Path) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(path, f"{key} must be a finite number. Received: {value!r}")
    rule = RULES.get(_rule_key(key))
    if rule is not None and not rule.ok(value):
        raise ConfigError(path, f"{key} must be {rule.expected}. Received: {value!r}")
    return value


def check_array(value: tuple, key: str, path: Path) -> tuple:
    rule_key = _rule_key(key)
    if rule_key in PAIRS:
        if len(value) != 2 or value[0] > value[1]:
            raise ConfigError(path, f"{key} must be a [min, max] pair with min <= max. Received: {list(value)!r}")
    if rule_key in VECTORS and len(value) != 3:
        raise ConfigError(path, f"{key} must be an [x, y, z] vector of 3 numbers. Received: {list(value)!r}")
    if rule_key in NON_EMPTY and not value:
        raise ConfigError(path, f"{key} must not be empty. Received: []")
    return value


def check_experiment(config: ExperimentConfig, path: Path) -> ExperimentConfig:
    """Checks across keys, after every single value passed :func:`check_value`."""
    for split in config.splits:
        if not is_path_component(split):
            raise ConfigError(path, f"splits.{split} must be named {NAME.expected}. Received: {split!r}")
    for modality in config.train.modality_epochs:
        if modality not in MODALITIES:
            raise ConfigError(
                path,
                f"train.modality_epochs.{modality} is not a modality; expected keys among {', '.join(MODALITIES)}",
            )
    if config.train.composed_weight > 0 and config.train.rotation != "rotvec":
        raise ConfigError(
            path,
            'train.composed_weight > 0 composes rotation vectors; it needs train.rotation = "rotvec". '
            f"Received: train.rotation = {config.train.rotation!r}",
        )
    sensor = config.synth.sensor
    if sensor.depth_max_m <= sensor.depth_min_m:
        raise ConfigError(
            path,
            f"synth.sensor.depth_max_m must be > synth.sensor.depth_min_m ({sensor.depth_min_m}). "
            f"Received: {sensor.depth_max_m}",
        )
    sequence_names = [s.name for s in config.synth.sequences]
    motion_names = [m.name for m in config.synth.motions]
    for what, names in (("sequences", sequence_names), ("motions", motion_names)):
        for i, name in enumerate(names):
            if name in names[:i]:
                raise ConfigError(path, f"synth.{what}[{i}].name {name!r} is used twice; names must be unique")
    if config.synth.texture_pools != legacy_texture_pools():  # a config of before the pools: `check` refuses it
        check_pool_ids(config.synth.texture_pools, path)
    return config
