"""The record the validation probes in ``tools/`` share: a header naming the experiment, its data and the machine,
each sequence's scores printed one line per variant, and one JSON file written whole.

The probes score variants of a stage (the flow, the prior, OpenCV's odometry) on validation sequences with
:func:`paper_repro.budget.trajectory_scores`; this is the part around that which every one of them repeats.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from paper_repro import data
from paper_repro.atomic import atomic_write_text
from paper_repro.budget import score_line
from paper_repro.data.dataset import sequence_priors
from paper_repro.data.prior import solver_settings
from paper_repro.data.samples import SequenceFrames, SequenceSamples
from paper_repro.tum.layout import sequence_dir

MACHINE_KEYS = ("cpu", "cores", "cpu_features")  # what a probe's timings need beside them


def probe_report(experiment, cfg, machine: dict, *, per_sequence: bool = True, **fields) -> dict:
    """A probe's record before any sequence: the experiment file, its data source (synthetic or TUM), ``fields``,
    the machine (``paper_repro.bench.machine.machine_info()``'s CPU, cores and features: timings are that CPU's;
    passed in, as the core does not import the bench) and, for a probe that scores sequences (``per_sequence``),
    an empty ``sequences`` to fill. A timing of one sequence passes ``per_sequence=False`` and names it in ``fields``.
    """
    report = {
        "experiment": str(experiment),
        "data_source": cfg.data.source,
        **fields,
        "machine": {k: machine[k] for k in MACHINE_KEYS},
    }
    if per_sequence:
        report["sequences"] = {}
    return report


def print_scores(name: str, results: dict, label_width: int, extra: Callable[[dict], str] = lambda m: "") -> None:
    """One line per scored variant of ``results`` (the entries that are records; the rest, such as a frame count,
    are skipped): the sequence, the variant, :func:`~paper_repro.budget.score_line` and ``extra(record)``."""
    for label, record in results.items():
        if isinstance(record, dict):
            print(f"{name} {label:{label_width}s}: {score_line(record)}{extra(record)}", flush=True)


def write_report(out_dir: Path, filename: str, report: dict) -> Path:
    """``report`` as ``out_dir/filename``, written whole (a reader never sees half a file)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / filename
    atomic_write_text(path, json.dumps(report, indent=1) + "\n")
    return path


@dataclasses.dataclass(frozen=True)
class ProbedPriors:
    """A sequence's motion prior as the networks get it, for the prior probes.

    frames: the sequence's frames at the networks' rate; motion: the (N - 1, 6) forward prior of each pair
    (translation, rotation vector); same_segment: (N - 1,) whether a pair lies inside one gap-free segment (the
    others are no motion); cache_s: the time the frame cache took to build or read; samples: the sequence's
    training samples (the IMU of each pair the networks get).
    """

    frames: SequenceFrames
    motion: np.ndarray
    same_segment: np.ndarray
    cache_s: float
    samples: SequenceSamples


def probe_priors(cfg, name: str) -> ProbedPriors:
    """:class:`ProbedPriors` of sequence ``name`` under ``cfg.data.root``: its frame cache built (or read) as
    training builds it (:func:`paper_repro.data.frame_cache_of`, timed) and its priors solved as the networks get
    them (:func:`paper_repro.data.dataset.sequence_priors`)."""
    folder = sequence_dir(cfg.data.root, name)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name)
    samples = data.load_sequence_samples(folder, cfg, name=name)
    start = time.perf_counter()
    cache = data.frame_cache_of(frames, cfg)
    cache_s = time.perf_counter() - start
    motion, _ = sequence_priors(samples, cache, solver_settings(cfg.model))
    segment = np.asarray(frames.frame_segment)
    return ProbedPriors(frames, motion, segment[1:] == segment[:-1], cache_s, samples)
