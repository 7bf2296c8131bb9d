"""The paper's networks in Keras 3: Table I RGB encoder, depth encoder, IMU encoder, pose LSTM, fused model.

Importing this package registers every class with Keras (package ``paper_repro``), so
``keras.models.load_model("model.keras")`` needs no ``custom_objects``.
"""

from paper_repro.modalities import MODALITIES, MODALITY_INPUTS
from paper_repro.models.base import DTYPE_POLICIES, INFERENCE_POLICIES, PaperModel
from paper_repro.models.encoders import ConvEncoder, DepthEncoder, IMUEncoder, RGBEncoder, conv_layer_specs
from paper_repro.models.inference import INFERENCE_DTYPES, InferenceNetwork
from paper_repro.models.layers import ChannelNormalization, FoldTime, UnfoldTime
from paper_repro.models.odometry import (
    ENCODER_NAMES,
    FEATURE_REDUCTIONS,
    NetworkSpec,
    OdometryModel,
    build_model,
    imu_samples_per_step,
    initialize_from_pretrained,
    initialize_pose_from,
    set_input_statistics,
    with_dtype_policy,
)
from paper_repro.models.streaming import StreamingOdometry

__all__ = [
    "DTYPE_POLICIES",
    "ENCODER_NAMES",
    "INFERENCE_DTYPES",
    "INFERENCE_POLICIES",
    "FEATURE_REDUCTIONS",
    "MODALITIES",
    "MODALITY_INPUTS",
    "ChannelNormalization",
    "ConvEncoder",
    "DepthEncoder",
    "FoldTime",
    "IMUEncoder",
    "InferenceNetwork",
    "NetworkSpec",
    "OdometryModel",
    "PaperModel",
    "RGBEncoder",
    "StreamingOdometry",
    "UnfoldTime",
    "build_model",
    "conv_layer_specs",
    "imu_samples_per_step",
    "with_dtype_policy",
    "initialize_from_pretrained",
    "initialize_pose_from",
    "set_input_statistics",
]
