"""The gyro gate of the flow-depth baseline flow_depth_gyro (paper_repro.baselines.gyro_gate,
baseline.gyro_gate_deg)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro.baselines.gyro_gate import gate_priors, gyro_disagreement_deg, gyro_rotvecs, sequence_gate


def _motion(n: int, rng) -> np.ndarray:
    """(n, 6) smooth pair motions: ~3 cm forward and ~2 deg about a slowly turning axis per pair."""
    t = np.tile([0.0, 0.0, 0.03], (n, 1)) + rng.normal(0, 0.002, (n, 3))
    r = np.radians(2.0) * np.tile([0.3, 0.9, 0.1], (n, 1)) + rng.normal(0, 0.002, (n, 3))
    return np.hstack([t, r])


def test_the_gyro_rotation_of_a_constant_rate_is_rate_times_time(rng):
    rate = np.array([0.3, -0.5, 0.2])
    imu = np.zeros((4, 10, 6), np.float32)
    imu[:, :, 3:] = rate
    imu[:, :, :3] = [0, -9.81, 0]
    imu[2, 4, 3] = np.nan  # a pair without finite samples gets no rotation
    rotvec = gyro_rotvecs(imu, np.array([0.1, 0.1, 0.1, 0.2]))
    np.testing.assert_allclose(rotvec[[0, 1]], np.tile(rate * 0.1, (2, 1)), rtol=1e-6)
    np.testing.assert_allclose(rotvec[3], rate * 0.2, rtol=1e-6)
    assert np.isnan(rotvec[2]).all()
    # Time-varying rates chain in order, as budget.gyro_relative_rotations does.
    imu[1, :, 3:] = rng.normal(0, 1.0, (10, 3))
    chained = Rotation.identity()
    for k in range(10):
        chained = chained * Rotation.from_rotvec(imu[1, k, 3:].astype(np.float64) * 0.01)
    np.testing.assert_allclose(gyro_rotvecs(imu[1:2], np.array([0.1]))[0], chained.as_rotvec(), atol=1e-7)


def test_the_gate_replaces_a_failed_prior_and_leaves_good_ones(rng):
    """A prior 20 deg and 0.5 m off is flagged and gets the gyro's rotation and its neighbours' mean translation
    (halfway between them);
    priors within the gyro's noise of it are left exactly as they were."""
    true = _motion(12, rng)
    gyro = true[:, 3:] + np.radians(1.0) * rng.normal(0, 0.5, (12, 3))  # ~1 deg of gyro error per pair
    prior = true + np.hstack([rng.normal(0, 0.001, (12, 3)), rng.normal(0, 0.002, (12, 3))])
    prior[5, :3] += [0.3, -0.4, 0.1]
    prior[5, 3:] = (Rotation.from_rotvec(prior[5, 3:]) * Rotation.from_euler("x", 20, degrees=True)).as_rotvec()
    prior = prior.astype(np.float32)
    contiguous = np.ones(11, bool)
    assert gyro_disagreement_deg(prior, gyro)[5] > 15 and np.delete(gyro_disagreement_deg(prior, gyro), 5).max() < 6
    gated, flagged = gate_priors(prior, gyro, 8.0, contiguous)
    assert gated.dtype == np.float32 and flagged.tolist() == [i == 5 for i in range(12)]
    np.testing.assert_array_equal(np.delete(gated, 5, axis=0), np.delete(prior, 5, axis=0))
    np.testing.assert_allclose(gated[5, :3], prior[[4, 6], :3].mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(gated[5, 3:], gyro[5], rtol=1e-6)
    assert np.linalg.norm(gated[5, :3] - true[5, :3]) < 0.01  # decimetres off before
    # Off (threshold 0) and a gyro without samples (NaN) flag nothing.
    for threshold, g in ((0.0, gyro), (8.0, np.full_like(gyro, np.nan))):
        same, none = gate_priors(prior, g, threshold, contiguous)
        np.testing.assert_array_equal(same, prior)
        assert not none.any()


def test_a_flagged_pair_takes_only_unflagged_neighbours_inside_its_segment(rng):
    true = _motion(6, rng)
    prior = true.copy()
    turn = Rotation.from_euler("y", 25, degrees=True)
    for i in (1, 2):  # two failed neighbours
        prior[i, 3:] = (Rotation.from_rotvec(prior[i, 3:]) * turn).as_rotvec()
        prior[i, :3] += 0.5
    prior[4, 3:] = (Rotation.from_rotvec(prior[4, 3:]) * turn).as_rotvec()
    contiguous = np.array([True, True, True, False, True])  # a gap between pairs 3 and 4
    gated, flagged = gate_priors(prior, true[:, 3:], 8.0, contiguous)
    assert flagged.tolist() == [False, True, True, False, True, False]
    # Pairs 1 and 2 lie between unflagged 0 and 3: interpolated by index.
    np.testing.assert_allclose(gated[1, :3], (2 * prior[0, :3] + prior[3, :3]) / 3)
    np.testing.assert_allclose(gated[2, :3], (prior[0, :3] + 2 * prior[3, :3]) / 3)
    np.testing.assert_allclose(gated[4, :3], prior[5, :3])  # pair 3 lies across the gap: only pair 5
    with pytest.raises(ValueError, match=r"needs one entry per neighbouring pair \(5\)"):
        gate_priors(prior, true[:, 3:], 8.0, np.ones(6, bool))
    # Where no neighbour is usable, the pair keeps its own translation and takes the gyro's rotation.
    lone, lone_flag = gate_priors(prior[1:3], true[1:3, 3:], 8.0, np.array([True]))
    assert lone_flag.all()
    np.testing.assert_allclose(lone[:, :3], prior[1:3, :3])
    np.testing.assert_allclose(lone[:, 3:], true[1:3, 3:])


def test_a_sequence_is_gated_frame_pair_by_frame_pair_from_its_sample_pairs(rng):
    """Frame pair k is checked against the sample pair that starts at frame k; frame pairs with no sample pair
    (across a gap) keep their prior and are no neighbours."""
    stamps = np.arange(8) * 0.1
    segment = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    true = _motion(7, rng)
    pair_first = np.array([0, 1, 2, 4, 5, 6])  # frame pair 3 lies across the gap
    imu = np.zeros((6, 10, 6), np.float32)
    imu[:, :, 3:] = (true[pair_first, 3:] / 0.1)[:, None, :]  # a constant rate that gives the true rotation
    prior = true.astype(np.float32).copy()
    prior[3] = [1.0, 1.0, 1.0, 0.5, 0.5, 0.5]  # across the gap: never checked
    prior[4, 3:] += np.radians([20.0, 0.0, 0.0]).astype(np.float32)
    gated, flagged = sequence_gate(stamps, segment, pair_first, imu, prior, 8.0)
    assert flagged.tolist() == [False, False, False, False, True, False, False]
    np.testing.assert_array_equal(gated[3], prior[3])
    np.testing.assert_allclose(gated[4, :3], prior[5, :3])  # frame pair 3 is not its neighbour
    np.testing.assert_allclose(gated[4, 3:], true[4, 3:], atol=1e-6)
