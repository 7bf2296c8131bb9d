"""Gain calibration (paper_repro.scoring.gains): the fit, its inverse on trajectories, the file it is kept in, the
Table II columns it adds; the stage itself (calibrate, predict, odometry) runs in tests/test_odometry.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from paper_repro.errors import PaperReproError
from paper_repro.geometry import integrate_relative, pose_to_vector, random_poses, relative_poses, vector_to_pose
from paper_repro.paths import calibrated_method, method_modality, parse_method
from paper_repro.report.table2 import build_rows, render_csv, render_markdown
from paper_repro.scoring.gains import (
    Calibration,
    calibrate_relative,
    calibrated_trajectory,
    fit_gains,
    read_calibration,
    read_model_calibration,
)
from paper_repro.scoring.motion_scores import decompose
from paper_repro.tum.files import Trajectory

GAINS = np.array([0.5, 0.3, 0.9, 0.8, 1.2, 0.6])


def _true_motion(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 6) per-pair motions of hand-held size: ~2 cm and ~1 degree per pair."""
    return np.hstack([rng.normal(0, 0.02, (n, 3)), rng.normal(0, 0.02, (n, 3))])


def test_fit_gains_recovers_each_components_gain():
    rng = np.random.default_rng(0)
    true = _true_motion(rng, 4000)
    est = true * GAINS + rng.normal(0, 0.004, true.shape)  # shrunk, plus noise independent of the motion
    gains, fitted = fit_gains(est, true, min_gain=0.1)
    np.testing.assert_allclose(fitted, GAINS, atol=0.01)
    np.testing.assert_array_equal(gains, fitted)


def test_components_below_min_gain_or_without_motion_are_left_alone():
    rng = np.random.default_rng(1)
    true = _true_motion(rng, 500)
    true[:, 4] = 0.0  # no rotation about y at all: nothing to fit
    est = true * np.array([0.5, 0.05, -0.3, 1.0, 1.0, 0.7])
    gains, fitted = fit_gains(est, true, min_gain=0.1)
    np.testing.assert_allclose(fitted, [0.5, 0.05, -0.3, 1.0, 1.0, 0.7], atol=1e-12)
    np.testing.assert_allclose(gains, [0.5, 1.0, 1.0, 1.0, 1.0, 0.7], atol=1e-12)
    with pytest.raises(ValueError, match=r"\(P, 6\)"):
        fit_gains(est[:, :3], true[:, :3], 0.1)
    with pytest.raises(ValueError, match=r"\(P, 6\)"):
        fit_gains(np.zeros((0, 6)), np.zeros((0, 6)), 0.1)


def test_calibration_undoes_a_shrunk_estimate_exactly():
    """An estimate whose every per-pair component is the true one times its gain chains back to the truth."""
    rng = np.random.default_rng(2)
    true_rel = vector_to_pose(_true_motion(rng, 50))
    start = random_poses(rng, 1)[0]
    stamps = np.arange(51) * 0.1
    truth = Trajectory.from_poses(stamps, integrate_relative(true_rel, start))
    shrunk = Trajectory.from_poses(stamps, integrate_relative(vector_to_pose(pose_to_vector(true_rel) * GAINS), start))
    fixed = calibrated_trajectory(shrunk, GAINS)
    np.testing.assert_allclose(fixed.poses, truth.poses, atol=1e-9)
    np.testing.assert_array_equal(fixed.timestamps_s, stamps)
    # ... and the decomposition sees the gains before and unit gains after
    np.testing.assert_allclose(decompose(truth, shrunk).gains_per_axis, GAINS, atol=1e-6)
    np.testing.assert_allclose(decompose(truth, fixed).gains_per_axis, np.ones(6), atol=1e-6)


