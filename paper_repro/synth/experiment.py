"""Every synthetic sequence an experiment lists (``synth.sequences``), each with its own seed and its role's
texture pool."""

from __future__ import annotations

import zlib
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from paper_repro.config import SynthConfig
from paper_repro.synth.plan import SynthError
from paper_repro.synth.textures import TexturePhotos
from paper_repro.synth.writer import SynthResult, synthesize_sequence
from paper_repro.tum.trajectories import ResolvedTrajectory, TrajectoryLookup, is_reference


def sequence_seed(seed: int, name: str) -> int:
    """The seed of sequence ``name`` in an experiment with ``synth.seed = seed``: different rooms per name."""
    return int(np.random.SeedSequence([seed, zlib.crc32(name.encode("utf-8"))]).generate_state(1)[0])


def synth_inputs(config: SynthConfig, lookup: TrajectoryLookup | None = None) -> list[ResolvedTrajectory]:
    """The real TUM trajectories ``config.sequences`` names by ``tum:<id>`` reference, each resolved once by
    ``lookup`` (default :class:`TrajectoryLookup`'s order) and checked against its pin, in first-mention order. A
    missing or altered one raises before anything is written (paths, generated motions among them, are read when
    their sequence is rendered)."""
    lookup = lookup or TrajectoryLookup()
    return lookup.resolve_all(e.trajectory for e in config.sequences if is_reference(e.trajectory))


def synthesize_experiment(
    config: SynthConfig,
    photos: Mapping[str, TexturePhotos] | TexturePhotos,
    *,
    force: bool = False,
    report: Callable[[str, SynthResult], None] | None = None,
    lookup: TrajectoryLookup | None = None,
) -> list[SynthResult]:
    """Render every entry of ``config.sequences`` into ``config.root/<name>/`` (seed per name, see
    :func:`sequence_seed`), its room textured from the pool of its role (``photos[entry.role]``, from
    :func:`paper_repro.texture_pools.load_texture_pools`; one :class:`TexturePhotos` textures every room), along
    its trajectory as ``lookup`` finds it (:func:`synth_inputs`: every reference before the first sequence);
    ``report(name, result)`` is called after each."""
    if not config.sequences:
        raise SynthError("the experiment lists no synthetic sequences (synth.sequences is empty)")
    lookup = lookup or TrajectoryLookup()
    synth_inputs(config, lookup)
    results = []
    for entry in config.sequences:
        if isinstance(photos, TexturePhotos):
            pool = photos
        elif entry.role in photos:
            pool = photos[entry.role]
        else:
            raise SynthError(f"synth.sequences {entry.name!r}: no texture pool for its role {entry.role!r}")
        result = synthesize_sequence(
            lookup.resolve(entry.trajectory),
            Path(config.root) / entry.name,
            entry.camera,
            config,
            pool,
            start_s=entry.start_s,
            duration_s=entry.duration_s,
            seed=sequence_seed(config.seed, entry.name),
            force=force,
        )
        results.append(result)
        if report is not None:
            report(entry.name, result)
    return results
