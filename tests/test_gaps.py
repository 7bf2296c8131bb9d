"""Issue 14: estimates cover the whole sequence, whatever gaps the ground truth has.

TUM's benchmark expects an estimate of every frame and scores it at the frames that have ground truth. A
gap in the mocap ground truth (fr2/desk: 27 gaps, 23.7 s of 99.4 s) must not drop frames nor freeze the
estimate: the visual methods run on the images straight through it, and the IMU's short gaps are bridged.
"""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from paper_repro import geometry
from paper_repro.config import load_experiment
from paper_repro.data import (
    SequenceSamples,
    input_statistics,
    load_prediction_samples,
    load_sequence_frames,
    load_sequence_samples,
)
from paper_repro.imu import bridge_gaps, bridge_rng, ideal_imu, imu_covers
from paper_repro.scoring.pair_rpe import pair_rpe
from paper_repro.scoring.relative_poses import trajectory_from_relative
from paper_repro.scoring.trajectory_errors import evaluate_trajectory
from paper_repro.tum.files import FrameList, Trajectory, read_groundtruth, write_frame_list, write_trajectory

from .conftest import REPO

BASE = REPO / "experiments" / "base.toml"
OFFICE = "trajectories/fr3_long_office_household-groundtruth.txt"
# Gaps cut out of the rendered sequence's ground truth, seconds after its first colour frame: 0.5 s and 0.4 s
# (bridged, under imu.bridge_max_gap_s) and 1.2 s (not bridged). OpenCV's estimate does not change with the gaps;
# its ATE does a little, being scored at fewer frames: 1.02-1.26x the original's over 9 layouts of 1-3 gaps of
# 0.4-1.5 s tried on this sequence, 1.15x for this one (ISSUE14_NOTES.md); holding the pose across the gaps, as
# the kit did before, scored 0.10-0.28 m against the original's 1.3 mm.
GAPS_S = ((0.5, 1.0), (2.0, 3.2), (3.9, 4.3))


def _cfg(root=None):
    overrides = [] if root is None else [f'data.root="{root}"', f'data.cache_dir="{root / "cache"}"']
    return load_experiment(BASE, overrides)


def cut_groundtruth(src, dst, gaps_s) -> None:
    """Copy a groundtruth.txt without its data rows stamped inside the absolute intervals ``gaps_s``."""
    lines = []
    for line in src.read_text().splitlines():
        if not line.startswith("#") and line.strip():
            t = float(line.split()[0])
            if any(a < t < b for a, b in gaps_s):
                continue
        lines.append(line)
    dst.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def office(tmp_path_factory, tum):
    """A 5 s sequence rendered at 10 Hz along gap-free fr3/long_office_household, and a copy with gaps cut
    into its ground truth (both with imu.txt synthesised from their own ground truth)."""
    from paper_repro.imu import write_sequence_imu
    from paper_repro.synth import load_texture_photos, synthesize_sequence

    root = tmp_path_factory.mktemp("gaps")
    cfg = _cfg(root)
    synth = dataclasses.replace(cfg.synth, workers=1)
    synthesize_sequence(
        tum / OFFICE, root / "orig", "fr3", synth, load_texture_photos(tum), start_s=20.0, duration_s=5.0, rate_hz=10.0
    )
    shutil.copytree(root / "orig", root / "gapped")
    t0 = load_sequence_frames(root / "orig", cfg, rate_hz=10.0).frame_stamps_s[0]
    cut_groundtruth(
        root / "orig" / "groundtruth.txt", root / "gapped" / "groundtruth.txt", [(t0 + a, t0 + b) for a, b in GAPS_S]
    )
    for name in ("orig", "gapped"):
        write_sequence_imu(root / name, cfg.imu)
    return root


