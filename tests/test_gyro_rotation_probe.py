"""tools/gyro_rotation_probe.py: moving a trajectory's per-pair rotations toward the gyro's."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.geometry import random_poses

from .conftest import load_tool


def test_toward_gyro_moves_only_the_listed_rotations_along_the_geodesic(rng):
    tool = load_tool("gyro_rotation_probe")
    relative = random_poses(rng, 6, translation_scale_m=0.05)
    pairs = np.array([1, 3, 4])
    gyro = Rotation.from_rotvec(rng.normal(0, 0.05, (3, 3)))
    np.testing.assert_allclose(tool.toward_gyro(relative, gyro, pairs, 0.0), relative, atol=1e-12)
    full = tool.toward_gyro(relative, gyro, pairs, 1.0)
    np.testing.assert_allclose(full[pairs, :3, :3], gyro.as_matrix(), atol=1e-12)
    half = tool.toward_gyro(relative, gyro, pairs, 0.5)
    for out in (full, half):
        np.testing.assert_array_equal(out[:, :3, 3], relative[:, :3, 3])  # translations kept
        np.testing.assert_array_equal(out[[0, 2, 5]], relative[[0, 2, 5]])  # other pairs kept
    own = Rotation.from_matrix(relative[pairs, :3, :3])
    to_half, to_gyro = own.inv() * Rotation.from_matrix(half[pairs, :3, :3]), own.inv() * gyro
    np.testing.assert_allclose(2 * to_half.magnitude(), to_gyro.magnitude(), atol=1e-12)  # halfway


def test_the_gate_probe_maps_sample_pairs_onto_the_probed_frames():
    """tools/gyro_gate_probe.py: a sample pair whose frames are consecutive probed frames gets their index; one
    whose frames are not there, or not consecutive there, is left out."""
    tool = load_tool("gyro_gate_probe")
    frames = np.array([0.0, 0.1, 0.2, 0.3, 0.5, 0.6])  # frame 0.4 missing
    samples = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    first, ok = tool.pairs_in_frames(frames, samples, np.array([0, 1, 2, 3, 4, 5]))
    assert ok.tolist() == [True, True, False, False, True, False]
    assert first.tolist() == [1, 2, 4]


def test_the_translation_check_flags_the_outlier_not_its_neighbours(rng):
    """tools/gyro_gate_probe.py's translation check: one pair 0.3 m off is flagged and gets its neighbours' mean;
    its neighbours, which it pulls off too, are not; pairs at a run's end and across a gap are never checked."""
    tool = load_tool("gyro_gate_probe")
    prior = np.hstack([np.tile([0.0, 0.0, 0.03], (8, 1)) + rng.normal(0, 0.001, (8, 3)), np.zeros((8, 3))])
    prior[3, :3] += [0.3, 0.0, 0.0]
    contiguous = np.ones(7, bool)
    checked, flagged = tool.translation_outliers(prior, 0.05, contiguous)
    assert flagged.tolist() == [i == 3 for i in range(8)]
    np.testing.assert_allclose(checked[3, :3], 0.5 * (prior[2, :3] + prior[4, :3]))
    np.testing.assert_array_equal(np.delete(checked, 3, axis=0), np.delete(prior, 3, axis=0))
    contiguous[2] = False  # pair 3 now starts a run: no check
    assert not tool.translation_outliers(prior, 0.05, contiguous)[1][3]
    same, none = tool.translation_outliers(prior, 0.0, contiguous)
    np.testing.assert_array_equal(same, prior)
    assert not none.any()
