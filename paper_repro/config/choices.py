"""The config's choices: each ``Literal`` is the one list of its values, checked at load (``loader._build``).

Kept in the config (:mod:`paper_repro.config` and :mod:`~paper_repro.config.schema` offer them) so that loading
a config imports neither TensorFlow nor scipy. The modules above the config take their tuples from here (models,
distribute, motion, report); the few below it (geometry, tum.sequences, texture_pools, baselines.flow) keep their
own, and tests/test_safety.py checks every Literal against its module's.
"""

from __future__ import annotations

import typing
from typing import Literal

Source = Literal["tum", "synthetic"]
Rotation = Literal["rotvec", "euler"]  # paper_repro.geometry.ROTATION_PARAMETERISATIONS
Strategy = Literal["default", "mirrored", "multi_worker"]  # paper_repro.train.distribute
Checkpoint = Literal["last", "best_validation"]
LossScale = Literal["physical", "standardized"]  # paper_repro.train.keras_objects.PoseLoss
FusedInit = Literal["encoders", "rgbd"]  # paper_repro.train.networks
FeatureReduction = Literal["flatten", "avgpool"]  # paper_repro.models.odometry
RGBDFusion = Literal["late", "early"]  # paper_repro.models.odometry
FlowPreset = Literal["ultrafast", "fast", "medium"]  # DIS optical flow presets (paper_repro.baselines.flow)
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
LOSS_SCALES: tuple[str, ...] = typing.get_args(LossScale)
FUSED_INITS: tuple[str, ...] = typing.get_args(FusedInit)
FEATURE_REDUCTIONS: tuple[str, ...] = typing.get_args(FeatureReduction)
RGBD_FUSIONS: tuple[str, ...] = typing.get_args(RGBDFusion)
FLOW_PRESETS: tuple[str, ...] = typing.get_args(FlowPreset)
DTYPE_POLICIES: tuple[str, ...] = typing.get_args(DTypePolicy)
INFERENCE_POLICIES: tuple[str, ...] = typing.get_args(InferencePolicy)
MOTION_KINDS: tuple[str, ...] = typing.get_args(MotionKind)
CAMERA_NAMES: tuple[str, ...] = typing.get_args(CameraName)
ROLES: tuple[str, ...] = typing.get_args(Role)
