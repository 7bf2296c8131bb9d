from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro import geometry as g
from paper_repro.errors import PaperReproError
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error, relative_pose_error
from paper_repro.tum.files import Trajectory, read_groundtruth, read_trajectory

from .conftest import REPO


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
    # A 10 Hz ground truth (every 30th pose of fr2/desk, 0.099-0.1 s apart) and the same poses stamped 15 ms and
    # 25 ms late: within TUM's 0.02 s every pose associates with its own, beyond it none does.
    gt = fr2_gt.slice(slice(0, None, 30))
    for shift_s, max_diff_s, associated in ((0.015, 0.02, True), (0.025, 0.02, False), (0.025, 0.03, True)):
        est = Trajectory(gt.timestamps_s + shift_s, gt.positions_xyz_m, gt.quats_xyzw)
        if associated:
            result = absolute_trajectory_error(gt, est, max_diff_s)
            assert result.n_pairs == len(est)
            np.testing.assert_array_equal(result.pairs, np.stack([np.arange(len(gt))] * 2, axis=1))
            assert result.ate_rmse_m < 1e-9
        else:
            with pytest.raises(PaperReproError, match=f"only 0 of {len(est)} .* within {max_diff_s} s"):
                absolute_trajectory_error(gt, est, max_diff_s)
    far = Trajectory(gt.timestamps_s + 1000.0, gt.positions_xyz_m, gt.quats_xyzw)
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


# --------------------------------------------------------------------------------------------------------
# Metric wiring: every key of `evaluate --json` and of metrics.json against a value computed here

STAMP0_S = 1305031450.0  # inside fr1/desk's ground truth; stamps k / 8 s after it are exact in binary


def _write_tum(path, stamps, poses) -> None:
    quats = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    rows = np.hstack([stamps[:, None], poses[:, :3, 3], quats])
    np.savetxt(path, rows, fmt=["%.6f"] + ["%.9f"] * 7, header="timestamp tx ty tz qx qy qz qw")


def _read_tum(path):
    rows = np.loadtxt(path, comments="#")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :3] = Rotation.from_quat(rows[:, 4:8]).as_matrix()
    poses[:, :3, 3] = rows[:, 1:4]
    return rows[:, 0], poses


def _known_estimate(tum, rng, n=48):
    """A 6 s, 8 Hz ground truth along real fr1/desk motion and an estimate of it whose position errors ``e`` are
    orthogonal to every rigid motion of the point set (sum e = 0, sum p x e = 0): its best rigid alignment is then
    exactly the identity, so its ATE errors are |e|, with a heavy tail (mean, median, max and RMSE all apart). Its
    rotations carry small random errors, which the ATE ignores and the RPE sees."""
    from scipy.spatial.transform import Slerp

    raw = np.loadtxt(tum / "fr1_desk_first9" / "groundtruth.txt", comments="#")
    stamps = STAMP0_S + np.arange(n) / 8.0
    gt = np.tile(np.eye(4), (n, 1, 1))
    gt[:, :3, :3] = Slerp(raw[:, 0], Rotation.from_quat(raw[:, 4:8]))(stamps).as_matrix()
    gt[:, :3, 3] = np.stack([np.interp(stamps, raw[:, 0], raw[:, 1 + k]) for k in range(3)], axis=1)
    centred = gt[:, :3, 3] - gt[:, :3, 3].mean(axis=0)
    basis = [np.tile(np.eye(3)[k], (n, 1)).ravel() for k in range(3)]
    basis += [np.cross(np.eye(3)[k], centred).ravel() for k in range(3)]
    a = np.stack(basis, axis=1)
    # Heavy-tailed white errors plus a slow swing of period 2 s (felt over a second more than over a frame).
    swing = np.sin(np.pi * np.arange(n) / 8.0)
    e = (rng.standard_t(2, (n, 3)) * 0.01 + np.outer(swing, [0.03, 0.0, -0.02])).ravel()
    e = (e - a @ np.linalg.lstsq(a, e, rcond=None)[0]).reshape(n, 3)
    assert np.abs(e.sum(axis=0)).max() < 1e-12 and np.abs(np.cross(centred, e).sum(axis=0)).max() < 1e-12
    # Identity is the best rotation when sum p (p + e)^T is symmetric (it is) and positive definite.
    assert np.linalg.eigvalsh(centred.T @ (centred + e)).min() > 0
    est = gt.copy()
    est[:, :3, 3] += e
    wobble = rng.normal(0, 0.003, (n, 3)) + np.outer(swing, [0.0, 0.02, 0.01])
    est[:, :3, :3] = est[:, :3, :3] @ Rotation.from_rotvec(wobble).as_matrix()
    return stamps, gt, est


def _rpe(gt, est, i, j):
    trans, rot = [], []
    for a, b in zip(i, j, strict=True):
        err = np.linalg.inv(np.linalg.inv(gt[a]) @ gt[b]) @ (np.linalg.inv(est[a]) @ est[b])
        trans.append(np.linalg.norm(err[:3, 3]))
        rot.append(np.degrees(Rotation.from_matrix(err[:3, :3]).magnitude()))
    return float(np.sqrt(np.mean(np.square(trans)))), float(np.sqrt(np.mean(np.square(rot))))


