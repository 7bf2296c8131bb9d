"""Pure window indexing: which (sequence, start pair) windows train, and in which order each epoch sees them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from paper_repro.data.samples import SequenceSamples
from paper_repro.errors import PaperReproError


def training_windows(samples: Sequence[SequenceSamples], window: int, stride: int) -> np.ndarray:
    """(N, 2) [sequence index, start pair] of every training window."""
    rows = [
        np.stack([np.full(len(w), k), w], axis=1)
        for k, s in enumerate(samples)
        if len(w := s.window_starts(window, stride))
    ]
    if not rows:
        longest = max((int(np.bincount(s.pair_segment).max()) for s in samples if s.n_pairs), default=0)
        raise PaperReproError(
            f"no training window of {window} consecutive frame pairs: the longest gap-free run has {longest} "
            f"pairs; shorten train.window or use longer sequences"
        )
    return np.concatenate(rows).astype(np.int64)


def epoch_orders(n_windows: int, batch_size: int, seed: int, epochs: range, shuffle: bool) -> np.ndarray:
    """Window indices for the given epochs, one seeded permutation per epoch, whole batches only.

    The order of epoch ``e`` depends only on (seed, e), so a run resumed at epoch k sees exactly the
    batches an uninterrupted run sees from epoch k on.
    """
    steps = n_windows // batch_size
    if steps == 0:
        raise PaperReproError(
            f"train.batch_size {batch_size} exceeds the {n_windows} training windows; lower the batch size"
        )
    parts = []
    for e in epochs:
        order = np.random.default_rng([seed, e]).permutation(n_windows) if shuffle else np.arange(n_windows)
        parts.append(order[: steps * batch_size])
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)
