"""Frame selection, windows and batch orders: the pure parts of the sample pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from paper_repro import geometry
from paper_repro.data import SequenceSamples, epoch_orders, select_frames, training_windows
from paper_repro.errors import PaperReproError
from paper_repro.scoring.relative_poses import trajectory_from_relative
from paper_repro.tum.files import read_frame_list


def test_select_frames_on_real_30hz_stamps_gives_10hz(tum):
    stamps = read_frame_list(tum / "fr1_xyz" / "rgb.txt").timestamps_s
    picks, segments = select_frames(stamps, 10.0)
    # Each pick is the frame nearest one period after the previous one (computed here by brute force).
    expected = [0]
    while expected[-1] < len(stamps) - 1:
        later = np.arange(expected[-1] + 1, len(stamps))
        expected.append(int(later[np.argmin(np.abs(stamps[later] - stamps[expected[-1]] - 0.1))]))
    assert picks.tolist() == expected
    # fr1/xyz's stream has no hole (its longest step is 0.041 s): one segment, every third frame, 0.1 s apart to
    # within the stamps' jitter; only the stream's last frame comes sooner (0.068 s after the last full period).
    assert segments.tolist() == [0] * len(picks)
    assert len(picks) == 267 and set(np.diff(picks[:-1]).tolist()) <= {2, 3, 4}
    steps = np.diff(stamps[picks])
    assert np.all(np.abs(steps[:-1] - 0.1) < 0.005)
    assert steps[-1] == pytest.approx(0.068, abs=0.001)


def test_select_frames_breaks_segments_at_holes():
    stamps = np.concatenate([np.arange(0, 1.0, 1 / 30), np.arange(2.0, 3.0, 1 / 30)])
    picks, segments = select_frames(stamps, 10.0)
    assert segments[0] == 0 and segments[-1] == 1
    assert set(np.unique(segments)) == {0, 1}
    assert stamps[picks[segments == 1][0]] == pytest.approx(2.0)


def test_select_frames_takes_the_earlier_of_two_equally_close_frames():
    # 8 Hz (a period of 1/8 s, dyadic like the stamps): after frame 0 the candidates 1/8 -+ 1/128 are equally close.
    d = 1.0 / 128
    stamps = np.array([0.0, 0.125 - d, 0.125 + d, 0.25 - d])
    picks, segments = select_frames(stamps, 8.0)
    assert picks.tolist() == [0, 1, 3] and segments.tolist() == [0, 0, 0]  # the later one would give [0, 2, 3]


def _samples(segments_lengths):
    """Fake samples: pairs in segments of the given lengths (pairs of one segment are consecutive)."""
    first, seg, frame_seg, f = [], [], [], 0
    for k, n in enumerate(segments_lengths):
        first += list(range(f, f + n))
        seg += [k] * n
        frame_seg += [k] * (n + 1)
        f += n + 1  # the frame that ends a segment starts no pair
    p = len(first)
    return SequenceSamples(
        name="fake",
        folder=None,
        frame_stamps_s=np.arange(f, dtype=float) * 0.1,
        rgb_files=("x",) * f,
        depth_files=("x",) * f,
        frame_poses=np.tile(np.eye(4), (f, 1, 1)),
        frame_segment=np.array(frame_seg),
        pair_first=np.array(first),
        pair_targets=np.zeros((p, 6)),
        pair_imu=np.zeros((p, 10, 6), np.float32),
        pair_segment=np.array(seg),
    )


def test_window_starts_stay_inside_segments():
    s = _samples([5, 3, 8])
    starts = s.window_starts(4)
    assert starts.tolist() == [0, 1, 8, 9, 10, 11, 12]
    assert s.window_starts(4, stride=3).tolist() == [0, 9, 12]
    assert s.window_starts(9).tolist() == []


@pytest.mark.parametrize("lengths", [[5, 3, 8], [7], [1, 14], [20]])
def test_cover_windows_cover_every_pair_once(lengths):
    s = _samples(lengths)
    window = 4
    covered = np.zeros(s.n_pairs, int)
    for start, length, new in s.cover_windows(window):
        assert length == window or length == new
        assert len(set(s.pair_segment[start : start + length])) == 1
        covered[start + length - new : start + length] += 1
    assert covered.tolist() == [1] * s.n_pairs


def test_training_windows_error_names_the_fix():
    with pytest.raises(
        PaperReproError, match="no training window of 10 consecutive frame pairs.*longest gap-free run has 8"
    ):
        training_windows([_samples([5, 8])], 10, 1)


def test_epoch_orders_depend_only_on_seed_and_epoch():
    full = epoch_orders(23, 4, seed=7, epochs=range(0, 5), shuffle=True)
    resumed = epoch_orders(23, 4, seed=7, epochs=range(3, 5), shuffle=True)
    assert len(full) == 5 * 20
    np.testing.assert_array_equal(full[60:], resumed)
    assert not np.array_equal(full[:20], full[20:40])
    assert len(set(full[:20])) == 20  # whole batches of one epoch's permutation, no repeats
    with pytest.raises(PaperReproError, match="exceeds the 3 training windows"):
        epoch_orders(3, 4, 0, range(1), True)


def test_trajectory_from_relative_holds_pose_across_breaks(rng):
    poses = geometry.random_poses(rng, 6, 0.3)
    rel = geometry.pose_to_vector(geometry.relative_poses(poses))
    pair_first = np.array([0, 1, 3, 4])  # frame 2 -> 3 is a break
    traj = trajectory_from_relative(np.arange(6) * 0.1, pair_first, rel[pair_first], "rotvec")
    out = traj.poses
    np.testing.assert_allclose(out[0], np.eye(4), atol=1e-12)  # starts at the identity, no ground truth
    np.testing.assert_allclose(out[2], geometry.invert(poses[:1])[0] @ poses[2], atol=1e-9)
    np.testing.assert_allclose(out[3], out[2], atol=1e-12)  # holds its pose across the break
    later = geometry.relative_poses(out[3:6])
    np.testing.assert_allclose(later, geometry.relative_poses(poses[3:6]), atol=1e-9)


def test_cover_windows_of_a_mask_cover_its_pairs_once_and_no_other():
    s = _samples([20])
    mask = np.ones(s.n_pairs, bool)
    mask[6:9] = False  # e.g. pairs without IMU, estimated by another network
    covered = np.zeros(s.n_pairs, int)
    for start, length, new in s.cover_windows(4, mask):
        assert mask[start : start + length].all()
        covered[start + length - new : start + length] += 1
    assert covered.tolist() == mask.astype(int).tolist()