def _expected_metrics(gt_path, est_path, max_diff_s) -> dict:
    """Every metric of an estimate whose k-th pose associates with the ground truth's k-th, from the files."""
    _, gt = _read_tum(gt_path)
    stamps, est = _read_tum(est_path)
    errors = np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1)  # the alignment is the identity (above)
    n = len(stamps)
    per_frame = _rpe(gt, est, range(n - 1), range(1, n))
    # Per second: from each pose, to the one whose stamp is closest to 1 s later (none past the last stamp).
    i = [a for a in range(n) if stamps[a] + 1.0 <= stamps[-1]]
    j = [int(np.argmin(np.abs(stamps - (stamps[a] + 1.0)))) for a in i]
    per_second = _rpe(gt, est, i, j)
    return {
        "ate_rmse_m": float(np.sqrt(np.mean(errors**2))),
        "ate_mean_m": float(errors.mean()),
        "ate_median_m": float(np.median(errors)),
        "ate_max_m": float(errors.max()),
        "n_pairs": n,
        "n_estimated": n,
        "rpe_trans_m": per_frame[0],
        "rpe_rot_deg": per_frame[1],
        "max_diff_s": max_diff_s,
        "rpe_trans_m_per_s": per_second[0],
        "rpe_rot_deg_per_s": per_second[1],
    }


