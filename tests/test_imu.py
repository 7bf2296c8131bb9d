"""IMU synthesis: physics on analytic motion, integrating back to the real TUM ground truth, seeded noise,
gaps and too-short input, frame windows, and agreement with the Kinect's real accelerometer (fr1/xyz)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, RotationSpline

from paper_repro.cli import main
from paper_repro.config import load_experiment
from paper_repro.imu import (
    IMUWindowError,
    TrajectoryTooShortError,
    add_noise,
    fit_trajectory,
    gap_free_segments,
    ideal_imu,
    imu_window,
    imu_windows,
    integrate_imu,
    sequence_name,
    write_sequence_imu,
)
from paper_repro.imu.accelerometer_check import compare_accelerometer, gravity_candidates
from paper_repro.tum.files import IMUData, Trajectory, read_accelerometer, read_groundtruth, read_imu

REPO = Path(__file__).resolve().parents[1]
BASE = REPO / "experiments" / "base.toml"

# Real trajectories and the spans the tests use (seconds from the first pose): hand-held fr1/xyz, fr2/desk
# (with mocap gaps), fr1/floor (with gaps), fr2/xyz.
SPANS = {
    "fr1_xyz": ("fr1_xyz/groundtruth.txt", 0.0, 30.0),
    "fr2_desk": ("fr2_desk/groundtruth.txt", 0.0, 32.0),
    "fr1_floor": ("trajectories/fr1_floor-groundtruth.txt", 20.0, 20.0),
    "fr2_xyz": ("trajectories/fr2_xyz-groundtruth.txt", 40.0, 25.0),
}


@pytest.fixture(scope="module")
def imu_config():
    return load_experiment(BASE).imu


def span(tum: Path, name: str) -> Trajectory:
    path, start, duration = SPANS[name]
    trajectory = read_groundtruth(tum / path)
    t = trajectory.timestamps_s - trajectory.timestamps_s[0]
    return trajectory.slice((t >= start) & (t <= start + duration))


@pytest.fixture(scope="module")
def ideal(tum, imu_config):
    """Noise-free IMU of every span, computed once."""
    out = {}
    for name in SPANS:
        trajectory = span(tum, name)
        out[name] = (trajectory, ideal_imu(trajectory, imu_config))
    return out


# --------------------------------------------------------------------------------------------------------
# Physics on analytic motion


def analytic_trajectory(rate_hz: float = 300.0, duration_s: float = 6.0):
    """A camera circling at 0.4 Hz while spinning at a constant body rate: derivatives known in closed form."""
    t = 1000.0 + np.arange(0.0, duration_s, 1.0 / rate_hz)
    w = 2 * np.pi * 0.4
    radius = 0.5
    tau = t - t[0]
    positions = np.stack([radius * np.cos(w * tau), radius * np.sin(w * tau), 0.2 * tau], axis=1)
    accel_w = np.stack([-radius * w**2 * np.cos(w * tau), -radius * w**2 * np.sin(w * tau), 0 * tau], axis=1)
    body_rate = np.array([0.3, -0.5, 0.8])
    rotations = Rotation.from_rotvec([0.4, -1.0, 0.7]) * Rotation.from_rotvec(tau[:, None] * body_rate)
    return Trajectory(t, positions, rotations.as_quat()), accel_w, rotations, body_rate


def test_analytic_motion_gives_specific_force_and_body_rate(imu_config):
    trajectory, accel_w, rotations, body_rate = analytic_trajectory()
    imu = ideal_imu(trajectory, imu_config)
    k = np.searchsorted(trajectory.timestamps_s, imu.timestamps_s)
    assert np.allclose(trajectory.timestamps_s[k], imu.timestamps_s, atol=1e-6)  # grid and 300 Hz poses meet
    g = np.asarray(imu_config.gravity_world)
    expected = rotations[k].inv().apply(accel_w[k] - g)
    assert np.abs(imu.accel_mps2 - expected).max() < 0.01  # 0.3 % of |a_w| = 3.2 m/s^2, at the trimmed ends
    assert np.abs(imu.gyro_radps - body_rate).max() < 1e-4
    # At rest the accelerometer reads +9.81 along the world's up axis, in the camera frame.
    assert np.allclose(np.linalg.norm(-g), 9.81)


def test_grid_is_whole_periods_inside_trimmed_segments(imu_config):
    trajectory, *_ = analytic_trajectory()
    imu = ideal_imu(trajectory, imu_config)
    ticks = imu.timestamps_s * imu_config.rate_hz
    assert np.allclose(ticks, np.round(ticks), atol=1e-4)
    assert np.allclose(np.diff(imu.timestamps_s), 1.0 / imu_config.rate_hz)
    assert imu.timestamps_s[0] >= trajectory.timestamps_s[0] + imu_config.edge_trim_s
    assert imu.timestamps_s[-1] <= trajectory.timestamps_s[-1] - imu_config.edge_trim_s


def test_rate_matches_rotation_spline_body_frame_convention(ideal, imu_config):
    """scipy's RotationSpline(t, 1) on camera-to-world rotations gives the body (camera) frame rate; ours too."""
    trajectory, _ = ideal["fr2_xyz"]
    segment = fit_trajectory(trajectory, imu_config)[0]
    dense = np.arange(segment.start_s + 1.0, segment.start_s + 6.0, 0.002)
    spline = RotationSpline(dense, segment.rotations(dense))
    t = dense[100:-100:7]
    ours = segment.body_rates_radps(t)
    assert np.abs(spline(t, 1) - ours).max() < 2e-3
    world = segment.rotations(t).apply(ours)
    assert np.abs(spline(t, 1) - world).max() > 50 * np.abs(spline(t, 1) - ours).max()
    # and by finite differences: R(t)^T R(t + h) = exp(h omega_c)
    h = 1e-4
    fd = (segment.rotations(t).inv() * segment.rotations(t + h)).as_rotvec() / h
    assert np.abs(fd - ours).max() < 1e-3 * max(1.0, np.abs(ours).max())


