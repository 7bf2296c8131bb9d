"""Timestamp association with the semantics of TUM's ``associate.py``.

TUM's script forms every pair (a, b) with ``|a - (b + offset)| < max_difference``, sorts the pairs by that
difference (ties by a, then b), and accepts them greedily, best first, using each stamp at most once.
The result is sorted by the first stamp. This implementation gives the same pairs without the
quadratic scan: candidates for each stamp are found by binary search on the sorted second list.
"""

from __future__ import annotations

import numpy as np


def associate(
    first_s: np.ndarray, second_s: np.ndarray, *, offset_s: float = 0.0, max_difference_s: float = 0.02
) -> np.ndarray:
    """Associate two lists of timestamps.

    Args:
        first_s: (N,) timestamps in seconds.
        second_s: (M,) timestamps in seconds; ``offset_s`` is added to them before comparing.
        max_difference_s: pairs must differ by strictly less than this.

    Returns:
        (K, 2) int64 indices ``[i, j]`` into ``first_s`` and ``second_s``, sorted by ``first_s[i]``.
    """
    first = np.asarray(first_s, dtype=np.float64)
    second = np.asarray(second_s, dtype=np.float64) + offset_s
    if first.ndim != 1 or second.ndim != 1:
        raise ValueError(f"associate expects 1-D timestamp arrays. Received: {first.shape}, {second.shape}")
    if max_difference_s <= 0:
        raise ValueError(f"max_difference_s must be positive. Received: {max_difference_s}")
    if first.size == 0 or second.size == 0:
        return np.empty((0, 2), dtype=np.int64)

    order2 = np.argsort(second, kind="stable")
    sorted2 = second[order2]
    lo = np.searchsorted(sorted2, first - max_difference_s, side="left")
    hi = np.searchsorted(sorted2, first + max_difference_s, side="right")
    counts = hi - lo
    ii = np.repeat(np.arange(first.size), counts)
    if ii.size == 0:
        return np.empty((0, 2), dtype=np.int64)
    starts = np.repeat(lo, counts)
    within = np.arange(ii.size) - np.repeat(np.cumsum(counts) - counts, counts)
    jj = order2[starts + within]
    diff = np.abs(first[ii] - second[jj])
    keep = diff < max_difference_s
    ii, jj, diff = ii[keep], jj[keep], diff[keep]

    # TUM sorts tuples (diff, a, b): by difference, then first stamp, then second stamp.
    order = np.lexsort((second[jj], first[ii], diff))
    used1 = np.zeros(first.size, dtype=bool)
    used2 = np.zeros(second.size, dtype=bool)
    pairs = []
    for k in order:
        i, j = ii[k], jj[k]
        if not used1[i] and not used2[j]:
            used1[i] = used2[j] = True
            pairs.append((i, j))
    if not pairs:
        return np.empty((0, 2), dtype=np.int64)
    out = np.array(pairs, dtype=np.int64)
    return out[np.argsort(first[out[:, 0]], kind="stable")]
