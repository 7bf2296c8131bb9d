"""The inference paths (`paper-repro odometry`, `predict`) on the real fr1/desk frames, with networks whose output
is known: an untrained network whose pose statistics are mean = m, std ~ 0 outputs m for every frame pair, so the
trajectory it writes is fixed by the frames it sees, how the pairs are chained and which network estimates each.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro.cli import main
from paper_repro.config import load_experiment, write_resolved
from paper_repro.errors import PaperReproError

from .conftest import REPO

SMOKE = REPO / "experiments" / "smoke.toml"
# The rows of groundtruth.txt within 0.055 s of the second 10 Hz frame are cut: that frame has no ground truth,
# and (imu.edge_trim_s = 0.02) the IMU has no sample from 0.075 s before it to 0.075 s after it. With
# imu.bridge_max_gap_s = 0.05 the 0.11 s gap is not bridged: the first two pairs have no IMU, the third has.
MOTION_IMU = np.array([0.01, -0.02, 0.03, 0.02, -0.01, 0.04])
MOTION_RGBD = np.array([-0.03, 0.01, 0.02, -0.05, 0.03, 0.01])
MOTION_RGB = np.array([0.0, 0.04, -0.01, 0.01, 0.06, -0.02])


def _motion(v: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(v[3:]).as_matrix()
    m[:3, 3] = v[:3]
    return m


def _chain(motions: list[np.ndarray]) -> np.ndarray:
    """Poses from the identity, each the previous one times the pair's motion (T_{k+1} = T_k M_k)."""
    poses = [np.eye(4)]
    for v in motions:
        poses.append(poses[-1] @ _motion(v))
    return np.array(poses)


def _read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = np.loadtxt(path, comments="#")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :3] = Rotation.from_quat(rows[:, 4:8]).as_matrix()
    poses[:, :3, 3] = rows[:, 1:4]
    return rows[:, 0], poses


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tum):
    """A copy of fr1_desk_first9 with a ground-truth gap and its imu.txt, and three constant networks."""
    from paper_repro.imu import write_sequence_imu
    from paper_repro.models import set_input_statistics
    from paper_repro.paths import run_dir
    from paper_repro.train import build_experiment_model

    root = tmp_path_factory.mktemp("inference")
    folder = root / "data" / "desk"
    shutil.copytree(tum / "fr1_desk_first9", folder)
    lines = (folder / "rgb.txt").read_text().splitlines()
    stamps = np.array([float(line.split()[0]) for line in lines if not line.startswith("#")])
    frames = stamps[[0, 3, 6, 8]]  # the 10 Hz frames (tests/test_samples.py)
    gt_lines = (folder / "groundtruth.txt").read_text().splitlines()
    keep = [g for g in gt_lines if g.startswith("#") or abs(float(g.split()[0]) - frames[1]) >= 0.055]
    (folder / "groundtruth.txt").write_text("\n".join(keep) + "\n")
    overrides = [
        'data.source="tum"',
        f'data.root="{root / "data"}"',
        f'data.cache_dir="{root / "cache"}"',
        f'train.runs_root="{root / "runs"}"',
        f'predict.results_root="{root / "results"}"',
        "train.window=2",
        "imu.edge_trim_s=0.02",
        "imu.bridge_max_gap_s=0.05",
        'splits.smoke.train=["other"]',
        "splits.smoke.validation=[]",
        'splits.smoke.test=["desk"]',
    ]
    cfg = load_experiment(SMOKE, overrides)
    write_sequence_imu(folder, cfg.imu)
    models = {}
    for modality, motion in (("imu", MOTION_IMU), ("rgbd", MOTION_RGBD), ("rgb", MOTION_RGB)):
        model = build_experiment_model(cfg, modality)
        set_input_statistics(model, pose_mean=motion, pose_std=np.full(6, 1e-7))
        out = run_dir(cfg, "smoke", modality, 0)
        out.mkdir(parents=True)
        model.save(out / "model.keras")
        write_resolved(cfg, out / "config.toml")
        models[modality] = out / "model.keras"
    return {"cfg": cfg, "folder": folder, "frames": frames, "models": models, "root": root}


