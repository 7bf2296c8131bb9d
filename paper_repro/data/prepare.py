"""Where an experiment's sequences come from (``data.source``): rendered (synthetic) or downloaded (TUM), then
each sequence's synthesised ``imu.txt``. ``paper-repro prepare`` (``make data``) is :func:`prepare_experiment`."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from pathlib import Path

from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.imu import SequenceIMUSummary, write_sequence_imu
from paper_repro.motion import write_motions
from paper_repro.synth import SynthResult, load_texture_pools, synth_inputs, synthesize_experiment
from paper_repro.tum.download import download_sequence
from paper_repro.tum.layout import sequence_dir
from paper_repro.tum.sequences import get_sequence
from paper_repro.tum.trajectories import ResolvedTrajectory, TrajectoryLookup

_logger = logging.getLogger(__name__)


def check_synthetic_sources(cfg: ExperimentConfig) -> None:
    """Refuse a synthetic experiment that would read sequences it does not render: ``synth.root`` must be
    ``data.root`` and every split's sequence must be in ``synth.sequences`` (the error names the file)."""
    rendered = {s.name for s in cfg.synth.sequences}
    missing = [n for n in cfg.sequence_names() if n not in rendered]
    if missing or Path(cfg.synth.root).resolve() != Path(cfg.data.root).resolve():
        raise PaperReproError(
            f"{cfg.path}: synthetic data must be rendered where it is read (synth.root = data.root) and "
            f"every split's sequence must be in synth.sequences; missing: {', '.join(missing) or 'none'}"
        )


def prepare_experiment(
    cfg: ExperimentConfig,
    *,
    lookup: TrajectoryLookup | None = None,
    report_input: Callable[[ResolvedTrajectory], None] | None = None,
    report_synth: Callable[[str, SynthResult], None] | None = None,
    report_imu: Callable[[SequenceIMUSummary], None] | None = None,
) -> list[SequenceIMUSummary]:
    """Every sequence of ``cfg`` under ``data.root`` with its ``imu.txt``.

    ``data.source = "synthetic"``: the real trajectories the sequences are rendered along found by ``lookup``
    (:func:`paper_repro.synth.synth_inputs`; ``report_input(resolved)`` for each, and a missing one stops the run
    before anything is written), the generated motions (``synth.motions``) written, then every
    ``synth.sequences`` entry rendered (an up-to-date one is reused; ``report_synth(name, result)`` after each).
    ``"tum"``: each sequence downloaded, verified and extracted (progress on stderr; a complete one is left
    alone). Then ``imu.txt`` of every sequence (``report_imu(summary)`` after each).
    """
    names = cfg.sequence_names()
    if cfg.data.source == "synthetic":
        check_synthetic_sources(cfg)
        lookup = lookup or TrajectoryLookup()
        for resolved in synth_inputs(cfg.synth, lookup):
            if report_input is not None:
                report_input(resolved)
        for path in write_motions(cfg.synth):
            _logger.info(f"{path}: generated motion")
        synthesize_experiment(cfg.synth, load_texture_pools(cfg.synth), report=report_synth, lookup=lookup)
    elif cfg.data.source == "tum":
        for name in names:
            download_sequence(get_sequence(name), cfg.data.root, progress=sys.stderr)
    else:
        raise PaperReproError(f"{cfg.path}: data.source must be 'synthetic' or 'tum'. Received: {cfg.data.source!r}")
    summaries = []
    for name in names:
        summary = write_sequence_imu(sequence_dir(cfg.data.root, name), cfg.imu)
        summaries.append(summary)
        if report_imu is not None:
            report_imu(summary)
    return summaries
