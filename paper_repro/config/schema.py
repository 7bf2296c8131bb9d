"""The experiment schema: frozen dataclasses naming every key and its type, and the ``Literal`` choices.

The choices are written in :mod:`~paper_repro.config.choices` and ``[synth]``'s dataclasses in
:mod:`~paper_repro.config.synth_schema` (:mod:`paper_repro.config` offers them all); the tuples the modules above
the config take, and ``SynthTexturePoolsConfig``, are importable from here too.

Every hyperparameter lives in a TOML file, never in code: the dataclasses below declare only names and
types, and ``experiments/base.toml`` gives every value (:mod:`paper_repro.config.loader` reads it,
:mod:`paper_repro.config.rules` checks the ranges). A profile that leaves a key out is refused naming the file and
the key; a resolved ``config.toml`` of a run from before a key existed loads with the value its run had
(:mod:`paper_repro.config.added`). The few code defaults left are structural, not hyperparameters: a split's
optional ``validation`` and ``window_stride`` (0: ``train.window_stride``), a ``[[synth.sequences]]`` entry's
optional ``follows``, and the ``| None`` keys of ``[baseline]``, which TOML (no null) leaves unset by omitting them
(``tests/test_config.py`` pins the list).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from paper_repro.config.choices import DTYPE_POLICIES as DTYPE_POLICIES
from paper_repro.config.choices import FEATURE_REDUCTIONS as FEATURE_REDUCTIONS
from paper_repro.config.choices import INFERENCE_POLICIES as INFERENCE_POLICIES
from paper_repro.config.choices import MOTION_KINDS as MOTION_KINDS
from paper_repro.config.choices import RGBD_FUSIONS as RGBD_FUSIONS
from paper_repro.config.choices import STRATEGIES as STRATEGIES
from paper_repro.config.choices import (
    Checkpoint,
    DTypePolicy,
    FeatureReduction,
    FlowPreset,
    FusedInit,
    LossScale,
    PredictDTypePolicy,
    RGBDFusion,
    Rotation,
    Source,
    Strategy,
)
from paper_repro.config.synth_schema import SynthConfig
from paper_repro.config.synth_schema import SynthTexturePoolsConfig as SynthTexturePoolsConfig
from paper_repro.errors import ConfigError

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
    cache_workers: int  # processes building a sequence's frame cache (the values do not depend on it)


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
    # prediction only: a ground-truth gap up to this long gets IMU synthesised from the motion interpolated across it
    bridge_max_gap_s: float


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

    flip_prob: float  # mirror left-right: images flipped, t_x, r_y, r_z, a_x, w_y, w_z negated
    reverse_prob: float  # play the window backwards: pairs and frames swapped, motion inverted, gyro negated
    brightness: float  # gain drawn from [1 - b, 1 + b] per window (all frames of it)
    contrast: float  # contrast about the window's mean drawn from [1 - c, 1 + c]
    color: float  # per-channel gain drawn from [1 - c, 1 + c]
    noise_sigma: float  # Gaussian noise per pixel, 8-bit levels
    # Pairs of frames this many 10 Hz frames apart, drawn uniformly per window (1: consecutive, the paper; the
    # target is the motion between the two frames; the IMU input of a k-step pair is its span's samples condensed
    # to the usual count, data.dataset.condense_imu).
    frame_steps: tuple[int, ...]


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
    augment: AugmentConfig
    # + composed_weight * the same on the window's composed motion (keras_training.PoseLoss)
    composed_weight: float
    # "physical": the errors in metres and radians (the paper's loss, DeepVO's); "standardized": each component's
    # error over the training targets' std (TartanVO's normalisation), so translation weighs as rotation does
    loss_scale: LossScale
    # "last": keep the last epoch's weights; "best_validation": the epoch of least validation loss (needs the
    # split's validation sequences)
    checkpoint: Checkpoint
    # Epochs of one modality where it differs from ``epochs`` (e.g. the fused network, which starts from trained
    # encoders); empty: every modality trains ``epochs``
    modality_epochs: dict[str, int]
    # Where the fused network starts. "encoders" (the paper): every encoder from its trained single-modality
    # network, the pose LSTM and head fresh. "rgbd" (a deviation): as the trained rgbd network, its encoders,
    # pose LSTM and head, the IMU's inputs to the pose LSTM at zero, plus the trained IMU encoder
    fused_init: FusedInit
    # Compile the training step with XLA (Keras' ``jit_compile``). Keras' own "auto" leaves XLA off on a machine
    # without accelerators; on the study's 2-core CPUs a step ran 15-25 % faster with it (REPRODUCE.md section 11)
    jit_compile: bool
    # With checkpoint = "best_validation", for a network that starts from trained ones (rgbd, fused): the
    # starting weights are kept if their validation ATE is not above the best epoch's (training then never leaves
    # such a network worse on the validation trajectories than it started)
    checkpoint_start: bool
    # Encoders of the single-modality networks started from ``paper-repro pretrain``'s weights (``pretrain.out_dir``;
    # a deviation): "rgb", "depth". Empty (the paper): every network from random weights
    pretrained_encoders: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class PretrainConfig:
    """``paper-repro pretrain`` (paper_repro.pretrain): each listed encoder learns the exact optical flow of frame
    pairs of the training sequences with a FlowNetS-style decoder, before any pose training (a deviation: the
    paper trains from scratch; DeepVO starts from FlowNetS). ``train.pretrained_encoders`` then starts the
    single-modality networks' encoders from the weights written to ``out_dir``."""

    modalities: tuple[str, ...]  # encoders pretrained: "rgb" (two stacked frames), "depth" (two depth maps)
    out_dir: str  # <modality>_encoder.weights.h5, history, summary.json and MANIFEST.sha256
    frame_steps: tuple[int, ...]  # pairs this many 10 Hz frames apart (larger steps: larger flows)
    both_ways: bool  # each pair also backwards (the flow back from the second frame's depth)
    output_stride: int  # the finest flow predicted (FlowNetS: 4)
    decoder_channels: int  # channels of each up-convolution
    scale_weights: tuple[float, ...]  # loss weight of each predicted flow, coarse to fine
    epochs: int
    batch_size: int
    learning_rate: float
    seed: int
    flip_prob: float  # mirror the pair left-right (flow u negated)
    brightness: float  # gain drawn from [1 - b, 1 + b] per pair
    noise_sigma: float  # Gaussian noise per pixel, 8-bit levels (rgb) or this / 255 * 10 m (depth: none if 0)


