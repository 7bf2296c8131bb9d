"""Learning curves: training and validation loss per epoch, per split, modality and seed -> ``learning_curves.png``.

Read from each run's ``history.csv`` (Keras' CSVLogger), in the shipped weights folder when the experiment has
one (so the figure regenerates without training) and in ``runs/`` otherwise.
"""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.modalities import MODALITIES
from paper_repro.paths import results_dir, run_dir, shipped_run_dir
from paper_repro.reproducible import save_figure

matplotlib.use("Agg")  # before pyplot: the figure is written to a file, never shown
import matplotlib.pyplot as plt  # noqa: E402


def history_path(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    own = run_dir(cfg, split, modality, seed) / "history.csv"
    return own if own.is_file() else shipped_run_dir(cfg, split, modality, seed) / "history.csv"


def read_history(path: Path) -> dict[str, list[float]]:
    """Columns of a CSVLogger file as float lists (``epoch``, ``loss``, ``val_loss`` ...)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise PaperReproError(f"{path}: no epochs recorded")
    return {k: [float(r[k]) if r.get(k) not in (None, "") else float("nan") for r in rows] for k in rows[0]}


def make_learning_curves(cfg: ExperimentConfig) -> Path:
    splits = list(cfg.splits)
    fig, axes = plt.subplots(len(splits), len(MODALITIES), figsize=(3.2 * len(MODALITIES), 2.6 * len(splits)))
    axes = [[axes]] if len(splits) == 1 and len(MODALITIES) == 1 else axes
    found = 0
    for i, split in enumerate(splits):
        for j, modality in enumerate(MODALITIES):
            ax = axes[i][j] if len(splits) > 1 else axes[j]
            for k, seed in enumerate(cfg.train.seeds):
                path = history_path(cfg, split, modality, seed)
                if not path.is_file():
                    continue
                h = read_history(path)
                epochs = [e + 1 for e in h["epoch"]]
                colour = f"C{k}"
                ax.plot(epochs, h["loss"], color=colour, linewidth=1.2, label=f"seed {seed} train")
                if "val_loss" in h:
                    ax.plot(
                        epochs, h["val_loss"], color=colour, linewidth=1.2, linestyle="--", label=f"seed {seed} val"
                    )
                found += 1
            ax.set_title(f"{split} / {modality}", fontsize=9)
            ax.set_yscale("log")
            ax.tick_params(labelsize=7)
            if i == len(splits) - 1:
                ax.set_xlabel("epoch", fontsize=8)
            if j == 0:
                ax.set_ylabel("pose loss", fontsize=8)
    if found == 0:
        raise PaperReproError(f"no history.csv for experiment {cfg.name} (runs/ or shipped weights); train first")
    handles, labels = (axes[0][0] if len(splits) > 1 else axes[0]).get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(1, len(labels)), fontsize=8)
    fig.suptitle(
        f"Learning curves, experiment {cfg.name} ({cfg.data.source} data): "
        "training (solid) and validation (dashed) loss",
        fontsize=11,
    )
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    target = results_dir(cfg) / "learning_curves.png"
    save_figure(fig, target, dpi=110, format="png")
    plt.close(fig)
    return target
