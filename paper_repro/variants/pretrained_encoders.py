"""``train.pretrained_encoders`` with ``[pretrain]``: these encoders start from pretrained weights, not random ones.

The networks of the listed encoders (rgb, depth). ``paper-repro pretrain`` (:mod:`paper_repro.pretrain.run`, which
imports the file names from here) teaches each encoder the exact optical flow of frame pairs and writes it into
``pretrain.out_dir``; the training of a listed network loads it (:func:`load_pretrained_encoder`) before anything
else starts its weights, and its run's training key holds the ``[pretrain]`` section. No TensorFlow import here:
pretraining sits above training, which never imports it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from paper_repro.atomic import sha256_file
from paper_repro.errors import PaperReproError
from paper_repro.variants.base import Deviation, Variant

if TYPE_CHECKING:
    from paper_repro.config import ExperimentConfig

WEIGHTS_NAME = "{}_encoder.weights.h5"
MANIFEST = "MANIFEST.sha256"


def encoder_weights_path(cfg: ExperimentConfig, modality: str) -> Path:
    """Where ``paper-repro pretrain`` writes ``modality``'s encoder, and where training reads it."""
    if not cfg.pretrain.out_dir:
        raise PaperReproError(
            f"{cfg.path}: train.pretrained_encoders lists {modality!r}, but pretrain.out_dir is empty; "
            "name the folder of the pretrained encoders"
        )
    return Path(cfg.pretrain.out_dir) / WEIGHTS_NAME.format(modality)


def load_pretrained_encoder(cfg: ExperimentConfig, model, modality: str) -> Path:
    """Load ``modality``'s pretrained encoder weights into the odometry network ``model`` (by the encoder's name),
    after checking them against the manifest; a clear error where they are missing."""
    path = encoder_weights_path(cfg, modality)
    if not path.is_file():
        raise PaperReproError(
            f"{path}: no pretrained {modality} encoder; make it first: "
            f"`paper-repro pretrain --experiment {cfg.path}` (make pretrain EXP=...)"
        )
    manifest = path.parent / MANIFEST
    if manifest.is_file():
        listed: dict[str, str] = {}
        for line in manifest.read_text().splitlines():
            digest, _, name = line.partition("  ")
            listed[name] = digest
        if listed.get(path.name) not in (None, sha256_file(path)):
            raise PaperReproError(f"{path}: sha256 differs from {manifest}; pretrain again or restore the file")
    model.get_layer(f"{modality}_encoder").load_weights(str(path))
    return path


class PretrainedEncoders(Variant):
    name = "pretrained_encoders"
    config_keys = ("train.pretrained_encoders", "pretrain")
    deviation = Deviation(
        "train.pretrained_encoders",
        lambda c: getattr(c.train, "pretrained_encoders", ()),
        "these encoders start from pretrained weights (paper-repro pretrain), not random ones",
    )

    def active(self, cfg) -> bool:
        return bool(cfg.train.pretrained_encoders)

    def networks(self, cfg) -> tuple[str, ...]:
        return tuple(cfg.train.pretrained_encoders)

    def training_key(self, cfg, modality: str | None, settings: dict, resolved: Mapping) -> None:
        if modality is None or modality in cfg.train.pretrained_encoders:  # the encoder starts from [pretrain]'s
            settings["pretrain"] = resolved.get("pretrain", {})

    def start_network(self, cfg, model, modality: str) -> str | None:
        return f"started the {modality} encoder from {load_pretrained_encoder(cfg, model, modality)}"


VARIANT = PretrainedEncoders()