@dataclasses.dataclass(frozen=True)
class PredictConfig:
    results_root: str  # results/<experiment>/...
    batch_size: int
    dtype_policy: PredictDTypePolicy  # "trained" (the model's own policy), a DTypePolicy, or "bfloat16" (cast once)


@dataclasses.dataclass(frozen=True)
class BaselineConfig:
    opencv_rate_hz: float  # frame rate of the OpenCV odometry baseline (10 = the networks' frames; 30 = all)
    # The classical flow-depth baselines (paper_repro.baselines.flow_depth, "flow_depth" and "flow_depth_gyro"; no
    # learning): DIS optical flow of each 10 Hz pair on the full frames (flow_*: the preset, and DIS's finest level,
    # gradient and refinement iterations, none the preset's own), resized to flow_depth_image_height x
    # flow_depth_image_width, each pair's motion solved from it and the first frame's depth by least squares
    # (prior_*: pixels with less depth and this close to the edge left out, reweighted this many times against
    # outliers, residuals below the floor alike, then prior_iterations Gauss-Newton steps on the exact rigid model,
    # after prior_warps passes against the second frame warped back, DIS at prior_warp_finest_scale there, none:
    # flow_finest_scale's); "flow_depth_gyro" then puts each pair through the gyro gate at gyro_gate_deg.
    # The four ``| None`` keys default to None, the preset's (or flow_finest_scale's) own: TOML has no null, so an
    # absent key is how a config leaves one unset (and the resolved config.toml omits it).
    flow_depth_image_height: int
    flow_depth_image_width: int
    flow_preset: FlowPreset
    flow_finest_scale: int | None = dataclasses.field(default=None, kw_only=True)
    flow_gradient_iterations: int | None = dataclasses.field(default=None, kw_only=True)
    flow_refinement_iterations: int | None = dataclasses.field(default=None, kw_only=True)
    prior_min_depth_m: float
    prior_border_px: int
    prior_reweights: int
    prior_residual_floor_px: float
    prior_iterations: int
    prior_warps: int
    prior_warp_finest_scale: int | None = dataclasses.field(default=None, kw_only=True)
    gyro_gate_deg: float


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
    # Whether the fused network's ATE (median over seeds) must be below zero motion's on every synthetic test
    # sequence (a failure if not); false: the comparison is reported as a line only.
    require_fused_below_zero: bool


@dataclasses.dataclass(frozen=True)
class BudgetConfig:
    """``paper-repro budget``: the per-frame accuracy an ATE goal needs (paper_repro.report.budget)."""

    goal_ate_m: dict[str, float]  # test sequence -> the ATE goal it is judged against (none: no budget)
    rotation_rpe_deg: tuple[float, ...]  # [min, max] of the per-frame rotation RPE grid (log-spaced)
    translation_rpe_m: tuple[float, ...]  # [min, max] of the per-frame translation RPE grid
    grid_points: int  # points of each grid
    draws: int  # perturbed trajectories per grid point
    seed: int  # of the perturbations (with the sequence's name)


@dataclasses.dataclass(frozen=True)
class CalibrateConfig:
    """``paper-repro calibrate``: gains of each network's per-pair motion fitted on its split's validation sequences
    (paper_repro.scoring.gains; a deviation). Each calibrated network's test trajectory is written beside its raw one
    as the method ``<modality>_cal``."""

    modalities: tuple[str, ...]  # the networks calibrated; none: no calibration (the paper)
    min_gain: float  # a component whose fitted gain is below this keeps a divisor of 1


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
    # Where the rgbd and fused networks join RGB and depth: "late" (the paper: two CNNs, features joined after
    # conv6) or "early" (a deviation: one CNN, rgb_layers, on both stacked; its rgbd network trains from scratch and
    # initialises the fused one). early_depth_scale: depth in metres x this beside the mean-subtracted RGB levels.
    rgbd_fusion: RGBDFusion
    early_depth_scale: float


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
    budget: BudgetConfig
    calibrate: CalibrateConfig
    pretrain: PretrainConfig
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
