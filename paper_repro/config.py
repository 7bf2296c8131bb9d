"""Experiment configs: ``experiments/*.toml`` with ``base = "..."`` inheritance, read into frozen dataclasses.

Every hyperparameter lives in a TOML file, never in code: the dataclasses below declare only names and
types, and ``experiments/base.toml`` gives every value. A profile names its parent with
``base = "base.toml"`` (relative to itself); tables merge key by key, arrays and scalars replace, and
``[splits]`` (a named collection) replaces the parent's as a whole.
Unknown keys, missing keys, wrong types and values out of range (every float must be finite; counts, rates,
sizes, probabilities and choices are checked per key, see :data:`RULES`) raise
:class:`~paper_repro.errors.ConfigError` naming the file and the dotted key. ``--set section.key=value`` on the
command line overrides a value (TOML syntax).

Relative paths inside a config are relative to the folder the kit is run from (the repository root
for the Make targets).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal

from paper_repro.errors import ConfigError
from paper_repro.modalities import MODALITIES

# --------------------------------------------------------------------------------------------------------
# Choices: each Literal is the one list of its values, checked at load (``_build``). Kept here so that loading
# a config imports neither TensorFlow nor scipy; tests check they equal the modules' own.

Source = Literal["tum", "synthetic"]
Rotation = Literal["rotvec", "euler"]  # paper_repro.geometry.ROTATION_PARAMETERISATIONS
Strategy = Literal["default", "mirrored", "multi_worker"]  # paper_repro.distribute
Checkpoint = Literal["last", "best_validation"]
FeatureReduction = Literal["flatten", "avgpool"]  # paper_repro.models.odometry
DTypePolicy = Literal["float32", "mixed_bfloat16", "mixed_float16"]  # paper_repro.models.base
InferencePolicy = Literal["bfloat16"]  # paper_repro.models.base: predict only, weights cast once
PredictDTypePolicy = Literal["trained", DTypePolicy, InferencePolicy]  # "trained": the policy it was trained under
MotionKind = Literal["handheld", "robot"]  # paper_repro.motion
CameraName = Literal["fr1", "fr2", "fr3"]  # paper_repro.tum.sequences.CAMERAS
Role = Literal["train", "validation", "test"]

SOURCES: tuple[str, ...] = typing.get_args(Source)
ROTATIONS: tuple[str, ...] = typing.get_args(Rotation)
STRATEGIES: tuple[str, ...] = typing.get_args(Strategy)
CHECKPOINTS: tuple[str, ...] = typing.get_args(Checkpoint)
FEATURE_REDUCTIONS: tuple[str, ...] = typing.get_args(FeatureReduction)
DTYPE_POLICIES: tuple[str, ...] = typing.get_args(DTypePolicy)
INFERENCE_POLICIES: tuple[str, ...] = typing.get_args(InferencePolicy)
MOTION_KINDS: tuple[str, ...] = typing.get_args(MotionKind)
CAMERA_NAMES: tuple[str, ...] = typing.get_args(CameraName)
ROLES: tuple[str, ...] = typing.get_args(Role)

# --------------------------------------------------------------------------------------------------------
# Schema

INTERNAL = "paper_repro.internal"  # field metadata: set by the loader, not a config key


@dataclasses.dataclass(frozen=True)
class DataConfig:
    source: Source  # "tum" (downloaded archives) or "synthetic" (the embedded default)
    root: str  # folder holding one folder per sequence
    frame_rate_hz: float  # the paper samples RGB-D at 10 Hz
    max_diff_s: float  # association window for rgb/depth/ground truth
    image_height: int
    image_width: int
    depth_clip_m: float  # depth in metres clipped to [0, depth_clip_m]
    cache_dir: str  # on-disk cache of preprocessed frames


@dataclasses.dataclass(frozen=True)
class IMUConfig:
    rate_hz: float
    sigma_acc: float  # m/s^2, white noise per sample
    sigma_gyro: float  # rad/s, white noise per sample
    bias_acc: tuple[float, ...]  # constant bias, m/s^2, camera frame
    bias_gyro: tuple[float, ...]  # constant bias, rad/s, camera frame
    gravity_world: tuple[float, ...]  # gravity vector in the ground-truth world frame, m/s^2
    max_gap_s: float  # a ground-truth gap longer than this splits the spline fit
    seed: int
    position_cutoff_hz: float  # smoothing-spline cutoff (gain 1/2) of the fitted positions
    rotation_cutoff_hz: float  # smoothing-spline cutoff of the fitted quaternions
    edge_trim_s: float  # samples this close to a segment's ends are omitted (spline end effects)
    check_bandwidth_hz: float  # imu-check: common low-pass of synthesised and real accelerometer
    check_max_offset_s: float  # imu-check: time offsets searched, +-
    # prediction only: a ground-truth gap up to this long gets IMU synthesised from the motion interpolated across it.
    # base.toml sets it; resolved configs written before the key existed load with 0 (no bridging).
    bridge_max_gap_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class SynthSequenceConfig:
    name: str  # folder name under synth.root
    trajectory: str  # a real TUM groundtruth.txt
    camera: CameraName
    start_s: float  # offset into the trajectory
    duration_s: float
    role: Role
    # The TUM sequence whose real trajectory this one follows (its Table II row quotes the paper's TUM numbers
    # beside the synthetic measurement); empty for none
    follows: str = ""


@dataclasses.dataclass(frozen=True)
class SynthSceneConfig:
    """The room and furniture drawn around a trajectory ([min, max] pairs are uniform ranges)."""

    room_margin_m: tuple[float, ...]  # [min, max] gap from the trajectory's bounding box to each wall
    floor_below_m: tuple[float, ...]  # [min, max] floor height below the lowest camera position
    ceiling_above_m: tuple[float, ...]  # [min, max] ceiling height above the highest camera position
    min_room_height_m: float
    n_desks: int
    n_shelves: int
    n_boxes: int  # on the floor or on desks
    clearance_m: float  # furniture keeps at least this distance from every camera position
    furniture_distance_m: tuple[float, ...]  # [min, max] distance along a view ray where furniture is put
    texel_m: float  # finest texture resolution on a surface
    photo_tile_m: tuple[float, ...]  # [min, max] width one TUM photo covers on a surface
    photo_fraction: float  # share of surfaces textured with TUM photos (the rest procedural)
    ambient: float  # light baked into textures: ambient share, the rest from ceiling lights
    mip_bias: float  # texture level offset (+1 = one octave blurrier than the pixel footprint)


@dataclasses.dataclass(frozen=True)
class SynthSensorConfig:
    """The Kinect-like sensor model applied to the ideal renders."""

    depth_min_m: float  # no measurement closer than this
    depth_max_m: float  # ... or farther than this
    focal_baseline_px_m: float  # IR focal length (px) x projector baseline (m): depth = this / disparity
    disparity_sigma_px: float  # disparity noise; depth noise grows with depth squared
    disparity_step_px: float  # disparity quantisation (Kinect: 1/8 px sub-pixel steps)
    edge_jump_rel: float  # neighbouring depths differing by more than this fraction form a discontinuity
    edge_hole_px: int  # every pixel within this distance of a discontinuity has no measurement
    edge_dropout_px: int  # ... and within this distance, pixels drop out at random
    edge_dropout_prob: float
    depth_offset_s: tuple[float, ...]  # [min, max] depth stamp minus colour stamp
    stamp_jitter_s: float  # colour stamps deviate from the regular grid by up to this
    rgb_noise_sigma: float  # Gaussian colour noise, in 8-bit levels
    rgb_blur_sigma_px: float  # optical blur of the colour image


@dataclasses.dataclass(frozen=True)
class MotionConfig:
    """A generated camera trajectory (paper_repro.motion), written to ``<root>/motions/<name>-groundtruth.txt``."""

    name: str
    kind: MotionKind
    duration_s: float
    speed_m_s: float  # median speed
    turn_rate_deg_s: float  # median turn rate
    seed: int  # the draw; also sets the first stamp (2e9 + 1000 seed s), so no two motions share a stamp


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    root: str
    rate_hz: float
    seed: int
    textures: str  # folder searched for real TUM colour frames (*/rgb/*.png)
    max_gap_s: float  # a ground-truth gap longer than this inside a requested span is an error
    workers: int  # processes rendering and encoding frames
    png_compression: int  # zlib level of the written PNGs (1 = fast)
    scene: SynthSceneConfig
    sensor: SynthSensorConfig
    sequences: tuple[SynthSequenceConfig, ...]
    motions: tuple[MotionConfig, ...] = ()


@dataclasses.dataclass(frozen=True)
class SplitConfig:
    train: tuple[str, ...]
    test: tuple[str, ...]
    # Sequences for choosing hyperparameters and the checkpoint (validation loss per epoch); disjoint from
    # train and test (``paper-repro check`` verifies it). Empty: no validation, the last epoch is kept.
    validation: tuple[str, ...] = ()
    # Training windows start every this many pairs for this split; 0 = train.window_stride. A split that trains
    # on more sequences (the study's fr3 trains on fr1's and fr2's) can take the same steps per epoch as the others.
    window_stride: int = 0


@dataclasses.dataclass(frozen=True)
class AugmentConfig:
    """Training-time augmentation of each window, drawn from (train seed, epoch, slot); all zero = none.

    The geometric ones transform the target with the images and the IMU, so the sample stays a true one.
    """

    flip_prob: float = 0.0  # mirror left-right: images flipped, t_x, r_y, r_z, a_x, w_y, w_z negated
    reverse_prob: float = 0.0  # play the window backwards: pairs and frames swapped, motion inverted, gyro negated
    brightness: float = 0.0  # gain drawn from [1 - b, 1 + b] per window (all frames of it)
    contrast: float = 0.0  # contrast about the window's mean drawn from [1 - c, 1 + c]
    color: float = 0.0  # per-channel gain drawn from [1 - c, 1 + c]
    noise_sigma: float = 0.0  # Gaussian noise per pixel, 8-bit levels


def _no_augmentation() -> AugmentConfig:
    return AugmentConfig()


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    epochs: int
    batch_size: int  # windows per optimizer step
    learning_rate: float
    window: int  # T: consecutive frame pairs per training sample (LSTM unroll length)
    window_stride: int  # training windows start every window_stride pairs
    rotation: Rotation  # pose target rotation (paper_repro.geometry)
    rotation_weight: float  # loss = MSE(translation) + rotation_weight * MSE(rotation)
    shuffle: bool
    seeds: tuple[int, ...]  # one run per seed; tables report the median over seeds
    deterministic: bool  # tf.config.experimental.enable_op_determinism
    strategy: Strategy  # tf.distribute
    cpu_replicas: int  # logical CPU devices for "mirrored" on a machine without GPUs
    prefetch: int  # batches prepared ahead by tf.data
    runs_root: str  # runs/<experiment>/<split>/<modality>/seed<k>/
    augment: AugmentConfig = dataclasses.field(default_factory=_no_augmentation)
    # "last": keep the last epoch's weights; "best_validation": the epoch of least validation loss (needs the
    # split's validation sequences)
    checkpoint: Checkpoint = "last"
    # Epochs of one modality where it differs from ``epochs`` (e.g. the fused network, which starts from trained
    # encoders); empty: every modality trains ``epochs``
    modality_epochs: dict[str, int] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class PredictConfig:
    results_root: str  # results/<experiment>/...
    batch_size: int
    dtype_policy: PredictDTypePolicy  # "trained" (the model's own policy), a DTypePolicy, or "bfloat16" (cast once)


@dataclasses.dataclass(frozen=True)
class BaselineConfig:
    opencv_rate_hz: float  # frame rate of the OpenCV odometry baseline (10 = the networks' frames; 30 = all)


@dataclasses.dataclass(frozen=True)
class Figure5Config:
    method: str  # whose trajectory Figure 5 shows (a modality: "fused" as in the paper)
    every_k_frames: int  # back-project every k-th estimated frame into the point cloud
    pixel_step: int  # and every pixel_step-th pixel of it in each direction
    voxel_m: float  # voxel edge of the downsampled cloud
    max_depth_m: float  # ignore depth beyond this (Kinect noise grows with depth squared)
    max_plot_points: int  # points drawn in the PNG (the PLY keeps all)
    point_size: float
    view_elevation_deg: float
    view_azimuth_deg: float
    dpi: int
    seed: int  # which points are drawn when there are more than max_plot_points


@dataclasses.dataclass(frozen=True)
class CheckConfig:
    opencv_max_ate_m: float  # reproduce-check: the OpenCV baseline's ATE must stay below this


@dataclasses.dataclass(frozen=True)
class EvaluateConfig:
    max_diff_s: float  # TUM's ATE association window


@dataclasses.dataclass(frozen=True)
class ConvLayerConfig:
    name: str  # the paper's layer name, e.g. "conv3_1"
    kernel: int  # square kernel size, pixels
    stride: int
    channels: int  # output channels (filters)


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    rgb_layers: tuple[ConvLayerConfig, ...]  # Table I, in order; no ReLU after the last
    depth_layers: tuple[ConvLayerConfig, ...]
    batch_norm: bool  # batch normalisation after every convolution
    feature_reduction: FeatureReduction  # "flatten": DeepVO; the paper only says conv6 "is passed to the RNN"
    imu_lstm_units: int
    imu_lstm_layers: int
    pose_lstm_units: int
    pose_lstm_layers: int
    dropout: float  # rate on the features entering the pose LSTM and on its output
    dtype_policy: DTypePolicy  # the pose output stays float32


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    name: str  # derived from the file name unless given
    description: str
    seed: int
    data: DataConfig
    imu: IMUConfig
    synth: SynthConfig
    splits: dict[str, SplitConfig]
    train: TrainConfig
    predict: PredictConfig
    evaluate: EvaluateConfig
    baseline: BaselineConfig
    figure5: Figure5Config
    check: CheckConfig
    model: ModelConfig
    # The file it was loaded from (not a config key: never read from TOML nor written); errors name it.
    path: Path | None = dataclasses.field(default=None, compare=False, repr=False, metadata={INTERNAL: True})

    def split(self, name: str) -> SplitConfig:
        if name not in self.splits:
            raise ConfigError(
                self.path if self.path is not None else f"experiment {self.name!r}",
                f"unknown split {name!r}; expected one of: {', '.join(sorted(self.splits)) or 'none defined'}",
            )
        return self.splits[name]

    def sequence_names(self) -> tuple[str, ...]:
        """Every sequence any split uses (training, validation, test), in first-mention order."""
        names: dict[str, None] = {}
        for split in self.splits.values():
            names.update(dict.fromkeys((*split.train, *split.validation, *split.test)))
        return tuple(names)


# --------------------------------------------------------------------------------------------------------
# Ranges and choices, checked at load time (every float must also be finite)

# (The string choices are Literal types of the schema, above.)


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


def _choice(*choices: str) -> Rule:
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
    "predict.batch_size": COUNT,
    "evaluate.max_diff_s": POSITIVE,
    "baseline.opencv_rate_hz": POSITIVE,
    "check.opencv_max_ate_m": POSITIVE,
    "figure5.method": _choice(*MODALITIES),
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
}
# Arrays of a fixed length: [min, max] ranges (min <= max) and 3-vectors
PAIRS = (
    "synth.scene.room_margin_m",
    "synth.scene.floor_below_m",
    "synth.scene.ceiling_above_m",
    "synth.scene.furniture_distance_m",
    "synth.scene.photo_tile_m",
    "synth.sensor.depth_offset_s",
)
VECTORS = ("imu.bias_acc", "imu.bias_gyro", "imu.gravity_world")
NON_EMPTY = ("train.seeds", "splits.*.train", "splits.*.test")


def _rule_key(key: str) -> str:
    key = re.sub(r"\[\d+\]", "", key)
    if key.startswith("splits."):
        key = re.sub(r"^splits\.[^.]+", "splits.*", key)
    if key.startswith("train.modality_epochs."):
        key = "train.modality_epochs.*"
    return key


def _check_value(value: Any, key: str, path: Path) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(path, f"{key} must be a finite number. Received: {value!r}")
    rule = RULES.get(_rule_key(key))
    if rule is not None and not rule.ok(value):
        raise ConfigError(path, f"{key} must be {rule.expected}. Received: {value!r}")
    return value


def _check_array(value: tuple, key: str, path: Path) -> tuple:
    rule_key = _rule_key(key)
    if rule_key in PAIRS:
        if len(value) != 2 or value[0] > value[1]:
            raise ConfigError(path, f"{key} must be a [min, max] pair with min <= max. Received: {list(value)!r}")
    if rule_key in VECTORS and len(value) != 3:
        raise ConfigError(path, f"{key} must be an [x, y, z] vector of 3 numbers. Received: {list(value)!r}")
    if rule_key in NON_EMPTY and not value:
        raise ConfigError(path, f"{key} must not be empty. Received: []")
    return value


def _check_experiment(config: ExperimentConfig, path: Path) -> ExperimentConfig:
    """Checks across keys, after every single value passed :func:`_check_value`."""
    for split in config.splits:
        if not is_path_component(split):
            raise ConfigError(path, f"splits.{split} must be named {NAME.expected}. Received: {split!r}")
    for modality in config.train.modality_epochs:
        if modality not in MODALITIES:
            raise ConfigError(
                path,
                f"train.modality_epochs.{modality} is not a modality; expected keys among {', '.join(MODALITIES)}",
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
    return config


# --------------------------------------------------------------------------------------------------------
# Loading


# Named collections replace their parent's as a whole: a profile that defines [splits.x] means "these
# splits", not "the parent's splits plus x".
REPLACED_TABLES = ("splits",)


def _merge(base: dict, override: dict, top: bool = True) -> dict:
    out = dict(base)
    for key, value in override.items():
        if top and key in REPLACED_TABLES:
            out[key] = value
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value, top=False)
        else:
            out[key] = value
    return out


def _read_toml(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    path = path.resolve()
    if path in seen:
        raise ConfigError(path, f"inheritance cycle: {' -> '.join(str(p) for p in (*seen, path))}")
    if path.exists() and not path.is_dir() and not path.is_file():  # a FIFO or device would block the read
        raise ConfigError(path, "expected a regular file (a FIFO, socket or device cannot be an experiment config)")
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(path, "experiment config not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "expected an experiment config file, found a folder") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, f"not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(path, f"not a UTF-8 text file (byte {e.start}: {e.reason}); expected a TOML file") from None
    except PermissionError:
        raise ConfigError(path, "cannot be read (permission denied)") from None
    parent = data.pop("base", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ConfigError(path, f"'base' must be a file name string. Received: {parent!r}")
    return _merge(_read_toml(path.parent / parent, (*seen, path)), data)


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) is Literal:
        return "str"
    return getattr(tp, "__name__", str(tp))


def _build(tp: Any, value: Any, key: str, path: Path) -> Any:
    """Convert a TOML value to ``tp``, checking types; ``key`` is the dotted name for messages."""
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(path, f"{key} must be a table. Received: {value!r}")
        return _build_dataclass(tp, value, key, path)
    if origin is dict:
        _, value_type = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(path, f"{key} must be a table. Received: {value!r}")
        return {k: _build(value_type, v, f"{key}.{k}", path) for k, v in value.items()}
    if origin is tuple:
        (item_type, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(path, f"{key} must be an array. Received: {value!r}")
        items = tuple(_build(item_type, v, f"{key}[{i}]", path) for i, v in enumerate(value))
        return _check_array(items, key, path)
    if origin in (types.UnionType, typing.Union):
        options = typing.get_args(tp)
        if value is None or (isinstance(value, str) and value == "" and type(None) in options):
            return None
        inner = [o for o in options if o is not type(None)]
        return _build(inner[0], value, key, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(path, f"{key} must be a number. Received: {value!r}")
        return _check_value(float(value), key, path)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"{key} must be an integer. Received: {value!r}")
        return _check_value(value, key, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"{key} must be true or false. Received: {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"{key} must be a string. Received: {value!r}")
        return _check_value(value, key, path)
    if origin is Literal:
        choices = typing.get_args(tp)
        if not isinstance(value, str):
            raise ConfigError(path, f"{key} must be a string. Received: {value!r}")
        if value not in choices:
            raise ConfigError(path, f"{key} must be {_choice(*choices).expected}. Received: {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"config schema type {tp!r} at {key} is not supported")


def _build_dataclass(cls: type, data: dict, prefix: str, path: Path) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get(INTERNAL)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            path,
            f"unknown key {where}{unknown[0]!r}; expected one of: {', '.join(sorted(fields))}",
        )
    kwargs = {}
    for name, field in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if field.default is not dataclasses.MISSING or field.default_factory is not dataclasses.MISSING:
                continue
            raise ConfigError(path, f"missing key {key!r} ({_type_name(hints[name])})")
        kwargs[name] = _build(hints[name], data[name], key, path)
    return cls(**kwargs)


def parse_override(text: str) -> tuple[list[str], Any]:
    """``section.key=value`` (value in TOML syntax; bare words are strings) -> (dotted key, value)."""
    if "=" not in text:
        raise ConfigError("--set", f"expected section.key=value. Received: {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.strip().split("."), value


def load_experiment(path: str | os.PathLike, overrides: typing.Sequence[str] = ()) -> ExperimentConfig:
    """Read ``path`` with its inheritance chain and ``--set`` overrides into an :class:`ExperimentConfig`."""
    path = Path(path)
    data = _read_toml(path)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(path, f"--set {text}: {k} is not a table")
        node[keys[-1]] = value
    data.setdefault("name", path.stem)
    try:
        config = _check_experiment(_build_dataclass(ExperimentConfig, data, "", path), path)
        return dataclasses.replace(config, path=path)
    except ConfigError as e:
        for text in overrides:  # a bad value that came from the command line: say so
            key = text.split("=", 1)[0].strip()
            if re.match(rf"{re.escape(key)}([ .\[]|$)", e.detail):
                raise ConfigError(path, f"{e.detail} (given by --set {text})") from None
        raise


def config_to_dict(config: Any) -> dict:
    """A plain dictionary of a config dataclass (tuples become lists), ready for TOML or JSON."""

    def convert(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: convert(getattr(v, f.name)) for f in dataclasses.fields(v) if not f.metadata.get(INTERNAL)}
        if isinstance(v, dict):
            return {k: convert(x) for k, x in v.items()}
        if isinstance(v, tuple | list):
            return [convert(x) for x in v]
        return v

    return convert(config)


def dump_experiment(config: ExperimentConfig) -> str:
    """The resolved config as TOML text: loading it again gives an equal config."""
    import tomli_w

    def drop_none(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: drop_none(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [drop_none(x) for x in v]
        return v

    return tomli_w.dumps(drop_none(config_to_dict(config)))


def write_resolved(config: ExperimentConfig, path: str | os.PathLike) -> Path:
    from paper_repro.atomic import atomic_write_text

    header = f"# Resolved config of experiment {config.name!r}, written by paper_repro; loadable as an experiment.\n"
    return atomic_write_text(path, header + dump_experiment(config))