def test_a_held_pose_stays_held_and_unit_gains_change_nothing():
    rng = np.random.default_rng(3)
    rel = vector_to_pose(_true_motion(rng, 10))
    rel[4] = np.eye(4)  # an image break: the estimate holds its pose
    poses = integrate_relative(rel, np.eye(4))
    traj = Trajectory.from_poses(np.arange(11) * 0.1, poses)
    out = calibrated_trajectory(traj, GAINS)
    np.testing.assert_allclose(relative_poses(out.poses)[4], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(calibrated_trajectory(traj, np.ones(6)).poses, poses, atol=1e-12)
    assert calibrate_relative(np.zeros((0, 4, 4)), GAINS).shape == (0, 4, 4)
    single = Trajectory.from_poses(np.array([0.0]), poses[:1])
    np.testing.assert_allclose(calibrated_trajectory(single, GAINS).poses, poses[:1])


def _calibration(**overrides) -> dict:
    c = Calibration(tuple(GAINS), tuple(GAINS), 0.1, 123, ("val_a",), "ab" * 32).to_dict()
    return {**c, **overrides}


def test_calibration_file_round_trip_and_bad_files(tmp_path):
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(_calibration()))
    c = read_calibration(path)
    assert c.gains == tuple(GAINS) and c.pairs == 123 and c.sequences == ("val_a",) and c.model_sha256 == "ab" * 32
    path.write_text('{"gains": [1, 2,\n 3')
    with pytest.raises(PaperReproError, match=r"calibration.json: line 2: not JSON"):
        read_calibration(path)
    path.write_text(json.dumps(_calibration(gains=[1.0, 2.0])))
    with pytest.raises(PaperReproError, match=r"expected 6 finite positive gains"):
        read_calibration(path)
    path.write_text(json.dumps(_calibration(gains=[1.0, 0.0, 1.0, 1.0, 1.0, 1.0])))
    with pytest.raises(PaperReproError, match=r"expected 6 finite positive gains"):
        read_calibration(path)
    bad = _calibration()
    del bad["fitted_gains"]
    path.write_text(json.dumps(bad))
    with pytest.raises(PaperReproError, match=r"not a calibration record \(KeyError"):
        read_calibration(path)
    path.write_text("[1, 2]")
    with pytest.raises(PaperReproError, match="expected a JSON object"):
        read_calibration(path)
    with pytest.raises(PaperReproError, match="no such calibration file"):
        read_calibration(tmp_path / "missing.json")


def test_a_calibration_fitted_for_another_model_is_refused(tmp_path):
    (tmp_path / "calibration.json").write_text(json.dumps(_calibration()))
    model = tmp_path / "model.keras"
    calibration, line = read_model_calibration(model, "ab" * 32, "fit one")
    assert calibration.pairs == 123
    assert line.startswith("per-pair motion divided by the gains [0.5000 0.3000 0.9000 0.8000 1.2000 0.6000]")
    assert f"{tmp_path / 'calibration.json'} sha256 " in line
    with pytest.raises(PaperReproError, match=r"fitted for the model with sha256 abab.*fit it again"):
        read_model_calibration(model, "cd" * 32, "fit one")
    with pytest.raises(PaperReproError, match=r"other/calibration.json: not found; fit one"):
        read_model_calibration(tmp_path / "other" / "model.keras", "ab" * 32, "fit one")


# The calibration stage on sequences whose estimates differ in gain by role: fitted on the validation sequences it
# finds their gain exactly; any test (or training) sequence in the fit would pull it towards another one.
STAGE_GAINS = {
    "val_a": GAINS,
    "val_b": GAINS,
    "test_a": np.array([0.9, 0.7, 0.4, 0.5, 0.7, 1.1]),
    "train_a": np.array([1.1, 1.3, 0.25, 0.3, 0.9, 0.8]),
}


