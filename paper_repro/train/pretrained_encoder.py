"""Where the pretrained encoders live and how an odometry network loads one (no TensorFlow import here).

Written by :mod:`paper_repro.pretrain.run` (``paper-repro pretrain``, which imports the file names from here), read by
the training (``train.pretrained_encoders``): pretraining sits above training, which never imports it.
"""

from __future__ import annotations

from pathlib import Path

from paper_repro.atomic import sha256_file
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError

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
