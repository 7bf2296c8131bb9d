"""Sample construction on real TUM frames (fr1/desk, its first nine): every expected value is computed here
independently of the kit (scipy's Slerp on the ground-truth file, the PNGs read with OpenCV directly), except the
IMU windows, which are by definition :func:`paper_repro.imu.imu_window` of the pair's two frame stamps.

And the statistics a network holds (RGB mean, IMU and pose mean / std) come from its training sequences only.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from paper_repro import data
from paper_repro.config import load_experiment
from paper_repro.imu import imu_window, write_sequence_imu
from paper_repro.tum.files import read_imu

from .conftest import REPO, cut_groundtruth

BASE = REPO / "experiments" / "base.toml"
SMOKE = REPO / "experiments" / "smoke.toml"
DESK = "fr1_desk_first9"
# The nine 30 Hz frames span 0.27 s. At 10 Hz the kit keeps frames 0, 3 and 6 (each the one nearest 0.1 s after the
# previous pick) and the stream's last frame 8 (0.068 s after frame 6, within half a period); depth frame k is the
# one 9-15 ms after colour frame k.
PICKS_10HZ = [0, 3, 6, 8]


def _frame_list(path: Path) -> tuple[np.ndarray, list[str]]:
    rows = [line.split() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    return np.array([float(r[0]) for r in rows]), [r[1] for r in rows]


def _groundtruth_at(path: Path, stamps: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses of a groundtruth.txt at ``stamps``: positions linearly, rotations by slerp (scipy)."""
    gt = np.loadtxt(path, comments="#")
    slerp = Slerp(gt[:, 0], Rotation.from_quat(gt[:, 4:8]))
    poses = np.tile(np.eye(4), (len(stamps), 1, 1))
    poses[:, :3, :3] = slerp(stamps).as_matrix()
    poses[:, :3, 3] = np.stack([np.interp(stamps, gt[:, 0], gt[:, 1 + k]) for k in range(3)], axis=1)
    return poses


def _motion_vectors(poses: np.ndarray, first: np.ndarray, rotation: str = "rotvec") -> np.ndarray:
    """6-vectors of T_i^-1 T_{i+1} for the pairs (first, first + 1)."""
    out = []
    for i in first:
        rel = np.linalg.inv(poses[i]) @ poses[i + 1]
        r = Rotation.from_matrix(rel[:3, :3])
        out.append(np.concatenate([rel[:3, 3], r.as_rotvec() if rotation == "rotvec" else r.as_euler("xyz")]))
    return np.array(out)


def _raw_rgb(path: Path) -> np.ndarray:
    return cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1]