# --------------------------------------------------------------------------------------------------------
# Integrating the noise-free synthesis back to the real ground truth

LOCAL_S = 0.05  # GT positions and velocity: quadratic least squares over +-50 ms
ORIENTATION_S = 0.02  # GT orientation: mean rotation over +-20 ms (single mocap orientations jitter by up to 0.01 rad)


def gt_is_dense(trajectory: Trajectory, t: float) -> bool:
    stamps = trajectory.timestamps_s[np.abs(trajectory.timestamps_s - t) <= LOCAL_S]
    return (
        stamps.size >= 5
        and stamps[0] - (t - LOCAL_S) < 0.02
        and (t + LOCAL_S) - stamps[-1] < 0.02
        and np.diff(stamps).max() <= 0.02
    )


def gt_state(trajectory: Trajectory, t: float) -> tuple[np.ndarray, np.ndarray, Rotation]:
    """Position, velocity and orientation of the ground truth itself at ``t`` (local fits, no spline)."""
    near = np.abs(trajectory.timestamps_s - t) <= LOCAL_S
    coeffs = np.polyfit(trajectory.timestamps_s[near] - t, trajectory.positions_xyz_m[near], 2)
    close = np.abs(trajectory.timestamps_s - t) <= ORIENTATION_S
    return coeffs[2], coeffs[1], Rotation.from_quat(trajectory.quats_xyzw[close]).mean()


def windows(imu: IMUData, trajectory: Trajectory, n_samples: int, step: int):
    """(start, stop) index ranges of gap-free IMU windows whose ends have dense ground truth around them."""
    for a, b in gap_free_segments(imu.timestamps_s, 1.5 / 100.0):
        for s in range(a, b - n_samples, step):
            e = s + n_samples
            if gt_is_dense(trajectory, imu.timestamps_s[s]) and gt_is_dense(trajectory, imu.timestamps_s[e]):
                yield s, e + 1


def sub(imu: IMUData, s: int, e: int) -> IMUData:
    return IMUData(imu.timestamps_s[s:e], imu.accel_mps2[s:e], imu.gyro_radps[s:e])


@pytest.mark.parametrize("name", list(SPANS))
def test_gyro_integrates_back_to_ground_truth_orientation(ideal, imu_config, name):
    trajectory, imu = ideal[name]
    errors = []
    for s, e in windows(imu, trajectory, 100, 50):  # 1 s windows
        _, _, r0 = gt_state(trajectory, imu.timestamps_s[s])
        _, _, r1 = gt_state(trajectory, imu.timestamps_s[e - 1])
        rotations, _, _ = integrate_imu(sub(imu, s, e), imu_config.gravity_world, r0, np.zeros(3), np.zeros(3))
        errors.append((rotations[-1].inv() * r1).magnitude())
    assert len(errors) >= 10
    print(f"{name}: 1 s gyro integration vs ground truth, {len(errors)} windows, max {max(errors):.4f} rad")
    assert max(errors) < 0.01


