"""The one description of the odometry network, read by the Keras model and by the inference path.

Two levels:

- :class:`NetworkSpec`: what the config says, the arguments of :class:`~paper_repro.models.OdometryModel`
  (the modality, the layer lists, the LSTM sizes, the image size ...), validated once; a saved model's config is
  these fields.
- :class:`NetworkGraph` (``spec.graph()``): the network stage by stage, each stage naming its layers: the image
  inputs and their mean subtraction, the convolution branches (which inputs they stack, their layers as
  :class:`ConvStep`, the feature reduction), the IMU branch, and the pose stage (the stacked pose LSTM, the head
  and the de-standardisation). :class:`~paper_repro.models.OdometryModel` builds its Keras layers by iterating
  the graph (:mod:`paper_repro.models.odometry`), and :class:`~paper_repro.models.InferenceNetwork` reads the
  weights of those layers by the graph's names and computes the same stages in raw TensorFlow
  (:mod:`paper_repro.models.inference`). A change to the graph is made here, once; a new kind of stage needs
  its Keras layer and its inference computation.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from paper_repro.config.schema import FEATURE_REDUCTIONS, RGBD_FUSIONS
from paper_repro.errors import ModelError
from paper_repro.modalities import MODALITIES, MODALITY_INPUTS
from paper_repro.models.base import check_positive_int

RGB_CHANNELS = 6  # two RGB frames stacked
DEPTH_CHANNELS = 2  # two depth maps stacked
POSE_SIZE = 6  # [tx ty tz r1 r2 r3]
IMU_CHANNELS = 6  # [ax ay az gx gy gz]
IMAGE_CHANNELS: dict[str, int] = {"rgb": RGB_CHANNELS, "depth": DEPTH_CHANNELS}

# Layer names in the odometry model, used by set_input_statistics, initialize_from_pretrained and the inference path.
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

__all__ = [
    "ENCODER_NAMES",
    "STATISTICS_NAMES",
    "ConvBranch",
    "ConvStep",
    "IMUBranch",
    "ImageInput",
    "NetworkGraph",
    "NetworkSpec",
    "PoseStage",
    "check_modality",
    "conv_layer_specs",
    "conv_steps",
]


_LAYER_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_SPEC_KEYS = ("name", "kernel", "stride", "channels")


def conv_layer_specs(layers: Sequence[Any], key: str) -> list[dict]:
    """Validate a convolution layer list and return it as plain dicts ``{name, kernel, stride, channels}``.

    ``layers`` holds mappings or objects with those attributes (``paper_repro.config.ConvLayerConfig``);
    ``key`` names the list in messages (``model.rgb_layers``).
    """
    if isinstance(layers, str | bytes | Mapping) or not isinstance(layers, Sequence) or len(layers) == 0:
        raise ModelError(f"{key} must be a non-empty list of convolution layers. Received: {key}={layers!r}")
    specs = []
    for i, layer in enumerate(layers):
        where = f"{key}[{i}]"
        if isinstance(layer, Mapping):
            spec = dict(layer)
        else:
            spec = {k: getattr(layer, k) for k in _SPEC_KEYS if hasattr(layer, k)}
        missing = [k for k in _SPEC_KEYS if k not in spec]
        extra = sorted(set(spec) - set(_SPEC_KEYS))
        if missing or extra:
            raise ModelError(
                f"{where} must have exactly the keys {', '.join(_SPEC_KEYS)}"
                f"{'; missing ' + ', '.join(missing) if missing else ''}"
                f"{'; unknown ' + ', '.join(extra) if extra else ''}. Received: {layer!r}"
            )
        name = spec["name"]
        if not isinstance(name, str) or not _LAYER_NAME.match(name):
            raise ModelError(
                f"{where}.name must be a letter followed by letters, digits or underscores. Received: name={name!r}"
            )
        for field in ("kernel", "stride", "channels"):
            check_positive_int(spec[field], f"{where}.{field}")
        specs.append({k: spec[k] for k in _SPEC_KEYS})
    names = [s["name"] for s in specs]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ModelError(f"{key} layer names must be unique. Received: {duplicated[0]!r} more than once in {names}")
    return specs


def total_stride(specs: Sequence[Mapping]) -> int:
    return math.prod(s["stride"] for s in specs)


def check_modality(modality: str) -> str:
    if modality not in MODALITIES:
        raise ModelError(f"modality must be one of {', '.join(MODALITIES)}. Received: modality={modality!r}")
    return modality


@dataclasses.dataclass(frozen=True)
class ConvStep:
    """One convolution of an encoder and the layers after it: "same" padding, batch normalisation (when on), then
    a ReLU on every layer but the last (the paper: "all of them are followed by a ReLU except Conv6")."""

    name: str
    kernel: int
    stride: int
    channels: int
    batch_norm: str | None  # the BatchNormalization layer's name; None: none (the convolution has a bias)
    relu: str | None  # the ReLU layer's name; None on the last layer


def conv_steps(layers: Sequence[Mapping], batch_norm: bool) -> tuple[ConvStep, ...]:
    """The steps of a validated layer list (:func:`~paper_repro.models.encoders.conv_layer_specs`)."""
    return tuple(
        ConvStep(
            name=spec["name"],
            kernel=spec["kernel"],
            stride=spec["stride"],
            channels=spec["channels"],
            batch_norm=f"{spec['name']}_bn" if batch_norm else None,
            relu=f"{spec['name']}_relu" if i < len(layers) - 1 else None,
        )
        for i, spec in enumerate(layers)
    )


def imu_lstm_names(layers: int) -> tuple[str, ...]:
    """The IMU encoder's LSTM layers, ``lstm_1`` ... (inside the encoder: ``imu_encoder/lstm_1``)."""
    return tuple(f"lstm_{i + 1}" for i in range(layers))