def test_prediction_frames_run_through_groundtruth_gaps(office):
    cfg = _cfg(office)
    orig = load_prediction_samples(office / "orig", cfg, with_imu=True)
    gapped = load_prediction_samples(office / "gapped", cfg, with_imu=True)
    # The same frames and the same unbroken chain of pairs, gaps or not.
    np.testing.assert_array_equal(gapped.frame_stamps_s, orig.frame_stamps_s)
    np.testing.assert_array_equal(gapped.pair_first, orig.pair_first)
    assert len(orig.frame_stamps_s) >= 48 and orig.n_pairs == len(orig.frame_stamps_s) - 1
    # Targets only where both frames have ground truth; elsewhere NaN, and equal to the original's where present.
    t0 = orig.frame_stamps_s[0]
    rel = gapped.frame_stamps_s - t0
    inside, edge = np.zeros(len(rel), bool), np.zeros(len(rel), bool)
    for a, b in GAPS_S:
        inside |= (rel > a) & (rel < b)
        edge |= (np.abs(rel - a) < 0.02) | (np.abs(rel - b) < 0.02)  # within a ground-truth period of the cut
    assert not gapped.frame_has_groundtruth[inside & ~edge].any()
    assert gapped.frame_has_groundtruth[~inside & ~edge].all()
    assert inside.sum() >= 18
    has = gapped.pair_has_target
    assert 0 < has.sum() < gapped.n_pairs and orig.pair_has_target.all()
    np.testing.assert_allclose(gapped.pair_targets[has], orig.pair_targets[has], atol=1e-12)
    assert np.isnan(gapped.pair_targets[~has]).all()
    # IMU: the two short gaps bridged, the 1.2 s one not; no pair without IMU holds anything but NaN.
    bridged = [b - a for a, b in gapped.imu_bridged_gaps_s]
    long = [b - a for a, b in gapped.imu_long_gaps_s]
    assert len(bridged) == 2 and max(bridged) < 0.6 and len(long) == 1 and long[0] > 1.1
    assert orig.pair_has_imu.all() and gapped.pair_imu_bridged.sum() >= 8
    missing = ~gapped.pair_has_imu
    assert 10 <= missing.sum() <= 14  # the pairs that reach into the 1.2 s gap, no more
    assert np.isnan(gapped.pair_imu[missing]).all() and np.isfinite(gapped.pair_imu[~missing]).all()
    # Training keeps today's behaviour: frames only where the ground truth is, windows never across a gap.
    train = load_sequence_samples(office / "gapped", cfg)
    assert len(train.frame_stamps_s) < len(orig.frame_stamps_s) and train.pair_has_target.all()
    for s in train.window_starts(4):
        assert len(set(train.pair_segment[s : s + 4])) == 1


def test_opencv_baseline_estimates_every_frame_through_gaps(office):
    from paper_repro.baselines import opencv_trajectory

    cfg = _cfg(office)
    ate, trajs = {}, {}
    for name in ("orig", "gapped"):
        trajs[name], ok, failed = opencv_trajectory(cfg, name, 10.0)
        gt = read_groundtruth(office / name / "groundtruth.txt")
        ate[name] = evaluate_trajectory(gt, trajs[name])["ate_rmse_m"]
        assert failed == 0 and ok == len(trajs[name]) - 1
    # A pose at every 10 Hz frame, and the same poses: OpenCV ran on the images straight through the gaps.
    frames = load_prediction_samples(office / "orig", cfg).frame_stamps_s
    np.testing.assert_array_equal(trajs["orig"].timestamps_s, frames)
    np.testing.assert_array_equal(trajs["gapped"].timestamps_s, frames)
    np.testing.assert_allclose(trajs["gapped"].positions_xyz_m, trajs["orig"].positions_xyz_m, atol=1e-9)
    assert ate["orig"] < 0.05
    assert abs(ate["gapped"] - ate["orig"]) <= 0.25 * ate["orig"], ate


def _gapped_fr2_desk_pattern(tum, tmp_path):
    """A gap-free real trajectory (fr2/dishes, 100.5 s) with fr2/desk's 27 real gaps (> 0.1 s) cut at the same
    offsets from its start, written as groundtruth.txt beside 10 Hz frame lists over the whole span."""
    desk = read_groundtruth(tum / "fr2_desk" / "groundtruth.txt").timestamps_s
    steps = np.diff(desk)
    gaps = [(desk[i] - desk[0], desk[i + 1] - desk[0]) for i in np.flatnonzero(steps > 0.1)]
    full = read_groundtruth(tum / "trajectories" / "fr2_dishes-groundtruth.txt")
    t = full.timestamps_s
    rel = t - t[0]
    keep = np.ones(len(t), bool)
    for a, b in gaps:
        keep &= ~((rel > a) & (rel < b))
    folder = tmp_path / "desk_pattern"
    folder.mkdir()
    write_trajectory(folder / "groundtruth.txt", full.slice(keep))
    stamps = np.arange(t[0] + 0.05, t[-1] - 0.05, 0.1)
    write_frame_list(folder / "rgb.txt", FrameList(stamps, tuple(f"rgb/{s:.6f}.png" for s in stamps)))
    depth = stamps + 0.004
    write_frame_list(folder / "depth.txt", FrameList(depth, tuple(f"depth/{s:.6f}.png" for s in depth)))
    return folder, full, gaps


