"""A training run's folder: what it holds, the checks before a run resumes or is skipped, ``--force``'s removal."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np

from paper_repro.config import ExperimentConfig, config_to_dict, load_experiment
from paper_repro.errors import PaperReproError
from paper_repro.train.networks import pretrained_sources
from paper_repro.variants import registry as variants

# What a run folder holds (see the paper_repro.train docstring); train --force deletes only folders holding
# nothing else.
RUN_ENTRIES = frozenset(
    {
        "model.keras",
        "config.toml",
        "history.csv",
        "tensorboard",
        "summary.json",
        "calibration.json",  # paper-repro calibrate: gains fitted on the validation sequences
        "backup",
        "best.weights.h5",
        "start.json",  # train.checkpoint_start: the starting weights' validation loss and ATE
        "start.weights.h5",  # and their weights
        "start.partial.weights.h5",  # while they are written
        "best.partial.weights.h5",  # the next best, while it is written (keras_training.AtomicModelCheckpoint)
    }
)
RUN_MARKERS = ("config.toml", "summary.json", "backup")  # one of them is there from the run's first moments


def initial_epoch(backup: Path) -> int:
    meta = backup / "training_metadata.json"
    if not meta.is_file():
        return 0
    return int(json.loads(meta.read_text())["epoch"])


def scores_start(cfg: ExperimentConfig, modality: str) -> bool:
    """Whether ``train.checkpoint_start`` applies to ``modality``'s training: where the network starts from trained
    networks, not from random weights (which no epoch fails to beat)."""
    if not cfg.train.checkpoint_start or cfg.train.checkpoint != "best_validation":
        return False
    return bool(pretrained_sources(cfg, modality))


def training_settings(cfg: ExperimentConfig, split: str, modality: str | None = None) -> dict:
    """What determines a run's training: data, IMU, model, train (but the seed list) and the split's sequences.

    With ``modality``, only what that network's training reads: its own epochs in place of ``epochs`` and
    ``modality_epochs``, ``checkpoint_start`` only where it applies (:func:`scores_start`). Each method variant
    adds its part or leaves out what the network does not read (:meth:`paper_repro.variants.Variant.training_key`).
    """
    d = config_to_dict(cfg)
    train_cfg = {k: v for k, v in d["train"].items() if k not in ("seeds", "runs_root")}
    imu_cfg = {k: v for k, v in d["imu"].items() if k != "bridge_max_gap_s"}  # prediction only
    data_cfg = {k: v for k, v in d["data"].items() if k != "cache_workers"}  # the cache's values do not depend on it
    if modality is not None:
        train_cfg["epochs"] = train_cfg.pop("modality_epochs").get(modality, train_cfg["epochs"])
        if not scores_start(cfg, modality):
            train_cfg.pop("checkpoint_start", None)
    model_cfg = dict(d["model"])
    settings = {"data": data_cfg, "imu": imu_cfg, "model": model_cfg, "train": train_cfg, "split": d["splits"][split]}
    return variants.training_key(cfg, modality, settings, d)


def check_same_training(cfg: ExperimentConfig, split: str, out: Path, modality: str | None = None) -> None:
    """Refuse to resume or skip a run that was started with other training settings (its config.toml says);
    with ``modality``, only the settings that network's training reads (:func:`training_settings`)."""
    saved_path = out / "config.toml"
    if not saved_path.is_file():
        return
    saved = training_settings(load_experiment(saved_path), split, modality)
    now = training_settings(cfg, split, modality)
    if saved != now:
        diff = sorted(
            f"{section}.{key}"
            for section in now
            for key in set(now[section]) | set(saved[section])
            if now[section].get(key) != saved[section].get(key)
        )
        raise PaperReproError(
            f"{out} was trained with other settings ({', '.join(diff[:5])} differ from {saved_path}); "
            "pass --force to train it again from the start"
        )


def remove_run_folder(out: Path) -> None:
    """Delete a run folder for ``--force``; refuse (naming the path) anything that is not one of the kit's."""
    if out.is_symlink() or not out.is_dir() or not any((out / m).exists() for m in RUN_MARKERS):
        raise PaperReproError(
            f"{out}: exists but is not a training run folder (no {', '.join(RUN_MARKERS)}); "
            "--force deletes only run folders: move it away"
        )
    for entry in sorted(out.iterdir()):
        # hidden temporaries of atomic writes and non-chief workers' folders are the run's too
        if entry.name not in RUN_ENTRIES and not re.fullmatch(r"\.(worker\d+|.+\.part(\.\w+)?)", entry.name):
            raise PaperReproError(
                f"{entry}: not written by paper-repro train; --force would delete it with the run folder {out}: "
                "move it away first"
            )
    shutil.rmtree(out)


def history_rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# train.checkpoint = "best_validation" keeps the epoch of least validation loss: the one quantity, the one direction,
# for the checkpoint callback (paper_repro.train.keras_objects.best_validation_checkpoint), a resumed run's bar
# (best_so_far) and the summary's best_epoch (best_epoch).
CHECKPOINT_MONITOR = "val_loss"


def best_epoch(val_losses) -> int | None:
    """The 1-based epoch of least validation loss in ``val_losses`` (one per epoch, NaN for an epoch without one);
    the first such epoch on a tie; None when no epoch has one."""
    val = np.asarray([float(v) for v in val_losses], dtype=np.float64)
    if not np.isfinite(val).any():
        return None
    return int(np.nanargmin(np.where(np.isfinite(val), val, np.nan))) + 1


def validation_losses(rows: list[dict[str, str]]) -> list[float]:
    """Each history.csv row's validation loss (NaN where the row has none)."""
    return [float(r.get(CHECKPOINT_MONITOR) or "nan") for r in rows]


def best_so_far(history_path: Path, epochs_done: int) -> float | None:
    """The least validation loss of the first ``epochs_done`` epochs of a resumed run (ModelCheckpoint's bar)."""
    val = validation_losses(history_rows(history_path)[:epochs_done])
    epoch = best_epoch(val)
    return None if epoch is None else val[epoch - 1]