@dataclasses.dataclass(frozen=True)
class ImageInput:
    """An image input ``(batch, T, H, W, channels)``; the RGB one has the training set's mean subtracted."""

    name: str  # the input's name: "rgb" or "depth"
    height: int
    width: int
    channels: int
    mean: str | None  # the ChannelNormalization layer (mean only, 3 channels x 2 frames); None: none
    mean_groups: int = 2  # the frames stacked on channels, each with the same 3-channel mean

    @property
    def mean_name(self) -> str:
        return f"{self.name}_mean"


@dataclasses.dataclass(frozen=True)
class ConvBranch:
    """A CNN over one frame pair per step, its last map reduced to the branch's feature vector."""

    key: str  # "rgb", "depth", or "rgbd" (early fusion); names the fold, reduction and unfold layers
    stack: tuple[str, ...]  # the prepared image inputs stacked on channels, in order
    depth_scale: float | None  # early fusion: the depth maps x this before the stack (layer "depth_scale")
    encoder: str  # the encoder's layer name
    layers: tuple[dict, ...]  # {name, kernel, stride, channels}, validated
    batch_norm: bool
    input_channels: int
    reduction: str  # "flatten" or "avgpool"
    image_height: int
    image_width: int

    @property
    def steps(self) -> tuple[ConvStep, ...]:
        return conv_steps(self.layers, self.batch_norm)

    def scale_of(self, key: str) -> float | None:
        """The factor input ``key`` is multiplied by before the stack (early fusion's depth), or None."""
        return self.depth_scale if key == "depth" else None

    @property
    def reference(self) -> str:
        """The input whose batch and time sizes the features unfold to."""
        return self.stack[0]

    def map_size(self) -> tuple[int, int, int]:
        """The last map's ``(height, width, channels)``: "same" padding, so each stride divides (rounding up)."""
        h, w = self.image_height, self.image_width
        for step in self.steps:
            h, w = -(-h // step.stride), -(-w // step.stride)
        return h, w, self.layers[-1]["channels"]

    def features(self) -> int:
        h, w, c = self.map_size()
        return h * w * c if self.reduction == "flatten" else c


@dataclasses.dataclass(frozen=True)
class IMUBranch:
    """The IMU input ``(batch, T, samples, 6)``, standardised, through a stacked LSTM; its last hidden state."""

    name: str  # the input's name
    normalization: str  # the ChannelNormalization layer (mean and std)
    encoder: str
    units: int
    layers: int
    samples: int

    @property
    def lstm_names(self) -> tuple[str, ...]:
        return imu_lstm_names(self.layers)

    def features(self) -> int:
        return self.units


@dataclasses.dataclass(frozen=True)
class PoseStage:
    """Concatenated features -> dropout -> stacked LSTM (return sequences) -> dropout -> float32 dense head
    predicting the standardised motion -> de-standardisation by the training targets' statistics."""

    units: tuple[int, ...]  # per pose LSTM layer
    dropout: float
    head: str = "pose_head"
    statistics: str = STATISTICS_NAMES["pose"]
    size: int = POSE_SIZE

    @property
    def lstm_names(self) -> tuple[str, ...]:
        return tuple(f"pose_lstm_{i + 1}" for i in range(len(self.units)))


@dataclasses.dataclass(frozen=True)
class NetworkGraph:
    """The network stage by stage (see the module doc). Features are concatenated in the order of ``convs`` then
    ``imu``."""

    images: tuple[ImageInput, ...]
    convs: tuple[ConvBranch, ...]
    imu: IMUBranch | None
    pose: PoseStage

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.images) + ((self.imu.name,) if self.imu else ())

    def step_shape(self, name: str) -> tuple[int, ...]:
        """One step of input ``name``: ``(H, W, channels)`` of an image input, ``(samples, 6)`` of the IMU."""
        if self.imu is not None and name == self.imu.name:
            return (self.imu.samples, IMU_CHANNELS)
        image = next(i for i in self.images if i.name == name)
        return (image.height, image.width, image.channels)

    def feature_sizes(self) -> dict[str, int]:
        """Each branch's feature count, in concatenation order."""
        sizes = {b.key: b.features() for b in self.convs}
        if self.imu is not None:
            sizes[self.imu.name] = self.imu.features()
        return sizes