def _assert_trajectory(path: Path, frames: np.ndarray, motions: list[np.ndarray]) -> None:
    stamps, poses = _read_tum(path)
    np.testing.assert_allclose(stamps, frames, atol=1e-6)
    np.testing.assert_allclose(poses, _chain(motions), atol=2e-5)


def test_odometry_writes_the_networks_motion_at_every_frame(setup, tmp_path, capsys):
    out = tmp_path / "rgb.txt"
    args = ["odometry", "--model", str(setup["models"]["rgb"]), "--sequence", str(setup["folder"]), "--out", str(out)]
    assert main(args) == 0
    _assert_trajectory(out, setup["frames"], [MOTION_RGB] * 3)
    coverage = json.loads(out.with_name("rgb.coverage.json").read_text())
    assert coverage["frames"] == 4 and coverage["pairs"] == 3 and coverage["frame_rate_hz"] == 10.0
    # The second frame lies in the ground-truth gap: no ground truth there, and neither pair touching it has a target.
    assert coverage["frames_without_groundtruth"] == 1 and coverage["pairs_without_target"] == 2
    assert coverage["image_breaks_s"] == [] and "imu" not in coverage
    assert f"by the rgb network {setup['models']['rgb']}" in out.read_text()


def test_odometry_keeps_its_cache_out_of_the_current_folder(setup, tmp_path, monkeypatch):
    """A model whose config gives a relative data.cache_dir (the profiles' "data/cache", relative to the checkout it
    was trained in): odometry run from any folder puts the cache in the user's cache folder, not ./data/cache."""
    import dataclasses

    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(setup["models"]["rgb"], run / "model.keras")
    cfg = setup["cfg"]
    write_resolved(
        dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, cache_dir="data/cache")), run / "config.toml"
    )
    cwd, xdg = tmp_path / "cwd", tmp_path / "xdg"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("XDG_CACHE_HOME", str(xdg))
    args = ["odometry", "--model", str(run / "model.keras"), "--sequence", str(setup["folder"]), "--out"]
    assert main([*args, str(tmp_path / "a.txt")]) == 0
    assert list(cwd.iterdir()) == []
    assert [p.name.split("-")[0] for p in (xdg / "paper-repro").iterdir()] == ["desk"]
    assert main([*args, str(tmp_path / "b.txt"), "--cache-dir", str(tmp_path / "mine")]) == 0
    assert [p.name.split("-")[0] for p in (tmp_path / "mine").iterdir()] == ["desk"] and list(cwd.iterdir()) == []


def test_odometry_hands_pairs_without_imu_to_the_fallback(setup, tmp_path, capsys):
    out = tmp_path / "imu.txt"
    args = ["odometry", "--model", str(setup["models"]["imu"]), "--sequence", str(setup["folder"]), "--out", str(out)]
    assert main(args) == 2
    assert "2 frame pairs in 1 spans" in capsys.readouterr().err and not out.exists()
    assert main([*args, "--fallback-model", str(setup["models"]["rgbd"])]) == 0
    # Pairs 0 and 1 reach into the gap (no IMU): the rgbd network's motion; pair 2 has IMU: the imu network's.
    _assert_trajectory(out, setup["frames"], [MOTION_RGBD, MOTION_RGBD, MOTION_IMU])
    imu = json.loads(out.with_name("imu.coverage.json").read_text())["imu"]
    f = setup["frames"]
    assert imu["pairs_handed_over"] == 2 and imu["handed_over_spans_s"] == [[round(f[0], 6), round(f[2], 6)]]
    assert imu["pairs_bridged"] == 0 and imu["bridged_gaps_s"] == [] and len(imu["long_gaps_s"]) == 1
    a, b = imu["long_gaps_s"][0]
    assert a < f[1] - 0.05 and b > f[1] + 0.05 and b - a == pytest.approx(0.11, abs=0.011)
    assert str(setup["models"]["rgbd"]) in imu["handed_to"]