def test_calibrate_fits_the_validation_sequences_gain_never_the_tests(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from paper_repro.config import load_experiment
    from paper_repro.predict import calibrate as stage
    from paper_repro.tum.files import read_groundtruth, write_trajectory

    from .conftest import REPO

    cfg = load_experiment(
        REPO / "experiments" / "smoke.toml",
        [
            'data.source="tum"',
            f'data.root="{tmp_path / "data"}"',
            f'train.runs_root="{tmp_path / "runs"}"',
            'splits.smoke.train=["train_a"]',
            'splits.smoke.validation=["val_a", "val_b"]',
            'splits.smoke.test=["test_a"]',
        ],
    )
    rng = np.random.default_rng(4)
    for k, name in enumerate(STAGE_GAINS):  # each its own motion, 30 poses at 10 Hz
        stamps = 100.0 * (k + 1) + 0.1 * np.arange(30)
        poses = integrate_relative(vector_to_pose(_true_motion(rng, 29)), random_poses(rng, 1)[0])
        folder = tmp_path / "data" / name
        for part in ("rgb", "depth"):  # the layout sequence_dir asks for; the stub network reads no frame
            (folder / part).mkdir(parents=True)
            (folder / f"{part}.txt").write_text("")
        write_trajectory(folder / "groundtruth.txt", Trajectory.from_poses(stamps, poses))
    asked = []

    def split_prediction(cfg_, split, sequence, modality, seed):
        """The network's estimate of ``sequence``: each true per-pair motion times that sequence's gains."""
        asked.append(sequence)
        gt = read_groundtruth(tmp_path / "data" / sequence / "groundtruth.txt")
        rel = vector_to_pose(pose_to_vector(relative_poses(gt.poses)) * STAGE_GAINS[sequence])
        est = Trajectory.from_poses(gt.timestamps_s, integrate_relative(rel, gt.poses[0]))
        return SimpleNamespace(trajectory=est), "float32"

    monkeypatch.setattr(stage, "split_prediction", split_prediction)
    model = tmp_path / "runs" / cfg.name / "smoke" / "rgb" / "seed0" / "model.keras"
    model.parent.mkdir(parents=True)
    model.write_bytes(b"a trained network")
    calibration = read_calibration(stage.calibrate(cfg, "smoke", "rgb", 0))
    np.testing.assert_allclose(calibration.fitted_gains, GAINS, atol=1e-9)  # the validation sequences' gain
    np.testing.assert_allclose(calibration.gains, GAINS, atol=1e-9)
    assert calibration.sequences == ("val_a", "val_b") and calibration.pairs == 2 * 29
    assert sorted(set(asked)) == ["val_a", "val_b"]  # no other sequence was even estimated


def test_calibrated_method_names():
    assert calibrated_method("fused") == "fused_cal"
    assert parse_method("fused_cal-seed2") == ("fused_cal", 2)
    assert method_modality("fused_cal") == "fused" and method_modality("rgbd") == "rgbd"


def _entry(method, seed, ate):
    return {
        "split": "s",
        "sequence": "synth_fr2_desk",
        "method": method,
        "seed": seed,
        "data_source": "synthetic",
        "ate_rmse_m": ate,
        "trajectory": f"t/{method}.txt",
    }


def test_table2_shows_calibrated_columns_only_where_metrics_have_them():
    from paper_repro.config import load_experiment
    from paper_repro.methods import config_mapping, methods_record

    from .conftest import REPO

    paper = config_mapping(load_experiment(REPO / "experiments" / "paper.toml"))  # the paper's networks
    raw = [_entry("fused", 0, 0.3), _entry("fused", 1, 0.5), _entry("rgbd", 0, 0.4), _entry("zero", None, 0.9)]
    record = {"version": 1, "experiment": "x", "data_source": "synthetic", "max_diff_s": 0.02, "entries": raw}
    record["methods"] = methods_record(["fused", "rgbd", "zero", "fused_cal"], paper)
    md = render_markdown(record, build_rows(record), "m.json")
    assert "gains fitted on validation" not in md and "fused_cal_median_m" not in render_csv(build_rows(record))
    record["entries"] = [*raw, _entry("fused_cal", 0, 0.1), _entry("fused_cal", 1, 0.2)]
    rows = build_rows(record)
    md = render_markdown(record, rows, "m.json")
    head = next(line for line in md.splitlines() if line.startswith("| Sequence"))
    titles = [c.strip() for c in head.strip("|").split("|")]
    # a deviation variant: after the learned columns, before the baselines
    cal = titles.index("RGB-D + IMU (fused), gains fitted on validation (deviation)")
    assert cal == titles.index("RGB-D (learned)") + 1 and cal + 1 == titles.index("Zero motion (no estimate)")
    assert "0.150 [0.100–0.200]" in md and "never the test ones" in md
    # the ranking of the learned networks leaves it out: it is not the paper's network
    assert "RGB-D + IMU (fused) (0.400 m)" in md and "gains fitted on validation (0.150 m)" not in md
    assert "fused_cal_median_m" in render_csv(rows)