@pytest.mark.parametrize("name", list(SPANS))
def test_accelerometer_integrates_back_to_ground_truth_position(ideal, imu_config, name):
    trajectory, imu = ideal[name]
    errors = []
    for s, e in windows(imu, trajectory, 50, 25):  # 0.5 s windows
        p0, v0, r0 = gt_state(trajectory, imu.timestamps_s[s])
        p1, _, _ = gt_state(trajectory, imu.timestamps_s[e - 1])
        _, _, positions = integrate_imu(sub(imu, s, e), imu_config.gravity_world, r0, v0, p0)
        errors.append(np.linalg.norm(positions[-1] - p1))
    assert len(errors) >= 20
    print(f"{name}: 0.5 s double integration vs ground truth, {len(errors)} windows, max {max(errors) * 100:.2f} cm")
    assert max(errors) < 0.01


@pytest.mark.parametrize("name", list(SPANS))
def test_fit_stays_close_to_the_ground_truth(ideal, imu_config, name):
    trajectory, _ = ideal[name]
    for segment in fit_trajectory(trajectory, imu_config):
        inside = (trajectory.timestamps_s >= segment.start_s) & (trajectory.timestamps_s <= segment.end_s)
        t = trajectory.timestamps_s[inside]
        residual = np.linalg.norm(segment.positions_m(t) - trajectory.positions_xyz_m[inside], axis=1)
        assert np.sqrt(np.mean(residual**2)) < 1e-3  # metres; the mocap itself jitters by ~0.2-0.5 mm
        angle = (segment.rotations(t).inv() * Rotation.from_quat(trajectory.quats_xyzw[inside])).magnitude()
        assert np.sqrt(np.mean(angle**2)) < 5e-3


# --------------------------------------------------------------------------------------------------------
# Noise and seeds


def test_noise_has_the_configured_sigma_and_zero_mean(ideal, imu_config):
    _, clean = ideal["fr2_xyz"]
    # base.toml has both sigmas at 0.5: distinct values here, so each sensor's own sigma must reach it.
    config = dataclasses.replace(imu_config, bias_acc=(0.0,) * 3, bias_gyro=(0.0,) * 3, sigma_acc=0.3, sigma_gyro=0.02)
    noisy = add_noise(clean, config, np.random.default_rng(7))
    residual = np.hstack([noisy.accel_mps2 - clean.accel_mps2, noisy.gyro_radps - clean.gyro_radps])
    sigma = np.array([0.3] * 3 + [0.02] * 3)
    n = len(residual)
    assert n > 2000
    assert np.all(np.abs(residual.std(axis=0) / sigma - 1.0) < 0.05)
    assert np.all(np.abs(residual.mean(axis=0)) < 3 * sigma / np.sqrt(n))
    assert np.array_equal(noisy.timestamps_s, clean.timestamps_s)


def test_bias_is_added_as_configured(ideal, imu_config):
    _, clean = ideal["fr1_xyz"]
    config = dataclasses.replace(imu_config, sigma_acc=0.0, sigma_gyro=0.0, bias_acc=(0.1, -0.2, 0.3))
    config = dataclasses.replace(config, bias_gyro=(0.01, 0.02, -0.03))
    biased = add_noise(clean, config, np.random.default_rng(0))
    assert np.allclose(biased.accel_mps2 - clean.accel_mps2, [0.1, -0.2, 0.3])
    assert np.allclose(biased.gyro_radps - clean.gyro_radps, [0.01, 0.02, -0.03])


def write_span(folder: Path, trajectory: Trajectory) -> Path:
    from paper_repro.tum.files import write_trajectory

    folder.mkdir(parents=True)
    write_trajectory(folder / "groundtruth.txt", trajectory)
    (folder / "rgb.txt").write_text("# no frames\n")
    (folder / "depth.txt").write_text("# no frames\n")
    return folder


def test_same_seed_same_bytes_other_seed_other_bytes(tum, tmp_path, imu_config):
    trajectory = span(tum, "fr1_xyz").slice(slice(0, 500))
    a = write_span(tmp_path / "a" / "freiburg1_xyz", trajectory)
    b = write_span(tmp_path / "b" / "rgbd_dataset_freiburg1_xyz", trajectory)  # TUM's archive name seeds alike
    write_sequence_imu(a, imu_config)
    write_sequence_imu(b, imu_config)
    assert sequence_name(b) == "freiburg1_xyz"
    assert (a / "imu.txt").read_bytes() == (b / "imu.txt").read_bytes()
    write_sequence_imu(b, dataclasses.replace(imu_config, seed=imu_config.seed + 1))
    assert (a / "imu.txt").read_bytes() != (b / "imu.txt").read_bytes()
    imu = read_imu(a / "imu.txt")
    assert len(imu) > 400 and np.all(np.diff(imu.timestamps_s) > 0)


