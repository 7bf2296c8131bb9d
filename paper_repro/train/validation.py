"""Scoring a run on its validation sequences: the validation ATE, the starting weights' score
(``train.checkpoint_start``), and which weights the run keeps (``train.checkpoint``)."""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path

import numpy as np

from paper_repro.atomic import atomic_write_text
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.scoring.sequence_estimate import predict_sequence, prediction_source
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.train.keras_objects import save_weights_atomically
from paper_repro.train.run_folder import best_epoch, validation_losses
from paper_repro.tum.files import read_groundtruth
from paper_repro.tum.layout import sequence_dir

_logger = logging.getLogger(__name__)
BEST_WEIGHTS = "best.weights.h5"  # train.checkpoint = "best_validation": the weights of the best epoch so far
START_WEIGHTS = "start.weights.h5"  # train.checkpoint_start: the starting weights, kept if no epoch beats them


def validation_ate_m(cfg: ExperimentConfig, split_cfg, model) -> float:
    """The mean ATE (m) of ``model`` over the split's validation sequences: every 10 Hz pair estimated, the
    trajectory chained and scored against the ground truth, as ``predict`` does for a test sequence."""
    ates = []
    for sequence in split_cfg.validation:
        folder = sequence_dir(cfg.data.root, sequence)
        source = prediction_source(cfg, folder, tuple(model.input_names), sequence)
        trajectory = predict_sequence(cfg, model, source, None, "").trajectory
        ates.append(absolute_trajectory_error(read_groundtruth(folder / "groundtruth.txt"), trajectory).ate_rmse_m)
    return float(np.mean(ates))


def score_start(cfg, split_cfg, model, validation, write_dir: Path, initial: int) -> dict:
    """``train.checkpoint_start``: the starting weights' validation loss and ATE (:func:`validation_ate_m`), their
    weights kept in ``start.weights.h5``. A fresh run scores them before the first epoch and writes ``start.json``;
    a resumed run reads it back."""
    record_path, weights_path = write_dir / "start.json", write_dir / START_WEIGHTS
    if initial and record_path.is_file() and weights_path.is_file():
        return json.loads(record_path.read_text())
    record = {
        "val_loss": float(model.evaluate(validation[0], steps=validation[1], verbose=0)),
        "val_ate_m": validation_ate_m(cfg, split_cfg, model),
    }
    if not all(np.isfinite(v) for v in record.values()):
        raise PaperReproError(f"{write_dir}: the starting weights score {record} on validation")
    save_weights_atomically(model, weights_path, what="the starting weights")
    atomic_write_text(record_path, json.dumps(record) + "\n")
    _logger.info(
        f"starting weights: validation loss {record['val_loss']:.6g}, ATE {record['val_ate_m']:.4f} m "
        "(train.checkpoint_start)"
    )
    return record


def keep_weights(cfg, split_cfg, model, validation, rows, epochs: int, start_record: dict | None, write_dir: Path):
    """Load into ``model`` the weights the run keeps: the last epoch's, or with ``train.checkpoint = "best_validation"``
    the epoch of least validation loss, or with ``train.checkpoint_start`` the start where it scores a lower
    validation ATE than that epoch. Returns (best epoch, its validation loss, the epoch kept; 0 for the start)."""
    best_path = write_dir / BEST_WEIGHTS
    best, best_val_loss = None, None
    if validation is not None and rows:
        val = validation_losses(rows)
        best = best_epoch(val)
        best_val_loss = None if best is None else val[best - 1]
    kept_epoch = best if cfg.train.checkpoint == "best_validation" else epochs
    if cfg.train.checkpoint == "best_validation":
        model.load_weights(str(best_path))
    if start_record is not None:
        # train.checkpoint_start: the best epoch (by validation loss) against the start, by validation ATE.
        start_record["kept_epoch_val_ate_m"] = validation_ate_m(cfg, split_cfg, model)
        if not start_record["val_ate_m"] > start_record["kept_epoch_val_ate_m"]:
            with warnings.catch_warnings():
                # The start's weights were saved before the optimizer had its moments; only the network's matter.
                warnings.filterwarnings("ignore", message="Skipping variable loading for optimizer")
                model.load_weights(str(write_dir / START_WEIGHTS))
            kept_epoch = 0
        _logger.info(
            f"validation ATE: start {start_record['val_ate_m']:.4f} m, epoch {best} "
            f"{start_record['kept_epoch_val_ate_m']:.4f} "
            f"m; kept {'the start' if kept_epoch == 0 else f'epoch {kept_epoch}'} (train.checkpoint_start)"
        )
    return best, best_val_loss, kept_epoch