def _raw_depth_units(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint16
    return image


def _cfg(tmp: Path, *extra: str, base: Path = BASE):
    return load_experiment(base, [f'data.root="{tmp}"', f'data.cache_dir="{tmp / "cache"}"', *extra])


# --------------------------------------------------------------------------------------------------------
# Sample construction


@pytest.mark.parametrize("rotation", ["rotvec", "euler"])
def test_targets_are_the_relative_motion_of_the_interpolated_groundtruth(desk, tmp_path, rotation):
    cfg = _cfg(tmp_path, f'train.rotation="{rotation}"')
    s = data.load_sequence_samples(desk, cfg)
    stamps, files = _frame_list(desk / "rgb.txt")
    depth_stamps, depth_files = _frame_list(desk / "depth.txt")
    np.testing.assert_array_equal(s.frame_stamps_s, stamps[PICKS_10HZ])
    assert list(s.rgb_files) == [files[k] for k in PICKS_10HZ]
    assert list(s.depth_files) == [depth_files[k] for k in PICKS_10HZ]
    assert s.pair_first.tolist() == [0, 1, 2] and s.pair_segment.tolist() == [0, 0, 0]
    poses = _groundtruth_at(desk / "groundtruth.txt", stamps[PICKS_10HZ])
    np.testing.assert_allclose(s.frame_poses, poses, atol=1e-12)
    expected = _motion_vectors(poses, np.arange(3), rotation)
    assert np.abs(expected[:, :3]).max() > 0.02  # the camera moves centimetres per pair: a wrong pair shows
    np.testing.assert_allclose(s.pair_targets, expected, atol=1e-10)
    # ... and what a window hands the network is those targets, in order.
    source = data.WindowSource([s], [None], 2, ("imu",))
    for start in (0, 1):
        np.testing.assert_allclose(source.window_arrays(0, start)["pose"], expected[start : start + 2], atol=1e-6)


def test_imu_windows_are_the_samples_between_the_two_frames(desk, tmp_path):
    cfg = _cfg(tmp_path)
    s = data.load_sequence_samples(desk, cfg)
    imu = read_imu(desk / "imu.txt")
    n = round(cfg.imu.rate_hz / cfg.data.frame_rate_hz)
    t = s.frame_stamps_s
    expected = np.stack([imu_window(imu, t[i], t[i + 1], n) for i in s.pair_first]).astype(np.float32)
    assert s.pair_imu.shape == (3, 10, 6)
    np.testing.assert_array_equal(s.pair_imu, expected)
    # Windows of one and of two pairs from every start: the IMU of exactly those pairs.
    source = data.WindowSource([s], [None], 2, ("imu",))
    for start, length in ((0, 1), (1, 1), (2, 1), (0, 2), (1, 2)):
        np.testing.assert_array_equal(source.window_arrays(0, start, length)["imu"], expected[start : start + length])
    # Neighbouring pairs' windows differ (the noise alone sees to it), so a window one pair off cannot pass.
    assert not np.allclose(expected[0], expected[1])


def test_window_frames_are_i_then_i_plus_1_and_depth_is_raw_over_5000(desk, tmp_path):
    cfg = _cfg(tmp_path, "data.image_height=480", "data.image_width=640")  # TUM's size: no resizing to model
    s = data.load_sequence_samples(desk, cfg)
    cache = data.build_frame_cache(s, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
    rgb = [_raw_rgb(desk / f) for f in s.rgb_files]
    units = [_raw_depth_units(desk / f) for f in s.depth_files]
    clip = cfg.data.depth_clip_m * 5000
    for k in range(len(s.frame_stamps_s)):
        np.testing.assert_array_equal(cache.rgb[k], rgb[k])
        np.testing.assert_array_equal(cache.depth_units[k], np.minimum(units[k], clip))
    assert 0.5 < max(u.max() for u in units) / 5000 < 10.0  # real fr1 depth: metres at 5000 units per metre
    source = data.WindowSource([s], [cache], 2, ("rgb", "depth", "imu"))
    for start, length in ((0, 2), (1, 2), (2, 1)):
        w = source.window_arrays(0, start, length)
        assert w["rgb"].shape == (length, 480, 640, 6) and w["depth"].shape == (length, 480, 640, 2)
        for j in range(length):
            i = int(s.pair_first[start + j])
            np.testing.assert_array_equal(w["rgb"][j, ..., :3], rgb[i])
            np.testing.assert_array_equal(w["rgb"][j, ..., 3:], rgb[i + 1])
            for c, frame in enumerate((i, i + 1)):
                np.testing.assert_allclose(w["depth"][j, ..., c], units[frame] / 5000.0, rtol=1e-6, atol=0)
    # Consecutive 10 Hz frames differ (fr1/desk moves fast), so a pair of one frame twice cannot pass.
    assert np.abs(rgb[0].astype(int) - rgb[1]).mean() > 5


# Depths around the paper's bound ("depth scaled into [0, 10]"), in metres: no measurement, near, just below, at and
# just above 10 m, and far beyond it; what the networks must see of each.
DEPTHS_M = np.array([0.0, 0.05, 5.0, 9.99, 10.0, 10.01, 13.0, 30.0])
SEEN_M = np.array([0.0, 0.05, 5.0, 9.99, 10.0, 10.0, 10.0, 10.0])


@pytest.mark.parametrize("profile", ["base", "paper", "study", "demo", "smoke"])
def test_every_profile_clips_depth_at_the_papers_10_m(profile):
    assert load_experiment(REPO / "experiments" / f"{profile}.toml").data.depth_clip_m == 10.0


def test_depth_preprocessing_clips_at_10_m_and_keeps_no_measurement_at_0():
    pre = data.Preprocessing.from_config(load_experiment(BASE))
    pre = dataclasses.replace(pre, image_height=1, image_width=len(DEPTHS_M))  # no resizing
    units = data.frame_cache.preprocess_depth_units(DEPTHS_M[None, :], pre)
    np.testing.assert_array_equal(units[0], np.rint(SEEN_M * 5000).astype(np.uint16))


def test_cached_windows_hold_depth_clipped_at_10_m(tmp_path):
    """Depth PNGs (TUM's 5000 units per metre, written here with OpenCV) holding depths around 10 m: the frame
    cache and the windows the networks read give each clipped to [0, 10] m, at the profile's size and resized."""
    folder = tmp_path / "seq"
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    depth = np.zeros((480, 640), np.uint16)
    for k, d in enumerate(DEPTHS_M[:-1]):  # 30 m does not fit a TUM PNG (65535 units = 13.1 m)
        depth[:, 80 * k : 80 * (k + 1)] = round(d * 5000)
    rgb = np.full((480, 640, 3), 128, np.uint8)
    for i in range(2):
        cv2.imwrite(str(folder / "rgb" / f"{i}.png"), rgb)
        cv2.imwrite(str(folder / "depth" / f"{i}.png"), depth)
    for kind in ("rgb", "depth"):
        (folder / f"{kind}.txt").write_text(f"0.000000 {kind}/0.png\n0.100000 {kind}/1.png\n")
    frames = data.SequenceFrames(
        name="seq",
        folder=folder,
        frame_stamps_s=np.array([0.0, 0.1]),
        rgb_files=("rgb/0.png", "rgb/1.png"),
        depth_files=("depth/0.png", "depth/1.png"),
        frame_poses=np.tile(np.eye(4), (2, 1, 1)),
        frame_segment=np.zeros(2, np.int64),
    )
    samples = data.SequenceSamples(
        **{f.name: getattr(frames, f.name) for f in dataclasses.fields(data.SequenceFrames)},
        pair_first=np.array([0]),
        pair_targets=np.zeros((1, 6)),
        pair_imu=np.zeros((1, 10, 6), np.float32),
        pair_segment=np.zeros(1, np.int64),
    )
    for height, width in ((480, 640), (48, 64)):
        cfg = _cfg(tmp_path, f"data.image_height={height}", f"data.image_width={width}")
        cache = data.build_frame_cache(samples, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
        w = data.WindowSource([samples], [cache], 1, ("depth",)).window_arrays(0, 0)
        step = width // 8
        for c in range(2):  # the pair's two depth maps, (H, W) metres each
            for k, seen in enumerate(SEEN_M[:-1]):
                np.testing.assert_allclose(w["depth"][0, :, step * k : step * (k + 1), c], seen, rtol=0, atol=1e-6)


def test_resized_cache_keeps_the_depth_scale_and_colour(desk, tmp_path):
    cfg = _cfg(tmp_path, "data.image_height=120", "data.image_width=160")
    s = data.load_sequence_samples(desk, cfg)
    source = data.WindowSource(
        [s], [data.build_frame_cache(s, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)], 1, ("rgb", "depth")
    )
    w = source.window_arrays(0, 0)
    raw = _raw_depth_units(desk / s.depth_files[0]) / 5000.0
    # Nearest-neighbour: every resized depth is one of the frame's own depths, in metres; and the picture's
    # colour survives area averaging (per-channel means within one level).
    assert np.isin(np.round(w["depth"][0, ..., 0] * 5000).astype(int), np.round(raw * 5000).astype(int)).all()
    assert w["depth"][0, ..., 0].max() == pytest.approx(raw.max(), rel=0.05)
    np.testing.assert_allclose(
        w["rgb"][0, ..., :3].reshape(-1, 3).mean(axis=0),
        _raw_rgb(desk / s.rgb_files[0]).reshape(-1, 3).mean(axis=0),
        atol=1.0,
    )


def test_windows_respect_segments_of_a_groundtruth_gap(desk, tmp_path):
    # Every 30 Hz frame, with 0.11 s of ground truth cut around frame 4: frames 3-5 lie in a gap over max_gap_s
    # (0.1 s), so the chain breaks into frames 0-2 and 6-8 and no pair nor window spans the gap.
    folder = tmp_path / "gapped"
    shutil.copytree(desk, folder)
    stamps, files = _frame_list(folder / "rgb.txt")
    cut_groundtruth(desk / "groundtruth.txt", folder / "groundtruth.txt", stamps[4] - 0.055, stamps[4] + 0.055)
    cfg = _cfg(tmp_path, "data.frame_rate_hz=30.0")
    s = data.load_sequence_samples(folder, cfg)
    kept = [0, 1, 2, 6, 7, 8]
    np.testing.assert_array_equal(s.frame_stamps_s, stamps[kept])
    assert s.frame_segment.tolist() == [0, 0, 0, 1, 1, 1]
    assert s.pair_first.tolist() == [0, 1, 3, 4] and s.pair_segment.tolist() == [0, 0, 1, 1]
    poses = _groundtruth_at(folder / "groundtruth.txt", stamps[kept])
    np.testing.assert_allclose(s.pair_targets, _motion_vectors(poses, s.pair_first), atol=1e-10)
    imu = read_imu(folder / "imu.txt")
    for k, i in enumerate(s.pair_first):
        np.testing.assert_array_equal(
            s.pair_imu[k], imu_window(imu, stamps[kept[i]], stamps[kept[i + 1]], 3).astype(np.float32)
        )
    assert s.window_starts(2).tolist() == [0, 2]  # never pairs 1 and 2 together: they straddle the gap
    assert s.window_starts(3).tolist() == []
    assert data.training_windows([s, s], 2, 1).tolist() == [[0, 0], [0, 2], [1, 0], [1, 2]]
    # A hole in the image stream breaks the chain the same way.
    folder2 = tmp_path / "holed"
    shutil.copytree(desk, folder2)
    lines = (desk / "rgb.txt").read_text().splitlines()
    (folder2 / "rgb.txt").write_text("\n".join(line for line in lines if files[5] not in line) + "\n")
    s2 = data.load_sequence_samples(folder2, cfg)
    assert s2.frame_segment.tolist() == [0, 0, 0, 0, 0, 1, 1, 1]
    assert s2.pair_first.tolist() == [0, 1, 2, 3, 5, 6]
    assert s2.window_starts(4).tolist() == [0]


# --------------------------------------------------------------------------------------------------------
# Statistics from training data only


def test_input_statistics_are_exact_on_known_caches():
    rng = np.random.default_rng(3)

    def samples(n_frames, imu, targets):
        n = len(targets)
        return data.SequenceSamples(
            name="s",
            folder=Path("."),
            frame_stamps_s=np.arange(n_frames) * 0.1,
            rgb_files=("x",) * n_frames,
            depth_files=("x",) * n_frames,
            frame_poses=np.tile(np.eye(4), (n_frames, 1, 1)),
            frame_segment=np.zeros(n_frames, int),
            pair_first=np.arange(n),
            pair_targets=targets,
            pair_imu=imu,
            pair_segment=np.zeros(n, int),
        )

    rgb_a = rng.integers(0, 256, (5, 4, 6, 3), dtype=np.uint8)
    rgb_b = rng.integers(0, 256, (3, 4, 6, 3), dtype=np.uint8)
    imu_a, imu_b = rng.normal(size=(4, 10, 6)).astype(np.float32), rng.normal(2.0, 3.0, (2, 10, 6)).astype(np.float32)
    tgt_a, tgt_b = rng.normal(size=(4, 6)), rng.normal(0.5, 0.1, (2, 6))
    tgt_a[1] = np.nan  # a pair without ground truth: in neither the IMU nor the pose statistics
    imu_b[0, 3] = np.nan  # a pair without IMU: likewise
    seqs = [samples(5, imu_a, tgt_a), samples(3, imu_b, tgt_b)]
    caches = [data.FrameCache(rgb_a, None, Path(".")), data.FrameCache(rgb_b, None, Path("."))]
    stats = data.input_statistics(seqs, caches)
    pixels = np.concatenate([rgb_a.reshape(-1, 3), rgb_b.reshape(-1, 3)]).astype(np.float64)
    np.testing.assert_allclose(stats["rgb_mean"], pixels.mean(axis=0), rtol=1e-6)
    imu = np.concatenate([imu_a[[0, 2, 3]].reshape(-1, 6), imu_b[[1]].reshape(-1, 6)]).astype(np.float64)
    np.testing.assert_allclose(stats["imu_mean"], imu.mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(stats["imu_std"], imu.std(axis=0), rtol=1e-5)
    targets = np.concatenate([tgt_a[[0, 2, 3]], tgt_b[[1]]])
    np.testing.assert_allclose(stats["pose_mean"], targets.mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(stats["pose_std"], targets.std(axis=0), rtol=1e-5)


class _Captured(Exception):
    """Raised from inside train() once the model holds its statistics: the test needs no training step."""


def _constant_frames(folder: Path, colours: np.ndarray) -> None:
    """Replace every colour frame of ``folder`` by one flat colour each (area resizing keeps it exactly)."""
    _, files = _frame_list(folder / "rgb.txt")
    for f, colour in zip(files, colours, strict=True):
        cv2.imwrite(str(folder / f), np.broadcast_to(colour[::-1], (480, 640, 3)).astype(np.uint8).copy())


def _scaled_groundtruth(src: Path, dst: Path, scale: float) -> None:
    """The ground truth with every position scaled about the first (other motion, other IMU, same stamps)."""
    gt = np.loadtxt(src, comments="#")
    gt[:, 1:4] = gt[0, 1:4] + scale * (gt[:, 1:4] - gt[0, 1:4])
    np.savetxt(dst, gt, fmt=["%.4f"] + ["%.6f"] * 7, header="timestamp tx ty tz qx qy qz qw")


def _make_sequence(tum: Path, folder: Path, cfg_imu, colours: np.ndarray, scale: float) -> None:
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(tum / DESK, folder)
    _constant_frames(folder, colours)
    _scaled_groundtruth(tum / DESK / "groundtruth.txt", folder / "groundtruth.txt", scale)
    write_sequence_imu(folder, cfg_imu)


def _expected_statistics(folders: list[Path], colours: list[np.ndarray], cfg) -> dict[str, np.ndarray]:
    """The statistics of the training sequences, from their files: the kept frames' colours, the ground truth's
    relative motions, the IMU windows of the pairs."""
    rgb = np.concatenate([c[PICKS_10HZ] for c in colours]).astype(np.float64)
    targets, imu = [], []
    n = round(cfg.imu.rate_hz / cfg.data.frame_rate_hz)
    for folder in folders:
        stamps = _frame_list(folder / "rgb.txt")[0][PICKS_10HZ]
        targets.append(_motion_vectors(_groundtruth_at(folder / "groundtruth.txt", stamps), np.arange(3)))
        samples = read_imu(folder / "imu.txt")
        imu += [imu_window(samples, stamps[i], stamps[i + 1], n) for i in range(3)]
    targets, imu = np.concatenate(targets), np.concatenate(imu).astype(np.float32).astype(np.float64)
    return {
        "rgb_mean": rgb.mean(axis=0),
        "imu_mean": imu.mean(axis=0),
        "imu_std": imu.std(axis=0),
        "pose_mean": targets.mean(axis=0),
        "pose_std": targets.std(axis=0),
    }


def _statistics_train_sets(monkeypatch, cfg) -> dict[str, np.ndarray]:
    """What train() puts into the model it is about to fit (stopped right after)."""
    import paper_repro.models as models
    from paper_repro.models.odometry import STATISTICS_NAMES, set_input_statistics
    from paper_repro.train import train

    real = set_input_statistics
    held: dict[str, np.ndarray] = {}

    def capture(model, **stats):
        real(model, **stats)
        for key, layer in (("rgb", "rgb"), ("imu", "imu"), ("pose", "pose")):
            held[f"{key}_mean"] = np.asarray(model.get_layer(STATISTICS_NAMES[layer]).mean)
            if key != "rgb":
                held[f"{key}_std"] = np.asarray(model.get_layer(STATISTICS_NAMES[layer]).std)
        raise _Captured

    monkeypatch.setattr(models, "set_input_statistics", capture)
    with pytest.raises(_Captured):
        train(cfg, "s", "fused", verbose=0)
    return held


def test_statistics_come_from_the_training_sequences_only(tum, tmp_path, monkeypatch):
    # Two training sequences, one validation and one test sequence: the real fr1/desk frames' stamps and depth,
    # each with flat colour frames of its own and its own motion (the ground truth scaled), hence its own IMU.
    root = tmp_path / "data"
    experiment = tmp_path / "leak.toml"
    experiment.write_text(
        f'base = "{SMOKE}"\n'
        f'[data]\nsource = "tum"\nroot = "{root}"\ncache_dir = "{tmp_path / "cache"}"\n'
        f'[train]\nwindow = 2\nbatch_size = 1\ncheckpoint = "last"\nruns_root = "{tmp_path / "runs"}"\n'
        '[splits.s]\ntrain = ["a", "b"]\nvalidation = ["v"]\ntest = ["t"]\n'
    )
    cfg = load_experiment(experiment)
    rng = np.random.default_rng(18)
    colours = {name: rng.integers(0, 256, (9, 3)) for name in ("a", "b", "v", "t")}
    scales = {"a": 1.0, "b": 0.5, "v": 3.0, "t": 4.0}
    for name in colours:
        _make_sequence(tum, root / name, cfg.imu, colours[name], scales[name])
    train_folders = [root / "a", root / "b"]

    held = _statistics_train_sets(monkeypatch, cfg)
    expected = _expected_statistics(train_folders, [colours["a"], colours["b"]], cfg)
    for key, value in expected.items():
        np.testing.assert_allclose(held[key], value, rtol=1e-4, atol=1e-6, err_msg=key)

    # Another test sequence (and validation sequence): the very same statistics.
    _make_sequence(tum, root / "t", cfg.imu, 255 - colours["t"], 6.0)
    _make_sequence(tum, root / "v", cfg.imu, rng.integers(0, 256, (9, 3)), 0.2)
    again = _statistics_train_sets(monkeypatch, cfg)
    for key in expected:
        np.testing.assert_array_equal(again[key], held[key], err_msg=key)

    # Another training sequence: every statistic moves, to the new training set's values.
    colours["b"] = 255 - colours["b"]
    _make_sequence(tum, root / "b", cfg.imu, colours["b"], 2.0)
    moved = _statistics_train_sets(monkeypatch, cfg)
    expected = _expected_statistics(train_folders, [colours["a"], colours["b"]], cfg)
    for key, value in expected.items():
        np.testing.assert_allclose(moved[key], value, rtol=1e-4, atol=1e-6, err_msg=key)
        assert not np.allclose(moved[key], held[key], rtol=1e-3), key


@pytest.mark.parametrize("rotation", ["rotvec", "euler"])
def test_a_frame_step_pairs_frames_i_and_i_plus_step_with_their_motion(desk, tmp_path, rotation):
    cfg = _cfg(tmp_path, "data.image_height=480", "data.image_width=640", f'train.rotation="{rotation}"')
    s = data.load_sequence_samples(desk, cfg)
    cache = data.build_frame_cache(s, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
    rgb = [_raw_rgb(desk / f) for f in s.rgb_files]
    units = [_raw_depth_units(desk / f) for f in s.depth_files]
    source = data.WindowSource([s], [cache], 1, ("rgb", "depth"), rotation)
    expected = _motion_vectors(s.frame_poses[[0, 2]], np.arange(1), rotation)  # frame 0 to frame 2
    for start in (0, 1):
        assert source.can_step(0, start, 1, 2)
        w = source.window_arrays(0, start, 1, step=2)
        np.testing.assert_array_equal(w["rgb"][0, ..., :3], rgb[start])
        np.testing.assert_array_equal(w["rgb"][0, ..., 3:], rgb[start + 2])
        np.testing.assert_allclose(w["depth"][0, ..., 1], units[start + 2] / 5000.0, rtol=1e-6, atol=0)
        if start == 0:
            np.testing.assert_allclose(w["pose"][0], expected[0], atol=1e-5)
    # step 1 is the plain window; no room past the last pair
    np.testing.assert_array_equal(source.window_arrays(0, 1, 1, step=1)["rgb"], source.window_arrays(0, 1, 1)["rgb"])
    assert not source.can_step(0, 2, 1, 2) and not source.can_step(0, 0, 2, 2)
    with pytest.raises(ValueError, match="no 2 consecutive pairs"):
        source.window_arrays(0, 2, 1, step=2)


def test_a_frame_steps_imu_is_its_spans_samples_condensed(desk, tmp_path):
    cfg = _cfg(tmp_path, "data.image_height=480", "data.image_width=640")
    s = data.load_sequence_samples(desk, cfg)
    source = data.WindowSource([s], [None], 1, ("imu",))
    n = s.pair_imu.shape[1]
    w = source.window_arrays(0, 0, 1, step=2)["imu"]
    span = np.concatenate([s.pair_imu[0], s.pair_imu[1]])  # frame 0 to frame 2, in time order
    assert w.shape == (1, n, 6) and w.dtype == np.float32
    np.testing.assert_allclose(w[0, :, :3], 0.5 * (span[0::2, :3] + span[1::2, :3]), rtol=1e-6)
    np.testing.assert_allclose(w[0, :, 3:], span[0::2, 3:] + span[1::2, 3:], rtol=1e-6)
    # the summed rate x sample period is the span's rotation, as the step-1 samples' is each step's
    np.testing.assert_allclose(w[0, :, 3:].sum(axis=0), s.pair_imu[:2, :, 3:].sum(axis=(0, 1)), rtol=1e-5)
    # gravity keeps its size: the condensed accelerometer's mean is the span's
    np.testing.assert_allclose(w[0, :, :3].mean(axis=0), span[:, :3].mean(axis=0), rtol=1e-5)
    np.testing.assert_array_equal(source.window_arrays(0, 0, 1, step=1)["imu"], s.pair_imu[:1])
    # a pair without its IMU samples is no place for a step
    holed = s.pair_imu.copy()
    holed[1, 0, 0] = np.nan
    s = dataclasses.replace(s, pair_imu=holed)
    assert not data.WindowSource([s], [None], 1, ("imu",)).can_step(0, 0, 1, 2)
    assert data.WindowSource([s], [None], 1, ("rgb",)).can_step(0, 0, 1, 2)
