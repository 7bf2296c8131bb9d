"""A trained network of an experiment, loaded from its run (``runs/``) or the shipped copy (``results/``)."""

from __future__ import annotations

import keras

from paper_repro import models  # noqa: F401  (importing paper_repro.models registers the kit's layers for load_model)
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.scoring.shipped_weights import trained_model_path


def load_trained(cfg: ExperimentConfig, split: str, modality: str, seed: int):
    """The trained ``model.keras`` of a run, or a clear error naming the run and how to make it."""
    path = trained_model_path(cfg, split, modality, seed)  # runs/ first, then the shipped copy under results/
    if not path.is_file():
        target = {"rgb": "train-rgb", "depth": "train-depth", "imu": "train-imu"}.get(modality, f"train-{modality}")
        raise PaperReproError(
            f"no trained {modality} model at {path}; train it first: "
            f"`paper-repro train --experiment <config> --split {split} --modality {modality}` (make {target})"
        )
    return keras.models.load_model(path, compile=False)