def _assert_metrics(record: dict, expected: dict) -> None:
    for key, value in expected.items():
        if isinstance(value, int):
            assert record[key] == value, key
        else:
            assert record[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


def test_known_estimate_has_distinct_metrics(tum, tmp_path, rng):
    stamps, gt, est = _known_estimate(tum, rng)
    _write_tum(tmp_path / "gt.txt", stamps, gt)
    _write_tum(tmp_path / "est.txt", stamps, est)
    m = _expected_metrics(tmp_path / "gt.txt", tmp_path / "est.txt", 0.02)
    # Apart by more than the tolerances: a metric filled with another's value cannot pass.
    values = [m[k] for k in ("ate_rmse_m", "ate_mean_m", "ate_median_m", "ate_max_m")]
    values += [m[k] for k in ("rpe_trans_m", "rpe_rot_deg", "rpe_trans_m_per_s", "rpe_rot_deg_per_s")]
    assert min(abs(a - b) / max(a, b) for k, a in enumerate(values) for b in values[k + 1 :]) > 0.05
    # The 1 s pairs are 8 poses apart; the alignment really is the identity.
    assert len([a for a in range(48) if stamps[a] + 1.0 <= stamps[-1]]) == 40
    ate = absolute_trajectory_error(read_groundtruth(tmp_path / "gt.txt"), read_trajectory(tmp_path / "est.txt"))
    np.testing.assert_allclose(ate.alignment.matrix, np.eye(4), atol=1e-9)
    assert (
        relative_pose_error(
            read_groundtruth(tmp_path / "gt.txt"), read_trajectory(tmp_path / "est.txt"), delta_s=1.0
        ).n_pairs
        == 40
    )


@pytest.mark.parametrize("shift_s", [0.0, 0.015])
def test_evaluate_cli_prints_and_writes_every_metric(tmp_path, tum, rng, capsys, shift_s):
    from paper_repro.cli import main

    stamps, gt, est = _known_estimate(tum, rng)
    _write_tum(tmp_path / "gt.txt", stamps, gt)
    _write_tum(tmp_path / "est.txt", stamps + shift_s, est)  # 15 ms late: still within --max-diff 0.02
    args = ["evaluate", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--max-diff", "0.02"]
    assert main([*args, "--json", str(tmp_path / "m.json")]) == 0
    expected = _expected_metrics(tmp_path / "gt.txt", tmp_path / "est.txt", 0.02)
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["ate_rmse_m", "n_pairs", "rpe_trans_m", "rpe_rot_deg"]
    for line in lines:
        key, value = line.split()
        assert float(value) == pytest.approx(expected[key], abs=1e-6), key
    record = json.loads((tmp_path / "m.json").read_text())
    assert set(record) == {"groundtruth", "estimate", *expected}
    assert record["groundtruth"] == str(tmp_path / "gt.txt") and record["estimate"] == str(tmp_path / "est.txt")
    _assert_metrics(record, expected)


def test_evaluate_cli_refuses_stamps_outside_max_diff(tmp_path, tum, rng, capsys):
    from paper_repro.cli import main

    stamps, gt, est = _known_estimate(tum, rng)
    _write_tum(tmp_path / "gt.txt", stamps, gt)
    _write_tum(tmp_path / "est.txt", stamps + 0.025, est)  # 25 ms late: no pose within 0.02 s of the ground truth
    args = ["evaluate", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--json", str(tmp_path / "m.json")]
    assert main([*args, "--max-diff", "0.02"]) == 2
    assert "only 0 of 48 estimated poses have a ground-truth pose within 0.02 s" in capsys.readouterr().err
    assert not (tmp_path / "m.json").exists()
    assert main([*args, "--max-diff", "0.03"]) == 0
    _assert_metrics(
        json.loads((tmp_path / "m.json").read_text()),
        _expected_metrics(tmp_path / "gt.txt", tmp_path / "est.txt", 0.03),
    )


def test_metrics_json_entries_are_the_files_metrics(tmp_path, tum, rng):
    import hashlib

    from paper_repro.config import load_experiment
    from paper_repro.report.metrics import evaluate_all

    results, root = tmp_path / "results", tmp_path / "data"
    experiment = tmp_path / "wiring.toml"
    experiment.write_text(
        f'base = "{REPO / "experiments" / "base.toml"}"\n'
        f'[data]\nsource = "tum"\nroot = "{root}"\n[predict]\nresults_root = "{results}"\n'
        "[evaluate]\nmax_diff_s = 0.03\n"
        '[splits.s]\ntrain = ["other"]\ntest = ["seq"]\n'
    )
    cfg = load_experiment(experiment)
    stamps, gt, est = _known_estimate(tum, rng)
    seq = root / "seq"
    seq.mkdir(parents=True)
    (seq / "rgb.txt").write_text("# none\n")
    (seq / "depth.txt").write_text("# none\n")
    _write_tum(seq / "groundtruth.txt", stamps, gt)
    folder = results / "wiring" / "trajectories" / "s" / "seq"
    folder.mkdir(parents=True)
    _write_tum(folder / "fused-seed3.txt", stamps + 0.025, est)  # associates only within the config's 0.03 s
    other = gt.copy()
    other[:, :3, 3] += rng.normal(0, 0.02, (len(gt), 3)) * np.array([1.0, 0.0, 0.0])
    _write_tum(folder / "zero.txt", stamps, other)
    record = json.loads(evaluate_all(cfg).read_text())
    assert set(record) == {
        "version",
        "experiment",
        "data_source",
        "config",
        "max_diff_s",
        "deviations",
        "methods",
        "entries",
    }
    # what each method is: the base profile's fused network is the paper's; zero motion a baseline
    assert (
        record["methods"]["fused"]["group"].startswith("learned")
        and record["methods"]["fused"]["classical_inputs"] == []
    )
    assert record["methods"]["zero"] == {
        "title": "Zero motion (no estimate)",
        "group": "classical baselines",
        "classical_inputs": [],
    }
    assert record["version"] == 1 and record["experiment"] == "wiring" and record["data_source"] == "tum"
    assert record["max_diff_s"] == 0.03 and record["config"] == str(results / "wiring" / "config.toml")
    gt_rows = [line for line in (seq / "groundtruth.txt").read_text().splitlines() if not line.startswith("#")]
    entries = {e["method"]: e for e in record["entries"]}
    assert len(record["entries"]) == 2
    for method, seed, name in (("fused", 3, "fused-seed3.txt"), ("zero", None, "zero.txt")):
        entry, path = entries[method], folder / name
        expected = _expected_metrics(seq / "groundtruth.txt", path, 0.03)
        if method == "zero":  # not aligned by the identity: its ATE from an alignment computed here
            ate = absolute_trajectory_error(read_groundtruth(seq / "groundtruth.txt"), read_trajectory(path), 0.03)
            errors = np.linalg.norm(ate.est_positions_aligned_xyz_m - ate.gt_positions_xyz_m, axis=1)
            _, g = _read_tum(seq / "groundtruth.txt")
            _, o = _read_tum(path)
            r, t = _best_rigid(o[:, :3, 3], g[:, :3, 3])
            mine = np.linalg.norm(o[:, :3, 3] @ r.T + t - g[:, :3, 3], axis=1)
            np.testing.assert_allclose(errors, mine, atol=1e-9)
            expected.update(
                ate_rmse_m=float(np.sqrt(np.mean(mine**2))),
                ate_mean_m=float(mine.mean()),
                ate_median_m=float(np.median(mine)),
                ate_max_m=float(mine.max()),
            )
        assert set(entry) == {
            "split",
            "sequence",
            "method",
            "seed",
            "data_source",
            "trajectory",
            "trajectory_sha256",
            "groundtruth",
            "groundtruth_sha256",
            "groundtruth_provenance",
            *expected,
        }
        assert (entry["split"], entry["sequence"], entry["method"], entry["seed"]) == ("s", "seq", method, seed)
        assert entry["data_source"] == "tum" and entry["trajectory"] == str(path)
        assert entry["trajectory_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert entry["groundtruth"] == str(seq / "groundtruth.txt")
        assert entry["groundtruth_sha256"] == hashlib.sha256((seq / "groundtruth.txt").read_bytes()).hexdigest()
        assert entry["groundtruth_provenance"] == {
            "rows": len(stamps),
            "rows_sha256": hashlib.sha256("\n".join(gt_rows).encode()).hexdigest(),
            "source": str(seq / "groundtruth.txt"),
        }
        _assert_metrics(entry, expected)


def _best_rigid(source, target):
    """Least-squares rotation and translation with target ~ R source + t (Kabsch, written out here)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((target - mu_t).T @ (source - mu_s))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    r = u @ d @ vt
    return r, mu_t - r @ mu_s
