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