def test_exact_odometer_scores_under_a_millimetre_with_fr2_desk_gaps(tum, tmp_path):
    cfg = _cfg()
    folder, full, gaps = _gapped_fr2_desk_pattern(tum, tmp_path)
    assert len(gaps) == 27 and sum(b - a for a, b in gaps) > 23.0
    samples = load_prediction_samples(folder, cfg)
    stamps = samples.frame_stamps_s
    assert len(stamps) >= 990 and samples.n_pairs == len(stamps) - 1  # every frame, one unbroken chain
    assert (~samples.frame_has_groundtruth).sum() > 200  # over 20 s of frames have no ground truth
    # The odometer: the true motion of every pair, from the gap-free trajectory the gaps were cut from.
    true = geometry.interpolate_poses(stamps, full.timestamps_s, full.poses)
    rel = geometry.pose_to_vector(geometry.relative_poses(true)[samples.pair_first], cfg.train.rotation)
    traj = trajectory_from_relative(stamps, samples.pair_first, rel, cfg.train.rotation)
    assert len(traj) == len(stamps)
    gt = read_groundtruth(folder / "groundtruth.txt")
    metrics = evaluate_trajectory(gt, traj)
    assert metrics["ate_rmse_m"] < 1e-3 and metrics["n_estimated"] == len(stamps)
    # Scored at the frames with ground truth (TUM associates within 0.02 s, so a frame just inside a gap may count).
    assert 0 <= metrics["n_pairs"] - samples.frame_has_groundtruth.sum() <= 2 * len(gaps)
    # What the kit did before issue 14: only the frames with ground truth, the pose held across each gap.
    old = load_sequence_frames(folder, cfg, rate_hz=10.0)
    first = np.flatnonzero(old.frame_segment[1:] == old.frame_segment[:-1])
    true_old = geometry.interpolate_poses(old.frame_stamps_s, full.timestamps_s, full.poses)
    held = trajectory_from_relative(
        old.frame_stamps_s,
        first,
        geometry.pose_to_vector(geometry.relative_poses(true_old)[first], cfg.train.rotation),
        cfg.train.rotation,
    )
    assert evaluate_trajectory(gt, held)["ate_rmse_m"] > 0.1


# ------------------------------------------------------------------------------------------ pieces


def test_bridged_imu_fills_short_gaps_only_and_keeps_the_file_samples(tum):
    cfg = _cfg().imu
    full = read_groundtruth(tum / OFFICE)
    t = full.timestamps_s
    span = full.slice((t >= t[0] + 10) & (t <= t[0] + 20))
    t = span.timestamps_s
    short, long = (t[0] + 3.0, t[0] + 3.6), (t[0] + 6.0, t[0] + 7.5)
    cut = span.slice(~(((t > short[0]) & (t < short[1])) | ((t > long[0]) & (t < long[1]))))
    imu = ideal_imu(cut, cfg)
    out = bridge_gaps(cut, imu, cfg, bridge_rng(0, "x"))
    assert len(out.bridged_gaps_s) == 1 and len(out.long_gaps_s) == 1
    assert out.bridged_gaps_s[0][0] <= short[0] + 0.02 and out.long_gaps_s[0][1] >= long[1] - 0.02
    # Every file sample is kept as it was.
    keep = np.isin(out.imu.timestamps_s, imu.timestamps_s)
    np.testing.assert_array_equal(out.imu.accel_mps2[keep], imu.accel_mps2)
    assert out.n_filled == len(out.imu) - len(imu) >= 0.6 * 100
    assert len(out.edges_s) == 4  # both ends of the trajectory and both sides of the long gap
    starts = np.array([short[0] + 0.1, long[0] + 0.5])
    assert not imu_covers(imu, starts, starts + 0.1, 10).any()
    assert imu_covers(out.imu, starts, starts + 0.1, 10).tolist() == [True, False]
    # The bridged samples follow the true motion: within the noise sigma of the gap-free IMU.
    truth = ideal_imu(span, cfg)
    new = ~keep & (out.imu.timestamps_s > short[0] - 0.2) & (out.imu.timestamps_s < short[1] + 0.2)
    assert new.sum() >= 0.6 * 100
    at = np.searchsorted(truth.timestamps_s, out.imu.timestamps_s[new])
    assert np.allclose(truth.timestamps_s[at], out.imu.timestamps_s[new])
    err = out.imu.accel_mps2[new] - truth.accel_mps2[at]
    assert np.sqrt(np.mean(err**2)) < 1.5 * cfg.sigma_acc  # noise sigma plus the interpolation's own error


