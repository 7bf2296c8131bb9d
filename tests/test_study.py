"""The study's pieces that need no training: augmentation, generated motion, the split-leak check, per-frame RPE,
shipped-weight manifests, the Table II ranking notes and the study profile itself."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from paper_repro import geometry
from paper_repro.config import AugmentConfig, MotionConfig, load_experiment
from paper_repro.data import augment_window
from paper_repro.errors import PaperReproError

from .conftest import REPO

STUDY = REPO / "experiments" / "study.toml"


def _window(rng, t=5, h=6, w=8, s=10) -> dict[str, np.ndarray]:
    """A window whose frames, depths and IMU are random and whose targets are real relative motions."""
    poses = geometry.random_poses(rng, t + 1, translation_scale_m=0.05)
    return {
        "rgb": rng.integers(0, 256, (t, h, w, 6), dtype=np.uint8),
        "depth": rng.uniform(0.5, 5.0, (t, h, w, 2)).astype(np.float32),
        "imu": rng.normal(size=(t, s, 6)).astype(np.float32),
        "pose": geometry.pose_to_vector(geometry.relative_poses(poses), "rotvec").astype(np.float32),
    }


# The paper profile's augmentation: none (every key zero, consecutive frames)
NO_AUGMENTATION: AugmentConfig = load_experiment(REPO / "experiments" / "base.toml").train.augment


def _only(**kw) -> AugmentConfig:
    return dataclasses.replace(NO_AUGMENTATION, **kw)


def test_reverse_plays_the_window_backwards(rng):
    a = _window(rng)
    b = augment_window(a, np.random.default_rng(0), _only(reverse_prob=1.0), "rotvec")
    # Frames: pair k of the result is pair T-1-k with its two frames swapped.
    np.testing.assert_array_equal(b["rgb"][0, ..., :3], a["rgb"][-1, ..., 3:])
    np.testing.assert_array_equal(b["rgb"][0, ..., 3:], a["rgb"][-1, ..., :3])
    np.testing.assert_array_equal(b["depth"][-1, ..., 0], a["depth"][0, ..., 1])
    # Targets: the composition of the reversed motions is the inverse of the original composition.
    fwd = geometry.integrate_relative(geometry.vector_to_pose(a["pose"].astype(float), "rotvec"))[-1]
    back = geometry.integrate_relative(geometry.vector_to_pose(b["pose"].astype(float), "rotvec"))[-1]
    np.testing.assert_allclose(back @ fwd, np.eye(4), atol=1e-5)
    # IMU: samples in reverse order, gyroscope negated, specific force kept.
    np.testing.assert_allclose(b["imu"][0, 0, :3], a["imu"][-1, -1, :3])
    np.testing.assert_allclose(b["imu"][0, 0, 3:], -a["imu"][-1, -1, 3:])
    assert a["pose"].shape == b["pose"].shape and b["rgb"].flags.c_contiguous


def test_flip_mirrors_the_motion_it_mirrors_the_image_with(rng):
    a = _window(rng)
    b = augment_window(a, np.random.default_rng(0), _only(flip_prob=1.0), "rotvec")
    np.testing.assert_array_equal(b["rgb"], a["rgb"][:, :, ::-1])
    # The mirrored motion is M T M with M = diag(-1, 1, 1): check it on the 4x4 poses, not on the sign table.
    m = np.diag([-1.0, 1.0, 1.0, 1.0])
    expected = m @ geometry.vector_to_pose(a["pose"].astype(float), "rotvec") @ m
    np.testing.assert_allclose(geometry.vector_to_pose(b["pose"].astype(float), "rotvec"), expected, atol=1e-6)
    np.testing.assert_allclose(b["imu"][..., 0], -a["imu"][..., 0])
    np.testing.assert_allclose(b["imu"][..., 4:], -a["imu"][..., 4:])
    np.testing.assert_allclose(b["imu"][..., 1:4], a["imu"][..., 1:4])
    twice = augment_window(b, np.random.default_rng(0), _only(flip_prob=1.0), "rotvec")
    np.testing.assert_allclose(twice["pose"], a["pose"], atol=1e-7)


def test_flip_is_exact_for_euler_targets_too(rng):
    poses = geometry.random_poses(rng, 6, translation_scale_m=0.1)
    rel = geometry.relative_poses(poses)
    window = {"pose": geometry.pose_to_vector(rel, "euler").astype(np.float32)}
    out = augment_window(window, np.random.default_rng(0), _only(flip_prob=1.0), "euler")
    m = np.diag([-1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(geometry.vector_to_pose(out["pose"].astype(float), "euler"), m @ rel @ m, atol=1e-5)


def test_photometric_changes_rgb_only_and_is_seeded(rng):
    a = _window(rng)
    aug = _only(brightness=0.3, contrast=0.3, color=0.1, noise_sigma=3.0)
    b = augment_window(a, np.random.default_rng(7), aug, "rotvec")
    c = augment_window(a, np.random.default_rng(7), aug, "rotvec")
    assert b["rgb"].dtype == np.uint8 and not np.array_equal(b["rgb"], a["rgb"])
    np.testing.assert_array_equal(b["rgb"], c["rgb"])
    for key in ("depth", "imu", "pose"):
        np.testing.assert_array_equal(b[key], a[key])
    none = augment_window(a, np.random.default_rng(7), NO_AUGMENTATION, "rotvec")
    for key in a:
        np.testing.assert_array_equal(none[key], a[key])


@pytest.mark.parametrize("kind", ["handheld", "robot"])
def test_generated_motion_has_the_asked_speed_and_is_deterministic(kind):
    from scipy.spatial.transform import Rotation

    from paper_repro.motion import motion_trajectory

    motion = MotionConfig("m", kind, 30.0, 0.3, 20.0, seed=3)
    traj = motion_trajectory(motion)
    assert len(traj) == 3001 and np.all(np.diff(traj.timestamps_s) > 0)
    assert traj.timestamps_s[0] == pytest.approx(2.0e9 + 3000.0)
    speed = np.linalg.norm(np.diff(traj.positions_xyz_m, axis=0), axis=1) * 100.0
    assert np.median(speed) == pytest.approx(0.3, rel=0.05)
    r = Rotation.from_quat(traj.quats_xyzw)
    turn = np.degrees(np.median((r[:-1].inv() * r[1:]).magnitude()) * 100.0)
    assert turn == pytest.approx(20.0, rel=0.25)
    # The camera's optical y axis (down) stays near world -z: gravity-consistent, upright motion.
    down = traj.poses[:, :3, 1]
    assert np.all(down[:, 2] < -0.5)
    if kind == "robot":
        assert np.ptp(traj.positions_xyz_m[:, 2]) == 0.0
    np.testing.assert_array_equal(motion_trajectory(motion).positions_xyz_m, traj.positions_xyz_m)


@pytest.mark.parametrize(("speed", "turn"), [(0.1, 45.0), (0.4, 8.0)])
def test_generated_motion_has_the_asked_speed_and_turn_rate_across_the_range(speed, turn):
    from scipy.spatial.transform import Rotation

    from paper_repro.motion import generate_motion

    for kind in ("handheld", "robot"):
        traj = generate_motion(
            np.random.default_rng(5), kind=kind, duration_s=20.0, speed_m_s=speed, turn_rate_deg_s=turn, rate_hz=50.0
        )
        np.testing.assert_array_equal(traj.timestamps_s, 2.0e9 + np.arange(1001) / 50.0)
        assert np.median(np.linalg.norm(np.diff(traj.positions_xyz_m, axis=0), axis=1)) * 50.0 == pytest.approx(
            speed, rel=0.05
        )
        r = Rotation.from_quat(traj.quats_xyzw)
        rate = np.degrees(np.median((r[:-1].inv() * r[1:]).magnitude())) * 50.0
        # The robot's turn rate is its heading's (the optical axis's azimuth); its pitch and roll wobble adds to its
        # total rotation rate (x1.4 at 8 deg/s). The hand-held camera's total rotation rate is the asked one.
        axis = traj.poses[:, :3, 2]
        heading = np.unwrap(np.arctan2(axis[:, 1], axis[:, 0]))
        heading_rate = np.degrees(np.median(np.abs(np.diff(heading)))) * 50.0
        if kind == "robot":
            assert heading_rate == pytest.approx(turn, rel=0.01) and rate > heading_rate
        else:
            assert rate == pytest.approx(turn, rel=0.02)
        # Rigid camera-to-world poses that start above the origin.
        rotations = traj.poses[:, :3, :3]
        np.testing.assert_allclose(
            rotations @ np.transpose(rotations, (0, 2, 1)), np.tile(np.eye(3), (1001, 1, 1)), atol=1e-9
        )
        np.testing.assert_allclose(traj.positions_xyz_m[0, :2], 0.0, atol=1e-12)
        assert traj.positions_xyz_m[0, 2] == pytest.approx(1.3, abs=0.2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generated_robot_drives_along_its_optical_axis_and_its_imu_feels_gravity_down(seed):
    from paper_repro.imu import ideal_imu
    from paper_repro.motion import generate_motion

    traj = generate_motion(
        np.random.default_rng(seed), kind="robot", duration_s=20.0, speed_m_s=0.25, turn_rate_deg_s=15.0
    )
    # Non-holonomic: each step goes along the camera's optical axis (z, TUM's optical frame), at the mast's height,
    # the camera's x axis (right) nearly level.
    step = np.diff(traj.positions_xyz_m, axis=0)
    forward = np.sum(step * traj.poses[:-1, :3, 2], axis=1) / np.linalg.norm(step, axis=1)
    assert forward.min() > 0.98
    assert np.all(traj.positions_xyz_m[:, 2] == 1.3)
    assert np.abs(traj.poses[:, 2, 0]).max() < 0.2
    # The specific force of a level camera moving slowly in a z-up world is gravity's reaction, up: along the
    # camera's -y (y points down), 9.81 m/s^2.
    imu = ideal_imu(traj, load_experiment(REPO / "experiments" / "base.toml").imu)
    np.testing.assert_allclose(imu.accel_mps2.mean(axis=0), [0.0, -9.81, 0.0], atol=0.2)
    assert np.median(np.abs(imu.gyro_radps[:, 1])) > 3 * np.median(np.abs(imu.gyro_radps[:, [0, 2]]))  # turns about -y


def test_generated_handheld_motion_is_upright_and_its_imu_feels_gravity(tmp_path):
    from paper_repro.imu import ideal_imu
    from paper_repro.motion import generate_motion

    for seed in range(3):
        traj = generate_motion(
            np.random.default_rng(seed), kind="handheld", duration_s=20.0, speed_m_s=0.25, turn_rate_deg_s=15.0
        )
        assert np.median(traj.positions_xyz_m[:, 2]) == pytest.approx(1.3, abs=0.1)
        imu = ideal_imu(traj, load_experiment(REPO / "experiments" / "base.toml").imu)
        assert np.linalg.norm(imu.accel_mps2, axis=1).mean() == pytest.approx(9.81, abs=0.15)
        assert imu.accel_mps2[:, 1].mean() < -9.0  # mostly along the camera's -y: the camera is held upright
    # Hand-held cameras look slightly down (0-20 degrees on average, swinging +-25 degrees about it).
    elevation = []
    for seed in range(8):
        traj = generate_motion(
            np.random.default_rng(seed), kind="handheld", duration_s=20.0, speed_m_s=0.25, turn_rate_deg_s=15.0
        )
        elevation.append(np.degrees(np.median(np.arcsin(traj.poses[:, 2, 2]))))
    assert -20.0 < np.mean(elevation) < -5.0 and max(elevation) < 5.0


def test_written_motions_round_trip_and_are_deterministic(tmp_path):
    from paper_repro.motion import motion_trajectory, write_motions
    from paper_repro.tum.files import read_groundtruth

    motions = (
        MotionConfig("a", "handheld", 5.0, 0.3, 20.0, seed=1),
        MotionConfig("b", "robot", 5.0, 0.2, 10.0, seed=2),
    )
    cfg = dataclasses.replace(load_experiment(STUDY).synth, root=str(tmp_path), motions=motions)
    paths = write_motions(cfg)
    assert [p.name for p in paths] == ["a-groundtruth.txt", "b-groundtruth.txt"]
    first = [p.read_bytes() for p in paths]
    assert [p.read_bytes() for p in write_motions(cfg)] == first  # same entries, same bytes
    for motion, path in zip(motions, paths, strict=True):
        read, made = read_groundtruth(path), motion_trajectory(motion)
        np.testing.assert_allclose(read.timestamps_s, made.timestamps_s, atol=1e-6)
        np.testing.assert_allclose(read.poses, made.poses, atol=1e-6)
        assert read.timestamps_s[0] == pytest.approx(2.0e9 + 1000.0 * motion.seed)
    other = dataclasses.replace(motions[0], seed=7)
    assert not np.allclose(motion_trajectory(other).positions_xyz_m, motion_trajectory(motions[0]).positions_xyz_m)


def test_generated_motion_rejects_bad_values():
    from paper_repro.motion import generate_motion

    with pytest.raises(PaperReproError, match="kind"):
        generate_motion(np.random.default_rng(0), kind="drone", duration_s=1, speed_m_s=1, turn_rate_deg_s=1)
    with pytest.raises(PaperReproError, match="speed_m_s"):
        generate_motion(np.random.default_rng(0), kind="robot", duration_s=1, speed_m_s=float("nan"), turn_rate_deg_s=1)


def test_study_profile_follows_the_papers_splits():
    cfg = load_experiment(STUDY)
    assert set(cfg.splits) == {"fr1", "fr2", "fr3"}
    trajectories = {s.name: s.trajectory for s in cfg.synth.sequences}
    follows = {s.name: s.follows for s in cfg.synth.sequences}
    assert {follows[cfg.split(k).test[0]] for k in cfg.splits} == {
        "freiburg1_room",
        "freiburg2_desk",
        "freiburg3_long_office_household",
    }
    assert set(cfg.split("fr3").train) == set(cfg.split("fr1").train) | set(cfg.split("fr2").train)
    assert not any("fr3" in trajectories[n] for n in cfg.split("fr3").train)  # fr3 data never trains
    assert len(cfg.train.seeds) >= 3 and cfg.train.checkpoint == "best_validation"
    assert all(cfg.split(k).validation for k in cfg.splits)


def test_split_check_passes_the_profiles_and_catches_a_leak(tmp_path):
    from paper_repro.report.check import CheckFailed, check_splits

    for name in ("study", "demo", "smoke"):
        check_splits(load_experiment(REPO / "experiments" / f"{name}.toml"))
    cfg = load_experiment(STUDY)
    test = next(s for s in cfg.synth.sequences if s.name == "synth_fr1_room")
    # A training sequence along an excerpt of the test trajectory, under another name: caught by its stamps.
    leak = dataclasses.replace(test, name="innocent_looking", role="train", start_s=10.0, duration_s=5.0)
    leaky = dataclasses.replace(
        cfg,
        synth=dataclasses.replace(cfg.synth, sequences=(*cfg.synth.sequences, leak)),
        splits={**cfg.splits, "fr1": dataclasses.replace(cfg.split("fr1"), train=(*cfg.split("fr1").train, leak.name))},
    )
    with pytest.raises(CheckFailed, match="innocent_looking.*synth_fr1_room"):
        check_splits(leaky)
    # The test sequence itself as validation: caught by name.
    named = dataclasses.replace(
        cfg, splits={**cfg.splits, "fr2": dataclasses.replace(cfg.split("fr2"), validation=("synth_fr1_room",))}
    )
    with pytest.raises(CheckFailed, match="synth_fr1_room"):
        check_splits(named)


# A test sequence and another one (training or validation) along one trajectory: a TUM file at 10 Hz or a generated
# motion at 100 Hz, both 20 s long. Spans are inclusive at both ends, as the check and synth read them:
# (other's start_s, other's duration_s, the test's start_s, seconds shared: 0.0 for one stamp, None for none).
# Sharing one stamp or a few seconds must fail the check; another span that starts after the test's last stamp passes.
LEAK_CASES = {
    "one stamp after": (5.0, 5.0, 0.0, 0.0),  # other [5, 10] s into the trajectory, test [0, 5] s
    "one stamp before": (0.0, 5.0, 5.0, 0.0),  # other [0, 5], test [5, 10]
    "a few seconds": (2.0, 5.0, 0.0, 3.0),  # other [2, 7], test [0, 5]
    "inside": (1.0, 2.0, 0.0, 2.0),  # other [1, 3], test [0, 5]
    "disjoint, next stamp": (5.005, 5.0, 0.0, None),  # other [5.005, 10.005]: from the stamp after the test's last
}
LEAK_RATES_HZ = {"file": 10.0, "motion": 100.0}


def _split_config(tmp_path, source: str, start_s: float, duration_s: float, role: str, test_start_s: float = 0.0):
    """The smoke profile with its sequences replaced: a test and an ``o`` (training or validation) sequence along
    one trajectory (a file, or a generated motion), and an ``x`` (validation or training) along another file."""
    stamps = 1000.0 + 0.1 * np.arange(201)
    lines = [f"{t:.4f} {0.01 * k:.4f} 0.0000 1.0000 0.0000 0.0000 0.0000 1.0000" for k, t in enumerate(stamps)]
    (tmp_path / "shared_groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + "\n")
    (tmp_path / "x_groundtruth.txt").write_text("\n".join(line.replace("1000.", "3000.", 1) for line in lines) + "\n")
    cfg = load_experiment(REPO / "experiments" / "smoke.toml")
    synth = dataclasses.replace(cfg.synth, root=str(tmp_path / "synth"))
    trajectory = str(tmp_path / "shared_groundtruth.txt")
    if source == "motion":
        from paper_repro.motion import motion_path

        motion = MotionConfig("m", "handheld", 20.0, 0.1, 10.0, seed=3)
        synth = dataclasses.replace(synth, motions=(motion,))
        trajectory = str(motion_path(synth.root, motion.name))  # the check recomputes it: no file needed
    base = cfg.synth.sequences[0]
    test = dataclasses.replace(base, name="t", trajectory=trajectory, start_s=test_start_s, duration_s=5.0, role="test")
    other = dataclasses.replace(
        base, name="o", trajectory=trajectory, start_s=start_s, duration_s=duration_s, role=role
    )
    x_role = "validation" if role == "train" else "train"
    x = dataclasses.replace(
        base, name="x", trajectory=str(tmp_path / "x_groundtruth.txt"), start_s=0.0, duration_s=5.0, role=x_role
    )
    names = {"train": (), "validation": ()}
    names[role] += ("o",)
    names[x_role] += ("x",)
    split = dataclasses.replace(cfg.split("smoke"), train=names["train"], validation=names["validation"], test=("t",))
    return dataclasses.replace(
        cfg, synth=dataclasses.replace(synth, sequences=(test, other, x)), splits={"smoke": split}
    )


@pytest.mark.parametrize("source", list(LEAK_RATES_HZ))
@pytest.mark.parametrize("role", ["train", "validation"])
@pytest.mark.parametrize("case", list(LEAK_CASES))
def test_split_check_fails_a_span_sharing_one_stamp_or_seconds_with_a_test_span(
    tmp_path, monkeypatch, case, role, source
):
    from paper_repro.report import check

    monkeypatch.setattr(check, "check_pools", lambda cfg, lookup=None: None)  # the pools are tested on their own
    start_s, duration_s, test_start_s, shared_s = LEAK_CASES[case]
    cfg = _split_config(tmp_path, source, start_s, duration_s, role, test_start_s)
    if shared_s is None:
        check.check_splits(cfg)
        return
    rows = round(shared_s * LEAK_RATES_HZ[source]) + 1
    with pytest.raises(check.CheckFailed, match=rf"^o \(training or validation\) is rendered along {rows} ground"):
        check.check_splits(cfg)


def test_split_check_fails_a_test_sequence_that_trains_in_another_split(tmp_path, monkeypatch):
    from paper_repro.report import check

    monkeypatch.setattr(check, "check_pools", lambda cfg, lookup=None: None)
    cfg = _split_config(tmp_path, "file", 5.005, 5.0, "train")
    other = dataclasses.replace(cfg.split("smoke"), train=("t",), test=("o",))
    tum = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, source="tum"))  # names are all it compares
    for base in (cfg, tum):
        check.check_splits(base)
        for splits in (
            {**cfg.splits, "b": other},
            {"smoke": dataclasses.replace(cfg.split("smoke"), validation=("t",))},
        ):
            with pytest.raises(check.CheckFailed, match=r"^test sequence\(s\) \[.*'t'.*\] also train or validate"):
                check.check_splits(dataclasses.replace(base, splits=splits))


def test_pair_rpe_matches_the_trajectory_rpe(rng):
    from paper_repro.scoring.pair_rpe import pair_rpe
    from paper_repro.scoring.trajectory_errors import evaluate_trajectory
    from paper_repro.tum.files import Trajectory

    gt = geometry.random_poses(rng, 40, translation_scale_m=0.3)
    noise = geometry.random_poses(rng, 40, translation_scale_m=0.01)
    est = gt @ geometry.vector_to_pose(0.05 * geometry.pose_to_vector(noise, "rotvec"), "rotvec")
    rel_gt = geometry.pose_to_vector(geometry.relative_poses(gt), "rotvec")
    rel_est = geometry.pose_to_vector(geometry.relative_poses(est), "rotvec")
    got = pair_rpe(rel_est, rel_gt, "rotvec")
    stamps = np.arange(40) * 0.1
    ref = evaluate_trajectory(Trajectory.from_poses(stamps, gt), Trajectory.from_poses(stamps, est), 0.02)
    assert got.rpe_trans_m == pytest.approx(ref["rpe_trans_m"], rel=1e-6)
    assert got.rpe_rot_deg == pytest.approx(ref["rpe_rot_deg"], rel=1e-6)
    zero = pair_rpe(np.zeros_like(rel_gt), rel_gt, "rotvec")
    assert zero.rpe_trans_m == pytest.approx(zero.zero_rpe_trans_m) and not zero.beats_zero
    exact = pair_rpe(rel_gt, rel_gt, "rotvec")
    assert exact.rpe_trans_m < 1e-9 and exact.beats_zero


def test_manifest_round_trip_and_tampering(tmp_path):
    from paper_repro.scoring.shipped_weights import verify_manifest, write_manifest

    (tmp_path / "fr1" / "rgb").mkdir(parents=True)
    (tmp_path / "fr1" / "rgb" / "model.keras").write_bytes(b"weights")
    (tmp_path / "fr1" / "rgb" / "config.toml").write_text("x = 1\n")
    write_manifest(tmp_path)
    assert verify_manifest(tmp_path) == 2
    (tmp_path / "fr1" / "rgb" / "model.keras").write_bytes(b"weightz")
    with pytest.raises(PaperReproError, match=r"MANIFEST.sha256:\d+: .*model.keras does not match"):
        verify_manifest(tmp_path)
    write_manifest(tmp_path)
    (tmp_path / "extra.txt").write_text("?")
    with pytest.raises(PaperReproError, match="extra.txt is not listed"):
        verify_manifest(tmp_path)


def _summary(values):
    return {"median": float(np.median(values)), "min": min(values), "max": max(values), "n": len(values)}


def test_ranking_notes_claim_only_separated_ranges():
    from paper_repro.report.table2 import ranking_notes

    row = {
        "sequence": "s",
        "fused": _summary([0.10, 0.11, 0.12]),
        "rgb": _summary([0.115, 0.2, 0.3]),
        "depth": _summary([0.3, 0.31, 0.32]),
        "imu": None,
        "rgbd": None,
        "zero": _summary([0.5]),
    }
    (note,) = ranking_notes([row])
    assert note.startswith("s: RGB-D + IMU (fused) (0.110 m)")
    assert "lies below Depth only" in note and "overlaps RGB only" in note
    assert "every seed of every learned network beats zero motion" in note
    row["depth"] = _summary([0.3, 0.6, 0.7])
    assert "some seed of Depth only does not beat zero motion" in ranking_notes([row])[0]


def test_a_run_is_checked_only_on_the_settings_its_network_reads():
    from paper_repro.train import training_settings
    from paper_repro.train.run_folder import scores_start

    base = load_experiment(REPO / "experiments" / "smoke.toml")
    other = dataclasses.replace(
        base,
        train=dataclasses.replace(base.train, fused_init="rgbd", modality_epochs={"fused": base.train.epochs + 3}),
    )
    split = next(iter(base.splits))
    for modality in ("rgb", "depth", "imu", "rgbd"):
        assert training_settings(other, split, modality) == training_settings(base, split, modality)
    fused_now, fused_before = training_settings(other, split, "fused"), training_settings(base, split, "fused")
    assert fused_now["train"]["epochs"] == base.train.epochs + 3 != fused_before["train"]["epochs"]
    assert fused_now["train"]["fused_init"] == "rgbd"
    # Without a modality, every setting counts.
    assert training_settings(other, split) != training_settings(base, split)
    # train.checkpoint_start: read by the networks that have a start worth keeping (trained sources).
    keep = load_experiment(REPO / "experiments" / "study.toml", ["train.checkpoint_start=false"])
    score = dataclasses.replace(keep, train=dataclasses.replace(keep.train, checkpoint_start=True))
    for modality in ("rgb", "depth", "imu"):
        assert not scores_start(score, modality)
        assert training_settings(keep, "fr1", modality) == training_settings(score, "fr1", modality)
    for modality in ("rgbd", "fused"):
        assert scores_start(score, modality) and not scores_start(keep, modality)


def test_a_resumed_run_reads_back_its_starts_score(tmp_path):
    """train.checkpoint_start: a run resumed after a kill keeps the start it scored before its first epoch (the
    start's weights are gone from the model by then); scoring again would need a model, and none is given here."""
    from paper_repro.train.validation import START_WEIGHTS, score_start

    record = {"val_loss": 3.1e-4, "val_ate_m": 0.145}
    (tmp_path / "start.json").write_text(json.dumps(record))
    (tmp_path / START_WEIGHTS).write_bytes(b"weights")
    assert score_start(None, None, None, None, tmp_path, initial=2) == record
    (tmp_path / START_WEIGHTS).unlink()  # a record without its weights is not a start to keep: scored again
    with pytest.raises(AttributeError):
        score_start(None, None, None, None, tmp_path, initial=2)
