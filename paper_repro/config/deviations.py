"""The paper's method choices an experiment departs from, in words, for the reports (Table II's header).

Each selectable deviation (REPRODUCE.md section 7) is a config choice whose schema default is the paper's:
the RGB input, where fusion happens, where the fused network starts, pairs of frames further apart, a motion prior
the networks correct, the gyro gate on it, and keeping a network's start.
"""

from __future__ import annotations

import dataclasses

from paper_repro.config.schema import AugmentConfig, DataConfig, ExperimentConfig, ModelConfig, TrainConfig

# (section, field) -> what the deviation does, told to a reader of Table II
_DESCRIPTIONS = {
    ("data", "rgb_input"): "the RGB network sees the optical flow of each frame pair, not the two frames",
    ("model", "rgbd_fusion"): "RGB and depth are stacked into one CNN, not joined after two",
    ("train", "fused_init"): "the fused network starts as the trained RGB-D network, not from the single encoders",
    ("augment", "frame_steps"): "training pairs also span frames further apart than consecutive",
    ("model", "motion_prior"): (
        "the RGB-D and fused networks correct each pair's least-squares motion from its flow and depth, "
        "not predict the whole motion"
    ),
    ("model", "prior_gyro_gate_deg"): (
        "the fused network's prior is checked against the gyro: a pair whose prior turns more than this many "
        "degrees from the gyro's rotation takes the gyro's rotation and its neighbours' translation"
    ),
    ("train", "checkpoint_start"): (
        "a network started from trained ones keeps its starting weights unless training lowers its validation ATE"
    ),
}
_SCHEMAS = {"data": DataConfig, "model": ModelConfig, "train": TrainConfig, "augment": AugmentConfig}


def _paper_value(section: str, name: str):
    field = next(f for f in dataclasses.fields(_SCHEMAS[section]) if f.name == name)
    return field.default


def _value(cfg: ExperimentConfig, section: str, name: str):
    holder = cfg.train.augment if section == "augment" else getattr(cfg, section)
    return getattr(holder, name)


def method_deviations(cfg: ExperimentConfig) -> list[str]:
    """One line per paper method choice ``cfg`` departs from: the setting, its value, and what it does."""
    lines = []
    for (section, name), text in _DESCRIPTIONS.items():
        value, paper = _value(cfg, section, name), _paper_value(section, name)
        if value != paper:
            key = f"train.augment.{name}" if section == "augment" else f"{section}.{name}"
            if isinstance(value, bool):
                shown = str(value).lower()
            elif isinstance(value, int | float):
                shown = f"{value:g}"
            else:
                shown = f'"{value}"' if isinstance(value, str) else str(list(value))
            lines.append(f"{key} = {shown}: {text}")
    return lines