def _number(value: Any, name: str, check, expected: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not check(value):
        raise ModelError(f"{name} must be {expected}. Received: {name}={value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class NetworkSpec:
    """The network's arguments (see :class:`~paper_repro.models.OdometryModel` for each), validated.

    The layer lists are kept as validated dicts, each used only when the modality has that input but always
    checked. :meth:`graph` gives the stages both the Keras model and the inference path are built from.
    """

    modality: str
    rgb_layers: Sequence[Any]
    depth_layers: Sequence[Any]
    batch_norm: bool
    feature_reduction: str
    imu_lstm_units: int
    imu_lstm_layers: int
    pose_lstm_units: int
    pose_lstm_layers: int
    dropout: float
    image_height: int
    image_width: int
    imu_samples: int
    rgbd_fusion: str = "late"
    early_depth_scale: float = 1.0

    def __post_init__(self):
        check_modality(self.modality)
        if self.rgbd_fusion not in RGBD_FUSIONS:
            raise ModelError(
                f"rgbd_fusion must be one of {', '.join(RGBD_FUSIONS)}. Received: rgbd_fusion={self.rgbd_fusion!r}"
            )
        scale = _number(self.early_depth_scale, "early_depth_scale", lambda v: v > 0, "a positive number")
        object.__setattr__(self, "early_depth_scale", scale)
        object.__setattr__(self, "rgb_layers", tuple(conv_layer_specs(self.rgb_layers, "model.rgb_layers")))
        object.__setattr__(self, "depth_layers", tuple(conv_layer_specs(self.depth_layers, "model.depth_layers")))
        if self.feature_reduction not in FEATURE_REDUCTIONS:
            raise ModelError(
                f"feature_reduction must be one of {', '.join(FEATURE_REDUCTIONS)}. "
                f"Received: feature_reduction={self.feature_reduction!r}"
            )
        for name in ("pose_lstm_units", "pose_lstm_layers", "imu_samples"):
            check_positive_int(getattr(self, name), name)
        dropout = _number(self.dropout, "dropout", lambda v: 0.0 <= v < 1.0, "a number in [0, 1)")
        object.__setattr__(self, "dropout", dropout)

    @classmethod
    def from_config(
        cls, model_cfg: Any, *, image_height: int, image_width: int, imu_samples: int, modality: str
    ) -> NetworkSpec:
        """The spec of ``modality`` from the ``[model]`` config section (a :class:`paper_repro.config.ModelConfig`),
        the image size of ``[data]`` and the IMU samples per step."""
        check_modality(modality)
        taken = {f.name for f in dataclasses.fields(cls)} - {"modality", "image_height", "image_width", "imu_samples"}
        return cls(
            modality=modality,
            image_height=image_height,
            image_width=image_width,
            imu_samples=imu_samples,
            **{name: getattr(model_cfg, name) for name in taken},
        )

    def arguments(self) -> dict[str, Any]:
        """The fields as a saved model's config holds them (layer lists as lists of dicts)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(NetworkSpec)}
        return values | {k: [dict(s) for s in values[k]] for k in ("rgb_layers", "depth_layers")}

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(MODALITY_INPUTS[self.modality])

    def _branch(self, key: str, stack: tuple[str, ...], layers: Sequence[dict], scale: float | None = None):
        return ConvBranch(
            key=key,
            stack=stack,
            depth_scale=scale,
            encoder=ENCODER_NAMES[key],
            layers=tuple(layers),
            batch_norm=self.batch_norm,
            input_channels=sum(IMAGE_CHANNELS[k] for k in stack),
            reduction=self.feature_reduction,
            image_height=self.image_height,
            image_width=self.image_width,
        )

    def graph(self) -> NetworkGraph:
        """The network's stages (the module doc): one CNN per image input ("late" fusion, the paper) or one over
        both stacked ("early"), the IMU LSTM, and the pose stage."""
        used = MODALITY_INPUTS[self.modality]
        names = [key for key in IMAGE_CHANNELS if key in used]
        images = tuple(
            ImageInput(
                key,
                self.image_height,
                self.image_width,
                IMAGE_CHANNELS[key],
                mean=STATISTICS_NAMES["rgb"] if key == "rgb" else None,
            )
            for key in names
        )
        if self.rgbd_fusion == "early" and len(names) == 2:
            convs = (self._branch("rgbd", ("rgb", "depth"), self.rgb_layers, self.early_depth_scale),)
        else:
            convs = tuple(self._branch(k, (k,), self.depth_layers if k == "depth" else self.rgb_layers) for k in names)
        imu = None
        if "imu" in used:
            imu = IMUBranch(
                "imu",
                STATISTICS_NAMES["imu"],
                ENCODER_NAMES["imu"],
                self.imu_lstm_units,
                self.imu_lstm_layers,
                self.imu_samples,
            )
        pose = PoseStage(units=(self.pose_lstm_units,) * self.pose_lstm_layers, dropout=self.dropout)
        return NetworkGraph(images=images, convs=convs, imu=imu, pose=pose)
