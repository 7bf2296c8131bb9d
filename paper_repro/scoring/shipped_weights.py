"""Shipped weights: a study's trained networks copied from ``runs/`` into ``results/<experiment>/weights/``.

Each run folder ``<split>/<modality>/seed<k>/`` keeps what is needed to use and to judge the network without
training it again: ``model.keras``, the resolved ``config.toml`` it was trained with (``paper-repro odometry``
reads it), ``history.csv`` (the learning curves), ``summary.json`` and, for a calibrated network, ``calibration.json``
(:mod:`paper_repro.scoring.gains`). ``MANIFEST.sha256`` lists the sha256 of
every file, in ``sha256sum`` format, so ``sha256sum -c MANIFEST.sha256`` (or :func:`verify_manifest`) checks them.

Prediction uses a run's own ``runs/`` model when it exists and the shipped copy otherwise
(:func:`trained_model_path`), so Table II and Figure 5 regenerate from the shipped weights alone.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from paper_repro.atomic import atomic_write_text, sha256_file
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.modalities import MODALITIES
from paper_repro.paths import model_path, run_dir, shipped_run_dir, weights_dir

MANIFEST = "MANIFEST.sha256"
SHIPPED_FILES = ("model.keras", "config.toml", "history.csv", "summary.json", "calibration.json")


def trained_model_path(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    """The run's ``runs/.../model.keras`` if it exists, else the shipped copy (which may not exist either)."""
    own = model_path(cfg, split, modality, seed)
    if own.is_file():
        return own
    shipped = shipped_run_dir(cfg, split, modality, seed) / "model.keras"
    return shipped if shipped.is_file() else own


def export_weights(cfg: ExperimentConfig) -> Path:
    """Copy every finished run of ``cfg`` into ``weights_dir(cfg)`` and write the manifest; returns its path."""
    out = weights_dir(cfg)
    copied = 0
    for split in cfg.splits:
        for modality in MODALITIES:
            for seed in cfg.train.seeds:
                src = run_dir(cfg, split, modality, seed)
                if not (src / "summary.json").is_file():
                    continue
                dst = shipped_run_dir(cfg, split, modality, seed)
                dst.mkdir(parents=True, exist_ok=True)
                for name in SHIPPED_FILES:
                    if (src / name).is_file():
                        shutil.copyfile(src / name, dst / name)
                copied += 1
    if copied == 0:
        raise PaperReproError(f"no finished run under {cfg.train.runs_root}/{cfg.name}/ to export; train first")
    return write_manifest(out)


def write_manifest(folder: Path) -> Path:
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST)
    lines = [f"{sha256_file(p)}  {p.relative_to(folder).as_posix()}" for p in files]
    return atomic_write_text(folder / MANIFEST, "\n".join(lines) + "\n")


def verify_manifest(folder: Path) -> int:
    """Check every file listed in ``folder/MANIFEST.sha256`` (and that none is unlisted); returns the count."""
    manifest = folder / MANIFEST
    if not manifest.is_file():
        raise PaperReproError(
            f"{manifest}: not found; shipped weights need their manifest (paper-repro export-weights)"
        )
    listed = set()
    for lineno, line in enumerate(manifest.read_text().splitlines(), start=1):
        parts = line.split(None, 1)
        if len(parts) != 2 or len(parts[0]) != 64:
            raise PaperReproError(f"{manifest}:{lineno}: expected '<sha256>  <path>'. Received: {line!r}")
        digest, rel = parts[0], parts[1].strip()
        path = folder / rel
        if not path.is_file():
            raise PaperReproError(f"{manifest}:{lineno}: {path} is listed but missing")
        if sha256_file(path) != digest:
            raise PaperReproError(f"{manifest}:{lineno}: {path} does not match its sha256 {digest}")
        listed.add(path.resolve())
    unlisted = [p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST and p.resolve() not in listed]
    if unlisted:
        raise PaperReproError(f"{manifest}: {unlisted[0]} is not listed in the manifest")
    return len(listed)
