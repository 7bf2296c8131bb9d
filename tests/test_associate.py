from __future__ import annotations

import numpy as np
import pytest

from paper_repro.tum.associate import associate
from paper_repro.tum.files import read_frame_list


def _tum_reference(first, second, offset, max_difference):
    """TUM's associate.py, verbatim in logic (quadratic), as the oracle."""
    first_keys = list(first)
    second_keys = list(second)
    potential = [
        (abs(a - (b + offset)), a, b) for a in first_keys for b in second_keys if abs(a - (b + offset)) < max_difference
    ]
    potential.sort()
    matches = []
    for _, a, b in potential:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    matches.sort()
    return matches


def test_reproduces_tum_association_of_fr1_xyz(tum):
    rgb = read_frame_list(tum / "fr1_xyz" / "rgb.txt")
    depth = read_frame_list(tum / "fr1_xyz" / "depth.txt")
    pairs = associate(rgb.timestamps_s, depth.timestamps_s, max_difference_s=0.02)
    expected = [line.split() for line in (tum / "associations" / "fr1_xyz.txt").read_text().splitlines() if line]
    ours = [(rgb.files[i], depth.files[j]) for i, j in pairs]
    assert ours == [(e[1], e[3]) for e in expected]
    assert len(ours) == 792


@pytest.mark.parametrize("seed", range(5))
def test_matches_reference_on_random_stamps(seed):
    rng = np.random.default_rng(seed)
    first = np.sort(rng.uniform(0, 3, 60))
    second = np.sort(rng.uniform(0, 3, 45))
    offset = rng.uniform(-0.02, 0.02)
    pairs = associate(first, second, offset_s=offset, max_difference_s=0.05)
    ours = [(first[i], second[j]) for i, j in pairs]
    assert ours == _tum_reference(first, second, offset, 0.05)
    # Each stamp at most once, every pair inside the window.
    assert len(set(pairs[:, 0])) == len(pairs) and len(set(pairs[:, 1])) == len(pairs)
    assert np.all(np.abs(first[pairs[:, 0]] - second[pairs[:, 1]] - offset) < 0.05)


def test_best_pairs_first_and_strict_window():
    # 1.00 is closer to 1.005 than 1.012 is; 1.012 must not steal it.
    pairs = associate(np.array([1.0, 1.012]), np.array([1.005]), max_difference_s=0.02)
    assert pairs.tolist() == [[0, 0]]
    # The window is strict, as in TUM's script: a difference of exactly 0.5 is outside it.
    assert associate(np.array([1.0]), np.array([1.5]), max_difference_s=0.5).shape == (0, 2)
    assert associate(np.array([]), np.array([1.0])).shape == (0, 2)


# Ties: stamps 1/128 s from a stamp on both sides (dyadic, so the two differences are exactly equal). TUM's
# associate.py sorts (difference, first stamp, second stamp) and accepts greedily: of two equally close candidates
# the earlier stamp wins, whatever order the lists come in.
D = 1.0 / 128


def _stamp_pairs(first, second, **kw) -> list[tuple[float, float]]:
    return [(float(first[i]), float(second[j])) for i, j in associate(np.asarray(first), np.asarray(second), **kw)]


def test_a_tie_goes_to_the_earlier_stamp_of_either_list():
    assert _stamp_pairs([1.0], [1.0 - D, 1.0 + D]) == [(1.0, 1.0 - D)]
    assert _stamp_pairs([1.0], [1.0 + D, 1.0 - D]) == [(1.0, 1.0 - D)]  # by stamp, not by position in the list
    assert _stamp_pairs([1.0 - D, 1.0 + D], [1.0]) == [(1.0 - D, 1.0)]
    assert _stamp_pairs([1.0 + D, 1.0 - D], [1.0]) == [(1.0 - D, 1.0)]
    assert associate(np.array([1.0 + D, 1.0 - D]), np.array([1.0])).tolist() == [[1, 0]]
    # with an offset, ties measured after it (also dyadic: exact)
    assert _stamp_pairs([1.0], [1.0 - D - D / 2, 1.0 + D - D / 2], offset_s=D / 2) == [(1.0, 1.0 - D - D / 2)]


@pytest.mark.parametrize("shift", [-D, D], ids=["second-early", "second-late"])
@pytest.mark.parametrize("seed", [None, 0, 1])
def test_chains_of_ties_pair_as_tums_script_does(shift, seed):
    """Every first stamp k/64 lies exactly between two second stamps (k/64 - 1/128 and k/64 + 1/128): which of each
    two the greedy pass takes decides every later pair. TUM's order pairs each first stamp with its earlier
    candidate where it is free; the other tie orders pair them all differently."""
    first = np.arange(10) / 64
    second = np.arange(11) / 64 + shift
    expected = [(float(a), float(a - D)) for a in first]  # second-early: each with the one before it
    if shift > 0:  # second-late: the first stamp has one candidate; the rest follow it
        expected = [(float(a), float(a + D)) for a in first]
    if seed is not None:  # the same stamps, in another order
        rng = np.random.default_rng(seed)
        first, second = rng.permutation(first), rng.permutation(second)
    got = _stamp_pairs(first, second)
    assert got == expected
    assert got == _tum_reference(list(first), list(second), 0.0, 0.02)