def test_training_never_sees_a_nan_target():
    n = 12
    targets = np.full((n, 6), 0.01)
    targets[5] = np.nan
    s = SequenceSamples(
        name="fake",
        folder=None,
        frame_stamps_s=np.arange(n + 1) * 0.1,
        rgb_files=("x",) * (n + 1),
        depth_files=("x",) * (n + 1),
        frame_poses=np.tile(np.eye(4), (n + 1, 1, 1)),
        frame_segment=np.zeros(n + 1, int),
        pair_first=np.arange(n),
        pair_targets=targets,
        pair_imu=np.ones((n, 10, 6), np.float32),
        pair_segment=np.zeros(n, int),
    )
    assert s.window_starts(4).tolist() == [0, 1, 6, 7, 8]
    stats = input_statistics([s], [])
    assert np.isfinite(stats["pose_mean"]).all() and np.allclose(stats["pose_mean"], 0.01)


def test_pair_rpe_ignores_pairs_without_a_target():
    target = np.array([[0.1, 0, 0, 0, 0, 0], [np.nan] * 6, [0.2, 0, 0, 0, 0, 0]])
    predicted = np.array([[0.1, 0, 0, 0, 0, 0], [5.0, 0, 0, 0, 0, 0], [0.1, 0, 0, 0, 0, 0]])
    r = pair_rpe(predicted, target, "rotvec")
    assert r.n_pairs == 2
    assert r.rpe_trans_m == pytest.approx(np.sqrt(0.1**2 / 2))
    assert r.zero_rpe_trans_m == pytest.approx(np.sqrt((0.1**2 + 0.2**2) / 2))


def test_coverage_sidecar_path_and_header_name_the_bridged_spans():
    from paper_repro.scoring.sequence_estimate import SequencePrediction, coverage_path

    assert coverage_path("a/b/imu-seed0.txt").name == "imu-seed0.coverage.json"
    coverage = {
        "frames": 3,
        "frame_rate_hz": 10.0,
        "frames_without_groundtruth": 1,
        "image_breaks_s": [],
        "sidecar": "imu-seed0.coverage.json",
        "imu": {
            "bridged_gaps_s": [[1.0, 1.5]],
            "filled_ends_s": [],
            "bridge_max_gap_s": 1.0,
            "pairs_bridged": 6,
            "pairs_handed_over": 0,
            "handed_to": "",
        },
    }
    traj = Trajectory.from_poses(np.arange(3) * 0.1, np.tile(np.eye(4), (3, 1, 1)))
    lines = SequencePrediction(traj, coverage).header_lines()
    assert "IMU bridged over 1 ground-truth gaps up to 1 s and filled at 0 trimmed ends (6 pairs)" in lines[1]
    json.dumps(coverage)


# ------------------------------------------------------------------------------------------ real frames


