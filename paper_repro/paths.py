"""Where an experiment's runs and results go: pure functions of the config, which touch no file.

``train.runs_root`` and ``predict.results_root`` are the two roots; ``<experiment>`` is ``cfg.name``::

    <runs_root>/<experiment>/<split>/<modality>/seed<k>/                run_dir (model.keras: model_path)
    <results_root>/<experiment>/                                        results_dir (metrics.json, tables, figures)
    <results_root>/<experiment>/trajectories/<split>/<sequence>/        trajectory_dir (<method>[-seed<k>].txt)
    <results_root>/<experiment>/weights/<split>/<modality>/seed<k>/     shipped_run_dir, under weights_dir

A trajectory file is named by its method: ``<modality>-seed<k>`` for a network (:func:`method_name`), the bare
name for a baseline (``opencv``, ``zero``); :func:`parse_method` reads either back. A network's calibrated
trajectory (:mod:`paper_repro.scoring.gains`) is the method ``<modality>_cal`` (:func:`calibrated_method`). Where the
sequences themselves live is :mod:`paper_repro.tum.layout`.
"""

from __future__ import annotations

import re
from pathlib import Path

from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError

METHOD_PATTERN = re.compile(r"^(?P<method>[a-z0-9_]+?)(?:-seed(?P<seed>\d+))?$")


def run_dir(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    """The folder one training run writes: checkpoints, ``model.keras``, ``history.csv``, ``summary.json``."""
    return Path(cfg.train.runs_root) / cfg.name / split / modality / f"seed{seed}"


def model_path(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    """The finished network of a training run."""
    return run_dir(cfg, split, modality, seed) / "model.keras"


def results_dir(cfg: ExperimentConfig) -> Path:
    """The experiment's results: metrics.json, Table II, Figure 5, the resolved config."""
    return Path(cfg.predict.results_root) / cfg.name


def trajectory_dir(cfg: ExperimentConfig, split: str, sequence: str) -> Path:
    """The estimated trajectories of one test sequence of one split, one file per method."""
    return results_dir(cfg) / "trajectories" / split / sequence


def method_name(modality: str, seed: int) -> str:
    """The method (and trajectory file stem) of a network: ``<modality>-seed<k>``."""
    return f"{modality}-seed{seed}"


CALIBRATED_SUFFIX = "_cal"


def calibrated_method(modality: str) -> str:
    """The method of a network's calibrated trajectory: ``<modality>_cal``."""
    return f"{modality}{CALIBRATED_SUFFIX}"


def method_modality(method: str) -> str:
    """The network a learned method comes from: ``fused`` for ``fused`` and for ``fused_cal``."""
    return method.removesuffix(CALIBRATED_SUFFIX)


def parse_method(stem: str) -> tuple[str, int | None]:
    """A trajectory file stem as (method, seed); the seed is None for a baseline."""
    m = METHOD_PATTERN.match(stem)
    if not m:
        raise PaperReproError(f"trajectory file name {stem!r}: expected <method> or <method>-seed<k>")
    return m["method"], int(m["seed"]) if m["seed"] is not None else None


def weights_dir(cfg: ExperimentConfig) -> Path:
    """The shipped weights of the experiment (:mod:`paper_repro.scoring.shipped_weights`), with their
    ``MANIFEST.sha256``."""
    return results_dir(cfg) / "weights"


def shipped_run_dir(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    """The shipped copy of one run's folder (:func:`run_dir`)."""
    return weights_dir(cfg) / split / modality / f"seed{seed}"
