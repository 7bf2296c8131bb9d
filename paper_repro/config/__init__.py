"""Experiment configs: ``experiments/*.toml`` with ``base = "..."`` inheritance, read into frozen dataclasses.

Every hyperparameter lives in a TOML file, never in code: the dataclasses of :mod:`~paper_repro.config.schema`
declare only names and types, and ``experiments/base.toml`` gives every value. A profile names its parent with
``base = "base.toml"`` (relative to itself); tables merge key by key, arrays and scalars replace, and
``[splits]`` (a named collection) replaces the parent's as a whole (:mod:`~paper_repro.config.loader`).
Unknown keys, missing keys, wrong types and values out of range (every float must be finite; counts, rates,
sizes, probabilities and choices are checked per key, see :data:`~paper_repro.config.rules.RULES`) raise
:class:`~paper_repro.errors.ConfigError` naming the file and the dotted key. ``--set section.key=value`` on the
command line overrides a value (TOML syntax). :mod:`~paper_repro.config.dump` writes a config back as TOML.

Relative paths inside a config are relative to the folder the kit is run from (the repository root
for the Make targets).

Loading a config imports neither TensorFlow nor scipy.
"""

from paper_repro.config.choices import (
    CAMERA_NAMES,
    CHECKPOINTS,
    DTYPE_POLICIES,
    FEATURE_REDUCTIONS,
    FLOW_PRESETS,
    FUSED_INITS,
    INFERENCE_POLICIES,
    MOTION_KINDS,
    RGBD_FUSIONS,
    ROLES,
    ROTATIONS,
    SOURCES,
    STRATEGIES,
    CameraName,
    Checkpoint,
    DTypePolicy,
    FeatureReduction,
    InferencePolicy,
    MotionKind,
    PredictDTypePolicy,
    RGBDFusion,
    Role,
    Rotation,
    Source,
    Strategy,
)
from paper_repro.config.deviations import method_deviations
from paper_repro.config.dump import (
    config_to_dict,
    dump_experiment,
    write_resolved,
)
from paper_repro.config.loader import (
    REPLACED_TABLES,
    load_experiment,
    parse_override,
)
from paper_repro.config.rules import (
    COUNT,
    NAME,
    NON_EMPTY,
    NON_NEGATIVE,
    PAIRS,
    POSITIVE,
    PROBABILITY,
    RULES,
    VECTORS,
    Rule,
    is_path_component,
)
from paper_repro.config.schema import (
    INTERNAL,
    AugmentConfig,
    BaselineConfig,
    CheckConfig,
    ConvLayerConfig,
    DataConfig,
    EvaluateConfig,
    ExperimentConfig,
    Figure5Config,
    IMUConfig,
    ModelConfig,
    PredictConfig,
    SplitConfig,
    TrainConfig,
)
from paper_repro.config.synth_schema import (
    MotionConfig,
    SynthConfig,
    SynthSceneConfig,
    SynthSensorConfig,
    SynthSequenceConfig,
    SynthTexturePoolsConfig,
)

__all__ = [
    "method_deviations",
    "Source",
    "Rotation",
    "Strategy",
    "Checkpoint",
    "FeatureReduction",
    "DTypePolicy",
    "InferencePolicy",
    "PredictDTypePolicy",
    "RGBDFusion",
    "MotionKind",
    "CameraName",
    "Role",
    "SOURCES",
    "ROTATIONS",
    "STRATEGIES",
    "CHECKPOINTS",
    "FLOW_PRESETS",
    "FUSED_INITS",
    "FEATURE_REDUCTIONS",
    "DTYPE_POLICIES",
    "INFERENCE_POLICIES",
    "MOTION_KINDS",
    "RGBD_FUSIONS",
    "CAMERA_NAMES",
    "ROLES",
    "INTERNAL",
    "DataConfig",
    "IMUConfig",
    "SynthSequenceConfig",
    "SynthSceneConfig",
    "SynthSensorConfig",
    "SynthTexturePoolsConfig",
    "MotionConfig",
    "SynthConfig",
    "SplitConfig",
    "AugmentConfig",
    "TrainConfig",
    "PredictConfig",
    "BaselineConfig",
    "Figure5Config",
    "CheckConfig",
    "EvaluateConfig",
    "ConvLayerConfig",
    "ModelConfig",
    "ExperimentConfig",
    "COUNT",
    "NAME",
    "NON_EMPTY",
    "NON_NEGATIVE",
    "PAIRS",
    "POSITIVE",
    "PROBABILITY",
    "RULES",
    "VECTORS",
    "Rule",
    "is_path_component",
    "REPLACED_TABLES",
    "load_experiment",
    "parse_override",
    "config_to_dict",
    "dump_experiment",
    "write_resolved",
]