def _groundtruth_at(rows: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Poses of groundtruth rows ``[t x y z qx qy qz qw]`` at ``stamps``: positions linearly, rotations by slerp."""
    from scipy.spatial.transform import Rotation, Slerp

    poses = np.tile(np.eye(4), (len(stamps), 1, 1))
    poses[:, :3, :3] = Slerp(rows[:, 0], Rotation.from_quat(rows[:, 4:8]))(stamps).as_matrix()
    poses[:, :3, 3] = np.stack([np.interp(stamps, rows[:, 0], rows[:, 1 + k]) for k in range(3)], axis=1)
    return poses


def test_prediction_samples_of_real_frames_through_a_groundtruth_gap(tum, tmp_path):
    # Every 30 Hz frame of the real fr1/desk folder, 0.11 s of its ground truth cut around frame 4: prediction
    # keeps all nine frames in one chain; frames 3-5 have no ground truth (their bracketing poses are over
    # max_gap_s apart), so exactly the pairs touching them have no target. imu.txt is first the full trajectory's.
    from paper_repro.imu import imu_window, write_sequence_imu
    from paper_repro.tum.files import read_imu

    folder = tmp_path / "desk"
    shutil.copytree(tum / "fr1_desk_first9", folder)
    cfg = load_experiment(BASE, ["data.frame_rate_hz=30.0"])
    write_sequence_imu(folder, cfg.imu)
    stamps = np.array([float(line.split()[0]) for line in (folder / "rgb.txt").read_text().splitlines()[3:]])
    gt_path = folder / "groundtruth.txt"
    cut_groundtruth(tum / "fr1_desk_first9" / "groundtruth.txt", gt_path, [(stamps[4] - 0.055, stamps[4] + 0.055)])
    rows = np.loadtxt(gt_path, comments="#")
    after = np.searchsorted(rows[:, 0], stamps)
    has_gt = rows[after, 0] - rows[after - 1, 0] <= cfg.imu.max_gap_s  # bracketing poses close enough
    assert has_gt.tolist() == [True] * 3 + [False] * 3 + [True] * 3

    s = load_prediction_samples(folder, cfg, with_imu=True)
    np.testing.assert_array_equal(s.frame_stamps_s, stamps)
    assert s.pair_first.tolist() == list(range(8)) and s.frame_segment.tolist() == [0] * 9
    assert s.frame_has_groundtruth.tolist() == has_gt.tolist()
    with_target = has_gt[:-1] & has_gt[1:]
    assert s.pair_has_target.tolist() == with_target.tolist()
    poses = _groundtruth_at(rows, stamps)
    for k in np.flatnonzero(with_target):
        expected = geometry.pose_to_vector(np.linalg.inv(poses[k]) @ poses[k + 1])[0]
        np.testing.assert_allclose(s.pair_targets[k], expected, atol=1e-10)
    assert np.isnan(s.pair_targets[~with_target]).all()
    # The file's IMU covers every pair: each window is the file's, exactly, none bridged.
    imu = read_imu(folder / "imu.txt")
    assert s.pair_has_imu.all() and not s.pair_imu_bridged.any()
    for k in range(8):
        np.testing.assert_array_equal(s.pair_imu[k], imu_window(imu, stamps[k], stamps[k + 1], 3).astype(np.float32))
    # Training on the same folder: only the frames with ground truth, the same targets, the same IMU.
    train = load_sequence_samples(folder, cfg)
    np.testing.assert_array_equal(train.frame_stamps_s, stamps[has_gt])
    assert train.pair_first.tolist() == [0, 1, 3, 4]
    np.testing.assert_array_equal(train.pair_targets, s.pair_targets[[0, 1, 6, 7]])
    np.testing.assert_array_equal(train.pair_imu, s.pair_imu[[0, 1, 6, 7]])

    # imu.txt synthesised from the cut ground truth, as `paper-repro imu` makes it: no sample within edge_trim_s of
    # the gap, which covers all nine frames. The gap (0.11 s) is under bridge_max_gap_s: every window is bridged,
    # from the fit across the gap, and follows the true motion to within the noise.
    write_sequence_imu(folder, cfg.imu)
    bridged = load_prediction_samples(folder, cfg, with_imu=True)
    assert not imu_covers(read_imu(folder / "imu.txt"), stamps[:-1], stamps[1:], 3).any()
    assert bridged.pair_has_imu.all() and bridged.pair_imu_bridged.all()
    gap = [(float(rows[i, 0]), float(rows[i + 1, 0])) for i in np.flatnonzero(np.diff(rows[:, 0]) > cfg.imu.max_gap_s)]
    assert len(gap) == 1 and bridged.imu_bridged_gaps_s == tuple(gap) and bridged.imu_long_gaps_s == ()
    ideal = ideal_imu(read_groundtruth(tum / "fr1_desk_first9" / "groundtruth.txt"), cfg.imu)
    truth = np.stack([imu_window(ideal, stamps[k], stamps[k + 1], 3) for k in range(8)])
    err = bridged.pair_imu.astype(np.float64) - truth
    assert np.sqrt(np.mean(err[..., :3] ** 2)) < 1.5 * cfg.imu.sigma_acc
    assert np.sqrt(np.mean(err[..., 3:] ** 2)) < 1.5 * cfg.imu.sigma_gyro
    np.testing.assert_array_equal(bridged.pair_targets, s.pair_targets)
