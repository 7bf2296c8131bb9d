from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro import geometry as g
from paper_repro.errors import PaperReproError
from paper_repro.evaluate import absolute_trajectory_error, evaluate_trajectory, relative_pose_error
from paper_repro.tum.files import Trajectory, read_groundtruth, write_trajectory


@pytest.fixture(scope="module")
def fr2_gt(tum):
    return read_groundtruth(tum / "fr2_desk" / "groundtruth.txt")


def _transform(traj: Trajectory, pose: np.ndarray) -> Trajectory:
    return Trajectory.from_poses(traj.timestamps_s, pose @ traj.poses)


def _alignment_free_noise(rng, positions, rms_m):
    """Noise whose best rigid alignment is the identity (to first order): it is orthogonal to every
    translation and small rotation of the point set, so the ATE must equal its RMS."""
    n = len(positions)
    centred = positions - positions.mean(axis=0)
    basis = [np.tile(np.eye(3)[k], (n, 1)).ravel() for k in range(3)]
    basis += [np.cross(np.eye(3)[k], centred).ravel() for k in range(3)]
    a = np.stack(basis, axis=1)
    e = rng.normal(size=3 * n)
    e -= a @ np.linalg.lstsq(a, e, rcond=None)[0]
    e = e.reshape(n, 3)
    return e * (rms_m / np.sqrt(np.mean(np.sum(e**2, axis=1))))


def test_ate_zero_against_itself(fr2_gt):
    result = absolute_trajectory_error(fr2_gt, fr2_gt)
    assert result.ate_rmse_m == pytest.approx(0.0, abs=1e-9)
    assert result.n_pairs == len(fr2_gt)


def test_ate_invariant_to_rigid_transform_of_estimate(fr2_gt, rng):
    noisy = Trajectory(
        fr2_gt.timestamps_s, fr2_gt.positions_xyz_m + rng.normal(0, 0.02, (len(fr2_gt), 3)), fr2_gt.quats_xyzw
    )
    base = absolute_trajectory_error(fr2_gt, noisy).ate_rmse_m
    for pose in g.random_poses(rng, 3, translation_scale_m=5.0):
        moved = absolute_trajectory_error(fr2_gt, _transform(noisy, pose)).ate_rmse_m
        assert moved == pytest.approx(base, rel=1e-9)
    assert absolute_trajectory_error(fr2_gt, _transform(fr2_gt, pose)).ate_rmse_m < 1e-9


def test_ate_equals_injected_noise_on_real_groundtruth(fr2_gt, rng):
    noise = _alignment_free_noise(rng, fr2_gt.positions_xyz_m, rms_m=0.05)
    est = Trajectory(fr2_gt.timestamps_s, fr2_gt.positions_xyz_m + noise, fr2_gt.quats_xyzw)
    moved = _transform(est, g.random_poses(rng, 1, translation_scale_m=3.0)[0])
    result = absolute_trajectory_error(fr2_gt, moved)
    assert result.ate_rmse_m == pytest.approx(0.05, rel=1e-4)
    # Plain Gaussian noise of sigma per axis: ATE -> sigma * sqrt(3) for a long trajectory.
    gauss = Trajectory(
        fr2_gt.timestamps_s, fr2_gt.positions_xyz_m + rng.normal(0, 0.01, (len(fr2_gt), 3)), fr2_gt.quats_xyzw
    )
    assert absolute_trajectory_error(fr2_gt, gauss).ate_rmse_m == pytest.approx(0.01 * np.sqrt(3), rel=0.02)


def test_ate_uses_tum_association_window(fr2_gt):
    # An estimate at 10 Hz whose stamps are shifted by 30 ms can still associate (gt is 300 Hz), but an
    # estimate entirely outside the ground truth's span cannot.
    est = fr2_gt.slice(slice(0, None, 30))
    assert absolute_trajectory_error(fr2_gt, est).n_pairs == len(est)
    far = Trajectory(est.timestamps_s + 1000.0, est.positions_xyz_m, est.quats_xyzw)
    with pytest.raises(PaperReproError, match="have a ground-truth pose within 0.02 s"):
        absolute_trajectory_error(fr2_gt, far)


def test_ate_of_zero_motion_is_spread_of_groundtruth(fr2_gt):
    still = Trajectory(
        fr2_gt.timestamps_s, np.zeros_like(fr2_gt.positions_xyz_m), np.tile([0, 0, 0, 1.0], (len(fr2_gt), 1))
    )
    centred = fr2_gt.positions_xyz_m - fr2_gt.positions_xyz_m.mean(axis=0)
    expected = np.sqrt(np.mean(np.sum(centred**2, axis=1)))
    assert absolute_trajectory_error(fr2_gt, still).ate_rmse_m == pytest.approx(expected, rel=1e-9)


def test_rpe_per_frame_recovers_a_constant_step_error(fr2_gt):
    gt = fr2_gt.slice(slice(0, 3000, 30))
    err = np.eye(4)
    err[:3, :3] = Rotation.from_rotvec([0.0, np.radians(0.5), 0.0]).as_matrix()
    err[:3, 3] = [0.003, 0.0, -0.004]
    rel = g.relative_poses(gt.poses) @ err
    est = Trajectory.from_poses(gt.timestamps_s, g.integrate_relative(rel, gt.poses[0]))
    rpe = relative_pose_error(gt, est)
    assert rpe.trans_rmse_m == pytest.approx(0.005, rel=1e-9)
    assert rpe.rot_rmse_deg == pytest.approx(0.5, rel=1e-9)
    assert rpe.n_pairs == len(gt) - 1
    assert relative_pose_error(gt, gt).trans_rmse_m < 1e-12


def test_rpe_per_second_on_a_scaled_straight_line():
    stamps = np.arange(0.0, 10.0, 0.1)
    speed = 0.3  # m/s along x
    positions = np.stack([speed * stamps, np.zeros_like(stamps), np.zeros_like(stamps)], axis=1)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(stamps), 1))
    gt = Trajectory(stamps, positions, quats)
    est = Trajectory(stamps, 1.1 * positions, quats)
    rpe = relative_pose_error(gt, est, delta_s=1.0)
    assert rpe.trans_rmse_m == pytest.approx(0.1 * speed, rel=1e-9)
    assert rpe.rot_rmse_deg == pytest.approx(0.0, abs=1e-9)
    per_frame = relative_pose_error(gt, est)
    assert per_frame.trans_rmse_m == pytest.approx(0.1 * speed * 0.1, rel=1e-9)


def test_evaluate_cli_prints_and_writes_json(tmp_path, fr2_gt, capsys):
    from paper_repro.cli import main

    est = fr2_gt.slice(slice(0, 2000, 10))
    write_trajectory(tmp_path / "est.txt", est)
    write_trajectory(tmp_path / "gt.txt", fr2_gt)
    code = main(["evaluate", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--json", str(tmp_path / "m.json")])
    assert code == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("ate_rmse_m ")
    assert float(out.splitlines()[0].split()[1]) < 1e-5
    record = json.loads((tmp_path / "m.json").read_text())
    for key in ("ate_rmse_m", "n_pairs", "rpe_trans_m", "rpe_rot_deg", "rpe_trans_m_per_s"):
        assert key in record
    assert record["n_pairs"] == 200
    assert evaluate_trajectory(fr2_gt, est)["n_pairs"] == 200
