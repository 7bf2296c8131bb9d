"""The error budget (paper_repro.report.budget) and the motion scores (paper_repro.scoring.motion_scores): perturbation,
the ATE curve, the crossing, the gyro limit, decomposition."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro.config import load_experiment
from paper_repro.errors import ConfigError, PaperReproError
from paper_repro.geometry import integrate_relative, relative_poses
from paper_repro.imu import ideal_imu
from paper_repro.report.budget import (
    ATECurve,
    ate_curve,
    gyro_relative_rotations,
    make_budget,
    perturbed_trajectory,
    required_rpe,
    with_rotations,
)
from paper_repro.scoring.motion_scores import (
    decompose,
    fitted_translation_scale,
    groundtruth_at,
    with_translation_scale,
)
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error, evaluate_trajectory, relative_pose_error
from paper_repro.tum.files import Trajectory, read_groundtruth, write_trajectory

BASE = Path(__file__).resolve().parents[1] / "experiments" / "base.toml"


@pytest.fixture(scope="module")
def fr1_desk2(tum) -> tuple[Trajectory, Trajectory]:
    """A real hand-held span (fr1/desk2, gap-free) and its ground truth at 10 Hz stamps inside it."""
    gt = read_groundtruth(tum / "trajectories" / "fr1_desk2-groundtruth.txt")
    t0 = gt.timestamps_s[0]
    gt = gt.slice(gt.timestamps_s <= t0 + 20.0)
    stamps = np.arange(t0 + 0.5, t0 + 19.5, 0.1)
    return gt, groundtruth_at(gt, stamps)


def test_no_error_gives_the_ground_truth(fr1_desk2, rng):
    gt, reference = fr1_desk2
    est = perturbed_trajectory(reference, 0.0, 0.0, rng)
    np.testing.assert_allclose(est.positions_xyz_m, reference.positions_xyz_m, atol=1e-9)
    assert absolute_trajectory_error(gt, est).ate_rmse_m < 1e-3  # only the 10 Hz interpolation against the mocap rows
    same = relative_pose_error(reference, est)
    assert (same.trans_rmse_m, same.rot_rmse_deg) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_rpe_against_the_reference_measures_the_error_put_in(fr1_desk2, rng):
    _, reference = fr1_desk2
    sigma_deg, sigma_m = 0.4, 0.004
    est = perturbed_trajectory(reference, np.radians(sigma_deg), sigma_m, rng)
    measured = relative_pose_error(reference, est)
    trans_m, rot_deg = measured.trans_rmse_m, measured.rot_rmse_deg
    assert trans_m == pytest.approx(sigma_m * np.sqrt(3), rel=0.1)
    assert rot_deg == pytest.approx(sigma_deg * np.sqrt(3), rel=0.1)


def test_ate_grows_with_the_per_frame_error(fr1_desk2, rng):
    gt, reference = fr1_desk2
    curve = ate_curve(gt, reference, "rotation", np.array([0.05, 0.5, 5.0]), 6, rng)
    assert np.all(np.diff(curve.ate_median_m) > 0)
    np.testing.assert_allclose(curve.rpe, [0.05, 0.5, 5.0], rtol=0.15)  # the measured RPE is the one asked for
    assert np.all(curve.ate_low_m <= curve.ate_median_m) and np.all(curve.ate_median_m <= curve.ate_high_m)
    with pytest.raises(ValueError, match="kind"):
        ate_curve(gt, reference, "scale", np.array([1.0]), 1, rng)


def test_required_rpe_interpolates_log_log():
    rpe = np.array([0.1, 1.0, 10.0])
    curve = ATECurve("rotation", rpe, ate_median_m=rpe * 0.1, ate_low_m=rpe * 0.1, ate_high_m=rpe * 0.1, draws=1)
    assert required_rpe(curve, 0.05) == pytest.approx(0.5)  # ATE = 0.1 * RPE exactly, in log-log a straight line
    assert required_rpe(curve, 0.001) is None  # even the smallest grid point misses
    assert required_rpe(curve, 5.0) == pytest.approx(10.0)  # every point meets it: at least the largest


def test_gyro_rotation_matches_the_motion_it_was_synthesised_from(fr1_desk2):
    gt, reference = fr1_desk2
    config = dataclasses.replace(load_experiment(BASE).imu, sigma_gyro=0.0, sigma_acc=0.0)
    rotations, pairs = gyro_relative_rotations(ideal_imu(gt, config), reference.timestamps_s, 10)
    assert len(pairs) >= 0.9 * (len(reference) - 1)  # the pairs beside fr1/desk2's short mocap gaps have none
    assert len(pairs) < len(reference) - 1
    true = Rotation.from_matrix(relative_poses(reference.poses)[pairs, :3, :3])
    error_deg = np.degrees((true.inv() * rotations).magnitude())
    # The spline the IMU is synthesised from smooths the mocap's own jitter (8 Hz cutoff), and the nearest of the
    # 100 Hz samples stands for each tenth of the interval: ~0.2 deg per frame against the mocap rows.
    assert np.sqrt(np.mean(error_deg**2)) < 0.3
    assert np.degrees(true.magnitude()).mean() > 5 * np.sqrt(np.mean(error_deg**2))
    replaced = with_rotations(reference, rotations, pairs)
    assert absolute_trajectory_error(gt, replaced).ate_rmse_m < 0.02


def test_decompose_true_zero_and_half_translation(fr1_desk2):
    gt, reference = fr1_desk2
    exact = decompose(gt, reference)
    assert exact.gain_translation == pytest.approx(1.0) and exact.gain_rotation == pytest.approx(1.0)
    assert exact.ate_rotation_only_m < 1e-3 and exact.ate_translation_only_m < 1e-3

    zero = Trajectory.from_poses(reference.timestamps_s, np.tile(reference.poses[0], (len(reference), 1, 1)))
    still = decompose(gt, zero)
    assert still.gain_translation == pytest.approx(0.0, abs=1e-12) and still.gain_rotation == pytest.approx(0.0)
    assert still.ate_rmse_m == pytest.approx(absolute_trajectory_error(gt, zero).ate_rmse_m)

    rel = relative_poses(reference.poses)
    rel[:, :3, 3] *= 0.5
    half = Trajectory.from_poses(reference.timestamps_s, integrate_relative(rel, reference.poses[0]))
    parts = decompose(gt, half)
    assert parts.gain_translation == pytest.approx(0.5) and parts.gain_rotation == pytest.approx(1.0)
    np.testing.assert_allclose(parts.gains_per_axis, [0.5, 0.5, 0.5, 1.0, 1.0, 1.0])
    assert parts.ate_rotation_only_m < 1e-3  # its rotations are the true ones
    assert parts.ate_translation_only_m == pytest.approx(parts.ate_rmse_m, rel=1e-6)


def test_a_fitted_translation_scale_undoes_a_shrinkage_and_leaves_noise(fr1_desk2, rng):
    gt, reference = fr1_desk2
    assert fitted_translation_scale(gt, reference) == pytest.approx(1.0)
    half = with_translation_scale(reference, 0.5)
    np.testing.assert_allclose(relative_poses(half.poses)[:, :3, 3], 0.5 * relative_poses(reference.poses)[:, :3, 3])
    np.testing.assert_allclose(relative_poses(half.poses)[:, :3, :3], relative_poses(reference.poses)[:, :3, :3])
    assert fitted_translation_scale(gt, half) == pytest.approx(2.0)
    restored = with_translation_scale(half, fitted_translation_scale(gt, half))
    assert absolute_trajectory_error(gt, half).ate_rmse_m > 0.05
    exact_ate = absolute_trajectory_error(gt, reference).ate_rmse_m  # under 1 mm: association with the mocap stamps
    assert absolute_trajectory_error(gt, restored).ate_rmse_m == pytest.approx(exact_ate, abs=1e-9)
    # Translation noise as large as the motion: the least-squares scale falls below 1 (it shrinks toward zero motion).
    rel = relative_poses(reference.poses)
    step = np.linalg.norm(rel[:, :3, 3], axis=1).mean()
    rel[:, :3, 3] += rng.normal(0.0, step, rel[:, :3, 3].shape)
    noisy = Trajectory.from_poses(reference.timestamps_s, integrate_relative(rel, reference.poses[0]))
    assert 0.1 < fitted_translation_scale(gt, noisy) < 0.8


# --------------------------------------------------------------------------------------------------------
# The report: make_budget over a metrics.json


def _write_entry(folder: Path, gt_path: Path, sequence: str, method: str, seed, est: Trajectory) -> dict:
    path = folder / f"{method}-seed{seed}.txt"
    write_trajectory(path, est)
    metrics = evaluate_trajectory(read_groundtruth(gt_path), est)
    entry = {"sequence": sequence, "method": method, "seed": seed, "groundtruth": str(gt_path), "trajectory": str(path)}
    return entry | {k: metrics[k] for k in ("ate_rmse_m", "rpe_trans_m", "rpe_rot_deg")}


def test_make_budget_writes_json_markdown_and_figure(tmp_path, fr1_desk2):
    gt, reference = fr1_desk2
    gt_path = tmp_path / "seq" / "groundtruth.txt"
    gt_path.parent.mkdir()
    write_trajectory(gt_path, gt)
    zero = Trajectory.from_poses(reference.timestamps_s, np.tile(reference.poses[0], (len(reference), 1, 1)))
    rel = relative_poses(reference.poses)
    rel[:, :3, 3] *= 0.25  # a network that shrinks translation
    shrunk = Trajectory.from_poses(reference.timestamps_s, integrate_relative(rel, reference.poses[0]))
    entries = [_write_entry(tmp_path, gt_path, "seq", "zero", None, zero)]
    entries += [_write_entry(tmp_path, gt_path, "seq", "rgb", seed, shrunk) for seed in (0, 1)]
    cfg = load_experiment(
        BASE,
        [
            f"predict.results_root={str(tmp_path / 'results')!r}",
            f"data.root={str(tmp_path)!r}",
            "budget.goal_ate_m={ seq = 0.05 }",
            "budget.grid_points=4",
            "budget.draws=2",
        ],
    )
    out = tmp_path / "results" / cfg.name
    out.mkdir(parents=True)
    (out / "metrics.json").write_text(json.dumps({"version": 1, "data_source": "tum", "entries": entries}))
    report = json.loads(make_budget(cfg).read_text())
    rec = report["sequences"]["seq"]
    assert rec["goal_ate_m"] == 0.05 and rec["frames"] == len(reference)
    assert rec["methods"]["rgb"]["gain_translation"] == pytest.approx(0.25)
    assert rec["methods"]["rgb"]["gain_rotation"] == pytest.approx(1.0)
    assert rec["methods"]["rgb"]["seeds"] == [0, 1]
    assert "gyro" not in rec  # no imu.txt beside the sequence
    assert len(rec["curves"]["rotation_deg"]["rpe"]) == 4
    assert (out / "budget.png").stat().st_size > 10_000
    assert "| rgb | " in (out / "budget.md").read_text()

    results_root = f"predict.results_root={str(tmp_path / 'results')!r}"
    with pytest.raises(PaperReproError, match="goal_ate_m is empty"):
        make_budget(load_experiment(BASE, [results_root]))
    cfg_other = load_experiment(BASE, [results_root, "budget.goal_ate_m={ x = 1.0 }"])
    with pytest.raises(PaperReproError, match="no entries for x"):
        make_budget(cfg_other)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("budget.goal_ate_m={ seq = -0.1 }", "budget.goal_ate_m.seq"),
        ("budget.rotation_rpe_deg=[5.0, 0.1]", "min <= max"),
        ("budget.translation_rpe_m=[0.001]", r"\[min, max\] pair"),
        ("budget.grid_points=1", "budget.grid_points"),
        ("budget.draws=0", "budget.draws"),
    ],
)
def test_bad_budget_config_is_refused_at_load(override, message):
    with pytest.raises(ConfigError, match=message):
        load_experiment(BASE, [override])