def test_predict_uses_the_splits_runs_with_the_same_result(setup):
    from paper_repro.predict import predict

    cfg = setup["cfg"]
    result = predict(cfg, "smoke", "desk", "imu")  # the split's rgbd run estimates the pairs without IMU
    assert (
        result.trajectory_path
        == setup["root"] / "results" / "smoke" / "trajectories" / "smoke" / "desk" / "imu-seed0.txt"
    )
    _assert_trajectory(result.trajectory_path, setup["frames"], [MOTION_RGBD, MOTION_RGBD, MOTION_IMU])
    _assert_trajectory(predict(cfg, "smoke", "desk", "rgb").trajectory_path, setup["frames"], [MOTION_RGB] * 3)


def test_odometry_runs_a_shipped_network_whose_config_names_the_removed_variants_off(desk, tmp_path, capsys):
    """The study's shipped networks were saved, and their config.toml written, before issue 41 removed the flow input,
    the motion prior and the gate: both name them at their neutral values ("frames", "none", 0), and run as they
    are. The same config with a variant turned on is refused in one line naming the key; nothing is written."""
    weights = REPO / "results" / "study" / "weights" / "fr1" / "fused" / "seed0"
    text = (weights / "config.toml").read_text()
    assert 'rgb_input = "frames"' in text and 'motion_prior = "none"' in text and "prior_gyro_gate_deg = 0.0" in text
    out = tmp_path / "fused.txt"
    cache = ["--set", f'data.cache_dir="{tmp_path / "cache"}"']
    args = ["odometry", "--model", str(weights / "model.keras"), "--sequence", str(desk), *cache]
    assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
    assert len(out.read_text().splitlines()) > 3
    flow = tmp_path / "config.toml"
    flow.write_text(text.replace('rgb_input = "frames"', 'rgb_input = "flow"'))
    bad = tmp_path / "bad.txt"
    capsys.readouterr()
    assert main([*args, "--out", str(bad), "--experiment", str(flow)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "data.rgb_input was removed (issue 41" in err and "git history" in err
    assert not bad.exists()


def _calibrated_run(setup, tmp_path, gains, sha=None):
    """A copy of the constant rgb network's run folder with a calibration.json beside it."""
    from paper_repro.atomic import sha256_file
    from paper_repro.scoring.gains import Calibration

    run = tmp_path / "weights" / "smoke" / "rgb" / "seed0"
    shutil.copytree(setup["models"]["rgb"].parent, run)
    model = run / "model.keras"
    record = Calibration(tuple(gains), tuple(gains), 0.1, 3, ("desk",), sha or sha256_file(model)).to_dict()
    (run / "calibration.json").write_text(json.dumps(record))
    return model


def test_odometry_applies_the_calibration_beside_the_model_when_asked(setup, tmp_path, capsys):
    gains = np.array([2.0, 1.0, 0.5, 1.0, 4.0, 1.0])
    model = _calibrated_run(setup, tmp_path, gains)
    raw = tmp_path / "raw.txt"
    args = ["odometry", "--model", str(model), "--sequence", str(setup["folder"]), "--out", str(raw)]
    assert main(args) == 0  # the network's own motion by default: the calibration is a deviation
    _assert_trajectory(raw, setup["frames"], [MOTION_RGB] * 3)
    assert "divided by the gains" not in raw.read_text()
    out = tmp_path / "cal.txt"
    assert main([*args[:-1], str(out), "--calibrated"]) == 0
    _assert_trajectory(out, setup["frames"], [MOTION_RGB / gains] * 3)
    assert "divided by the gains [2.0000 1.0000 0.5000 1.0000 4.0000 1.0000]" in out.read_text()
    (model.parent / "calibration.json").unlink()
    capsys.readouterr()
    assert main([*args[:-1], str(tmp_path / "none.txt"), "--calibrated"]) == 2
    assert "calibration.json: not found; --calibrated divides" in capsys.readouterr().err
    assert not (tmp_path / "none.txt").exists()


def test_odometry_refuses_a_stale_calibration(setup, tmp_path, capsys):
    model = _calibrated_run(setup, tmp_path, np.ones(6), sha="0" * 64)
    out = tmp_path / "cal.txt"
    capsys.readouterr()
    args = ["odometry", "--model", str(model), "--sequence", str(setup["folder"]), "--out", str(out), "--calibrated"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "calibration.json: fitted for the model with sha256 0000" in err and not out.exists()


def test_calibrate_fits_on_validation_and_predict_writes_the_calibrated_trajectory(setup, tmp_path):
    """calibrate reads the split's validation sequences only; predict then writes <modality>_cal beside the raw."""
    import dataclasses

    from paper_repro.geometry import pose_to_vector
    from paper_repro.predict import predict
    from paper_repro.predict.calibrate import calibrate_trained
    from paper_repro.scoring.gains import fit_gains, read_calibration
    from paper_repro.scoring.motion_scores import paired_motions
    from paper_repro.tum.files import read_groundtruth, read_trajectory

    base = setup["cfg"]
    cfg = dataclasses.replace(
        base,
        splits={"smoke": dataclasses.replace(base.splits["smoke"], validation=("desk",))},
        calibrate=dataclasses.replace(base.calibrate, modalities=("rgb",), min_gain=0.1),
        train=dataclasses.replace(base.train, runs_root=str(tmp_path / "runs")),
        predict=dataclasses.replace(base.predict, results_root=str(tmp_path / "results")),
    )
    run = tmp_path / "runs" / base.name / "smoke" / "rgb" / "seed0"
    shutil.copytree(setup["models"]["rgb"].parent, run)
    with pytest.raises(PaperReproError, match=r"calibration.json: not found; calibrate.modalities lists 'rgb'"):
        predict(cfg, "smoke", "desk", "rgb")
    (path,) = calibrate_trained(cfg, ["smoke"], [0])
    assert path == run / "calibration.json"
    calibration = read_calibration(path)
    assert calibration.sequences == ("desk",) and calibration.pairs == 3
    # the gains are the regression of the network's motion on the true one over the validation pairs
    raw = read_trajectory(predict(cfg, "smoke", "desk", "rgb").trajectory_path)
    _, _, est_rel, true_rel = paired_motions(read_groundtruth(setup["folder"] / "groundtruth.txt"), raw)
    gains, fitted = fit_gains(pose_to_vector(est_rel), pose_to_vector(true_rel), 0.1)
    assert 1 < int(np.sum(gains != 1.0)) < 6  # some components calibrated, some left alone
    np.testing.assert_allclose(calibration.fitted_gains, fitted, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(calibration.gains, gains, rtol=1e-5, atol=1e-5)
    cal = tmp_path / "results" / base.name / "trajectories" / "smoke" / "desk" / "rgb_cal-seed0.txt"
    _assert_trajectory(cal, setup["frames"], [MOTION_RGB / np.array(calibration.gains)] * 3)
    assert "calibration.json sha256" in cal.read_text()
    assert calibrate_trained(dataclasses.replace(cfg, calibrate=base.calibrate), ["smoke"], [0]) == []


def test_unseen_reports_the_raw_and_the_calibrated_network(setup, tmp_path):
    from paper_repro.report.generalisation import unseen_report

    gains = np.array([2.0, 1.0, 0.5, 1.0, 4.0, 1.0])
    model = _calibrated_run(setup, tmp_path, gains)
    _, record = unseen_report([model], setup["folder"], tmp_path / "unseen")
    tags = [r["tag"] for r in record["models"]]
    assert tags == ["smoke-rgb-seed0", "smoke-rgb-seed0-cal"]
    raw, cal = (Path(r["trajectory"]) for r in record["models"])
    _assert_trajectory(raw, setup["frames"], [MOTION_RGB] * 3)
    _assert_trajectory(cal, setup["frames"], [MOTION_RGB / gains] * 3)
    assert record["models"][1]["calibration"].endswith("calibration.json")
    assert "smoke-rgb-seed0-cal" in (tmp_path / "unseen" / "desk.md").read_text()