def test_imu_file_carries_each_sensors_own_noise_and_bias(tum, tmp_path, imu_config):
    # The sequence's imu.txt, as training reads it: its ideal IMU plus the configured noise, per sensor.
    trajectory = span(tum, "fr1_xyz").slice(slice(0, 1500))
    folder = write_span(tmp_path / "freiburg1_xyz", trajectory)
    config = dataclasses.replace(
        imu_config, sigma_acc=0.25, sigma_gyro=0.01, bias_acc=(0.2, 0.0, -0.1), bias_gyro=(0.0, 0.03, 0.0)
    )
    write_sequence_imu(folder, config)
    noisy, clean = read_imu(folder / "imu.txt"), ideal_imu(trajectory, config)
    np.testing.assert_allclose(noisy.timestamps_s, clean.timestamps_s, atol=1e-6)
    residual = np.hstack([noisy.accel_mps2 - clean.accel_mps2, noisy.gyro_radps - clean.gyro_radps])
    assert len(residual) > 1000
    sigma = np.array([0.25] * 3 + [0.01] * 3)
    np.testing.assert_allclose(residual.std(axis=0) / sigma, 1.0, atol=0.08)
    bias = np.array([0.2, 0.0, -0.1, 0.0, 0.03, 0.0])
    assert np.all(np.abs(residual.mean(axis=0) - bias) < 4 * sigma / np.sqrt(len(residual)))


# --------------------------------------------------------------------------------------------------------
# Gaps, too-short input, frame windows


def test_gap_splits_the_fit_and_holds_no_samples(ideal, imu_config):
    trajectory, imu = ideal["fr2_desk"]  # 0-32 s of fr2/desk: 22 mocap gaps over 0.1 s, the longest 2.2 s
    steps = np.diff(trajectory.timestamps_s)
    gaps = np.flatnonzero(steps > imu_config.max_gap_s)
    assert gaps.size >= 5
    for g in gaps:
        lo, hi = trajectory.timestamps_s[g], trajectory.timestamps_s[g + 1]
        assert not np.any((imu.timestamps_s > lo) & (imu.timestamps_s < hi))
        assert not np.any(np.abs(imu.timestamps_s - lo) < imu_config.edge_trim_s - 1e-6)
    assert len(fit_trajectory(trajectory, imu_config)) >= 5


def test_frame_window_over_a_gap_is_a_clear_error(ideal, imu_config):
    trajectory, imu = ideal["fr2_desk"]
    g = int(np.argmax(np.diff(trajectory.timestamps_s)))
    t0 = trajectory.timestamps_s[g] + 0.01
    with pytest.raises(IMUWindowError, match=r"imu\.txt: frame interval \(.*\] is not covered by IMU samples"):
        imu_window(imu, t0, t0 + 0.1, 10, source="imu.txt")


def test_frame_window_takes_the_samples_of_the_interval():
    t = np.arange(100_000, 100_300) / 100.0
    samples = np.arange(len(t) * 6, dtype=np.float64).reshape(-1, 6)
    imu = IMUData(t, samples[:, :3], samples[:, 3:])
    t0 = t[50] + 0.0037  # frames fall anywhere on the sample grid
    window = imu_window(imu, t0, t0 + 0.1, 10)
    assert window.shape == (10, 6)
    assert np.array_equal(window, samples[51:61])  # exactly the 10 samples in (t0, t1]
    for length in (0.0967, 0.1033):  # 30 Hz frame stamps downsampled to 10 Hz are a few ms off 0.1 s
        w = imu_windows(imu, [t0, t0 + 0.5], [t0 + length, t0 + 0.5 + length], 10)
        assert w.shape == (2, 10, 6)
        rows = [int(np.flatnonzero(np.all(samples == r, axis=1))[0]) for r in w[0]]
        assert np.all(np.diff(rows) >= 0) and rows[0] in (50, 51) and rows[-1] in (60, 61)
    with pytest.raises(IMUWindowError, match="is not covered"):
        imu_window(imu, t[-1], t[-1] + 0.1, 10)


