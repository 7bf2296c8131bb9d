"""``paper-repro calibrate``: fit each trained network's per-pair gains on its split's validation sequences and
write them to ``calibration.json`` beside its model (:mod:`paper_repro.scoring.gains`); ``predict`` then writes the
calibrated test trajectory beside the raw one.

Only the split's validation sequences are read: the test sequences never enter a calibration.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from paper_repro.atomic import atomic_write_text, sha256_file
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.geometry import pose_to_vector
from paper_repro.memory import release_memory
from paper_repro.modalities import check_modality
from paper_repro.paths import weights_dir
from paper_repro.predict.run import split_prediction
from paper_repro.scoring.gains import AXES, Calibration, calibration_path, fit_gains
from paper_repro.scoring.motion_scores import paired_motions
from paper_repro.scoring.shipped_weights import trained_model_path, write_manifest
from paper_repro.tum.files import read_groundtruth
from paper_repro.tum.layout import sequence_dir

_logger = logging.getLogger(__name__)


def validation_motions(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(est, true): (P, 6) per-pair motions of the trained network over every validation sequence of ``split``."""
    sequences = cfg.split(split).validation
    if not sequences:
        raise PaperReproError(
            f"split {split!r} of {cfg.path or cfg.name} has no validation sequences; a calibration is fitted on them "
            "(splits.<name>.validation)"
        )
    est_all, true_all = [], []
    for sequence in sequences:
        est = split_prediction(cfg, split, sequence, modality, seed)[0].trajectory
        gt = read_groundtruth(sequence_dir(cfg.data.root, sequence) / "groundtruth.txt")
        _, _, est_rel, true_rel = paired_motions(gt, est)
        est_all.append(pose_to_vector(est_rel))
        true_all.append(pose_to_vector(true_rel))
    return np.concatenate(est_all), np.concatenate(true_all)


def calibrate(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    """Fit and write the calibration of one trained network; returns the ``calibration.json`` written."""
    check_modality(modality)
    model_file = trained_model_path(cfg, split, modality, seed)
    est, true = validation_motions(cfg, split, modality, seed)
    gains, fitted = fit_gains(est, true, cfg.calibrate.min_gain)
    calibration = Calibration(
        tuple(float(g) for g in gains),
        tuple(float(g) for g in fitted),
        cfg.calibrate.min_gain,
        len(est),
        tuple(cfg.split(split).validation),
        sha256_file(model_file),
    )
    record = {**calibration.to_dict(), "model": str(model_file)}
    path = atomic_write_text(calibration_path(model_file), json.dumps(record, indent=1) + "\n")
    kept = ["" if g == d else "(kept 1)" for g, d in zip(fitted, gains, strict=True)]
    shown = " ".join(f"{a} {g:.2f}{k}" for a, g, k in zip(AXES, fitted, kept, strict=True))
    _logger.info(f"wrote {path}: gains on {len(est)} validation pairs: {shown}")
    return path


def calibrate_trained(cfg: ExperimentConfig, splits: Sequence[str], seeds: Sequence[int]) -> list[Path]:
    """:func:`calibrate` for every split, seed and modality of ``calibrate.modalities``. Where a calibration is
    written beside a shipped model (no run of its own), the shipped weights' manifest is written again."""
    if not cfg.calibrate.modalities:
        _logger.info(f"{cfg.path or cfg.name}: calibrate.modalities is empty; no network is calibrated")
        return []
    written = []
    for split in splits:
        for seed in seeds:
            for modality in cfg.calibrate.modalities:
                written.append(calibrate(cfg, split, modality, seed))
                release_memory()
    shipped = weights_dir(cfg).resolve()
    if any(p.resolve().is_relative_to(shipped) for p in written):
        write_manifest(weights_dir(cfg))
    return written