def test_too_short_trajectory_names_the_file(tum, tmp_path, imu_config):
    trajectory = span(tum, "fr1_xyz")
    short = write_span(tmp_path / "short", trajectory.slice(slice(0, 15)))  # 0.15 s
    with pytest.raises(TrajectoryTooShortError, match=r"short/groundtruth\.txt: trajectory too short") as info:
        write_sequence_imu(short, imu_config)
    assert "spans 0.140 s with 15 poses" in str(info.value)
    assert not (short / "imu.txt").exists()
    # Islands between gaps: every stretch fits, but none survives trimming.
    islands = np.concatenate([np.arange(k * 40, k * 40 + 12) for k in range(10)])
    with pytest.raises(TrajectoryTooShortError, match="too short"):
        ideal_imu(trajectory.slice(islands), imu_config, source="islands")
    code = main(["imu", str(short)])
    assert code == 2


# --------------------------------------------------------------------------------------------------------
# Against reality: the Kinect's accelerometer during fr1/xyz


@pytest.fixture(scope="module")
def kinect(tum, imu_config):
    trajectory = read_groundtruth(tum / "fr1_xyz" / "groundtruth.txt")
    stamps, accel = read_accelerometer(tum / "fr1_xyz" / "accelerometer.txt")
    return {
        name: compare_accelerometer(trajectory, stamps, accel, imu_config, g)
        for name, g in gravity_candidates(9.81).items()
    }


def test_synthesised_specific_force_matches_the_kinect_accelerometer(kinect, imu_config):
    """Measured (2 Hz, -z gravity): correlation 0.998/0.992/0.995, RMS 0.041/0.063/0.087 m/s^2."""
    best = kinect["-z"]
    assert tuple(imu_config.gravity_world) == gravity_candidates(9.81)["-z"]
    assert np.all(best.correlation > 0.98)
    assert np.all(best.rms_mps2 < 0.15)
    assert abs(best.scale - 1.0) < 0.02
    assert abs(best.offset_s) < 0.05
    # The Kinect's accelerometer axes are the camera's with x and y flipped, to within a few degrees.
    flip = Rotation.from_matrix(best.rotation_sensor_from_camera @ np.diag([-1.0, -1.0, 1.0]))
    assert np.degrees(flip.magnitude()) < 8.0


def test_only_gravity_along_minus_z_fits(kinect):
    total = {name: float(np.sqrt(np.mean(r.rms_mps2**2))) for name, r in kinect.items()}
    others = [v for k, v in total.items() if k != "-z"]
    assert min(others) > 5 * total["-z"]
    assert all(r.correlation.min() < 0.7 for k, r in kinect.items() if k != "-z")


# --------------------------------------------------------------------------------------------------------
# Command line


def test_cli_flags_override_the_config(tum, tmp_path, capsys):
    folder = write_span(tmp_path / "freiburg1_xyz", span(tum, "fr1_xyz").slice(slice(0, 300)))
    assert main(["imu", str(folder), "--rate", "50", "--sigma-acc", "0.0", "--sigma-gyro", "0", "--seed", "4"]) == 0
    text = (folder / "imu.txt").read_text()
    assert "rate_hz=50 sigma_acc=0 sigma_gyro=0" in text and "seed=4" in text
    imu = read_imu(folder / "imu.txt")
    assert np.allclose(np.diff(imu.timestamps_s), 0.02, rtol=0, atol=1e-6)  # stamps printed to 1 us
    assert f"{folder / 'imu.txt'}: " in capsys.readouterr().out


def test_cli_experiment_does_every_sequence(tum, tmp_path):
    config = load_experiment(BASE)
    root = tmp_path / "data"
    trajectory = span(tum, "fr1_xyz").slice(slice(0, 200))
    for name in config.sequence_names():
        write_span(root / name, trajectory)
    exp = tmp_path / "tiny.toml"
    exp.write_text(f'base = "{BASE}"\n[data]\nroot = "{root}"\n')
    assert main(["imu", "--experiment", str(exp)]) == 0
    files = [root / name / "imu.txt" for name in config.sequence_names()]
    assert all(f.is_file() for f in files)
    assert files[0].read_bytes() != files[1].read_bytes()  # each sequence its own noise


def test_cli_without_sequences_or_experiment_is_an_error(capsys):
    assert main(["imu"]) == 2
    assert "give SEQUENCE_DIR... or --experiment FILE" in capsys.readouterr().err


def test_cli_imu_check_prints_every_candidate_and_the_best(tum, capsys):
    argv = ["imu-check", str(tum / "fr1_xyz"), "--set", "imu.check_max_offset_s=0.02"]  # a short offset search
    assert main(argv) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip()[:2] in gravity_candidates(9.81)]
    assert [r[0] for r in rows] == list(gravity_candidates(9.81))
    assert "(configured)" in [line for line in out.splitlines() if line.strip().startswith("-z")][0]
    assert "best fit: gravity -z" in out
