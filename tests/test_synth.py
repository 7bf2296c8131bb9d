"""Synthetic TUM-format sequences: layout, exact geometry, odometry usability, determinism, errors.

Spans are a fraction of a second (a handful of frames) so that the whole file runs in seconds.
"""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from paper_repro.baselines.opencv_rgbd import RGBDOdometry, estimate_relative_pose
from paper_repro.cli import main
from paper_repro.config import load_experiment
from paper_repro.geometry import interpolate_poses, invert, rotation_angle_rad
from paper_repro.synth import (
    SynthError,
    load_texture_photos,
    plan_frames,
    scene_for,
    synthesize_sequence,
)
from paper_repro.synth import frames as synth_frames
from paper_repro.synth.layout import point_box_distance
from paper_repro.synth.render import render_depth, render_inverse_depth, render_rgb
from paper_repro.synth.scene import distance_to_scene
from paper_repro.synth.sensor import sensor_depth
from paper_repro.tum.associate import associate
from paper_repro.tum.files import read_frame_list, read_groundtruth
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.sequences import CAMERAS
from paper_repro.tum.trajectories import TrajectoryLookup

from .conftest import REPO

FR1_DESK_GT = "fr1_desk_first9/groundtruth.txt"


@pytest.fixture(scope="module")
def config():
    return load_experiment(REPO / "experiments" / "base.toml").synth


@pytest.fixture(scope="module")
def photos(tum):
    return load_texture_photos(tum)


@pytest.fixture(scope="module")
def short_sequence(tmp_path_factory, tum, config, photos):
    """Nine frames (0.3 s at 30 Hz) along fr1/desk, rendered in one worker."""
    out = tmp_path_factory.mktemp("synth") / "seq"
    cfg = dataclasses.replace(config, workers=1)
    result = synthesize_sequence(tum / FR1_DESK_GT, out, "fr1", cfg, photos, start_s=4.0, duration_s=0.3, seed=3)
    assert not result.reused and result.n_frames == 9
    return out


@pytest.fixture(scope="module")
def desk_span(tum):
    """Ground truth of fr1/desk between 4 and 6 s: the camera path of the scene tests."""
    trajectory = read_groundtruth(tum / FR1_DESK_GT)
    t = trajectory.timestamps_s - trajectory.timestamps_s[0]
    return trajectory.slice((t >= 4.0) & (t <= 6.0))


@pytest.fixture(scope="module")
def desk_scene(desk_span, config, photos):
    return scene_for(desk_span, "fr1", config, photos.images, seed=3)


def _back_project(depth_m: np.ndarray, pose: np.ndarray, camera, stride: int = 1) -> np.ndarray:
    ys, xs = np.mgrid[0 : camera.height : stride, 0 : camera.width : stride]
    z = depth_m[ys, xs].astype(np.float64)
    points = np.stack([(xs - camera.cx) / camera.fx * z, (ys - camera.cy) / camera.fy * z, z], axis=-1).reshape(-1, 3)
    return points @ pose[:3, :3].T + pose[:3, 3]


# --------------------------------------------------------------------------------------------------------
# The folder is a TUM sequence


def test_output_loads_with_the_tum_readers_and_associates(short_sequence, tum):
    rgb_list = read_frame_list(short_sequence / "rgb.txt")
    depth_list = read_frame_list(short_sequence / "depth.txt")
    groundtruth = read_groundtruth(short_sequence / "groundtruth.txt")
    assert len(rgb_list) == len(depth_list) == 9

    pairs = associate(rgb_list.timestamps_s, depth_list.timestamps_s, max_difference_s=0.02)
    assert pairs.tolist() == [[i, i] for i in range(9)]  # every colour frame has its own depth frame
    offsets = depth_list.timestamps_s - rgb_list.timestamps_s
    assert np.all((offsets > 0.002) & (offsets < 0.02))
    assert groundtruth.timestamps_s[0] <= rgb_list.timestamps_s[0]
    assert groundtruth.timestamps_s[-1] >= depth_list.timestamps_s[-1]

    for name in (*rgb_list.files, *depth_list.files):
        assert (short_sequence / name).is_file()
    rgb = load_rgb(short_sequence / rgb_list.files[0])
    depth = load_depth(short_sequence / depth_list.files[0])
    raw = cv2.imread(str(short_sequence / depth_list.files[0]), cv2.IMREAD_UNCHANGED)
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert raw.shape == (480, 640) and raw.dtype == np.uint16
    measured = depth[depth > 0]
    assert 0.5 < (depth > 0).mean() < 1.0  # holes exist, but most pixels measure
    assert measured.min() >= 0.5 and measured.max() <= 5.1
    assert rgb.std() > 20  # textured, not flat

    # groundtruth.txt holds the source's own rows, verbatim.
    source_rows = {line for line in (tum / FR1_DESK_GT).read_text().splitlines() if not line.startswith("#")}
    rows = [line for line in (short_sequence / "groundtruth.txt").read_text().splitlines() if not line.startswith("#")]
    assert rows and set(rows) <= source_rows

    meta = json.loads((short_sequence / "synth.json").read_text())
    fr1 = CAMERAS["fr1"]
    assert [meta["camera"][k] for k in ("fx", "fy", "cx", "cy")] == [fr1.fx, fr1.fy, fr1.cx, fr1.cy]
    assert meta["camera"]["distortion"] == [0.0] * 5
    assert meta["parameters"]["seed"] == 3 and meta["n_frames"] == 9
    assert meta["scene"]["furniture"]
    assert not list(short_sequence.parent.glob(".*partial"))


def test_each_frame_is_rendered_at_its_own_stamp(desk_span, config):
    plan = plan_frames(
        desk_span,
        start_s=0.0,
        duration_s=1.0,
        rate_hz=30.0,
        sensor=config.sensor,
        max_gap_s=0.03,
        rng=np.random.default_rng(0),
    )
    expected = interpolate_poses(plan.depth_stamps_s, desk_span.timestamps_s, desk_span.poses)
    np.testing.assert_allclose(plan.depth_poses, expected)
    assert not np.allclose(plan.depth_poses, plan.rgb_poses)  # a few ms apart: the camera moved
    steps = np.diff(plan.rgb_stamps_s)
    assert np.all(np.abs(steps - 1 / 30) < 0.0021)


# --------------------------------------------------------------------------------------------------------
# Exact geometry


def test_noise_free_depth_lands_on_the_scene_surfaces(desk_scene, desk_span):
    camera = CAMERAS["fr1"]
    distances, depths = [], []
    for pose in desk_span.poses[::80]:
        depth = render_depth(desk_scene, camera, pose)
        distances.append(distance_to_scene(desk_scene, _back_project(depth, pose, camera, stride=3)))
        depths.append(depth.ravel())
    distances = np.concatenate(distances)
    assert distances.max() < 1e-3  # metres
    depths = np.concatenate(depths)
    assert np.percentile(depths, 1) > 0.5 and np.percentile(depths, 99) < 5.0  # Kinect's range


def test_a_point_seen_in_two_frames_reprojects_within_half_a_pixel(desk_scene, desk_span):
    camera = CAMERAS["fr1"]
    pose_a, pose_b = desk_span.poses[0], desk_span.poses[10]  # 0.1 s apart
    inv_a, ids_a = render_inverse_depth(desk_scene, camera, pose_a)
    inv_b, ids_b = render_inverse_depth(desk_scene, camera, pose_b)
    k = camera.matrix

    ys, xs = np.mgrid[4 : camera.height - 4 : 5, 4 : camera.width - 4 : 5]
    p = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
    world = _back_project(1.0 / inv_a, pose_a, camera, stride=1).reshape(camera.height, camera.width, 3)[ys, xs]
    in_b = (world.reshape(-1, 3) - pose_b[:3, 3]) @ pose_b[:3, :3]
    q = (in_b @ k.T)[:, :2] / in_b[:, 2:]
    x0, y0 = np.floor(q[:, 0]).astype(int), np.floor(q[:, 1]).astype(int)
    ok = (in_b[:, 2] > 0) & (x0 >= 1) & (y0 >= 1) & (x0 < camera.width - 2) & (y0 < camera.height - 2)
    p, q, in_b, x0, y0 = p[ok], q[ok], in_b[ok], x0[ok], y0[ok]
    face = ids_a[p[:, 1].astype(int), p[:, 0].astype(int)]
    same_face = np.all([ids_b[y0 + dy, x0 + dx] == face for dy in (0, 1) for dx in (0, 1)], axis=0)
    # Inverse depth is affine in the pixel on a plane, so bilinear interpolation of it is exact.
    sampled = cv2.remap(inv_b, q[:, :1].astype(np.float32), q[:, 1:].astype(np.float32), cv2.INTER_LINEAR)[:, 0]
    visible = same_face & (np.abs(sampled * in_b[:, 2] - 1.0) < 1e-3)
    assert visible.sum() > 2000

    q, sampled, p = q[visible], sampled[visible], p[visible]
    rays = np.hstack([q, np.ones((len(q), 1))]) @ np.linalg.inv(k).T
    back = (rays / sampled[:, None].astype(np.float64)) @ pose_b[:3, :3].T + pose_b[:3, 3]
    in_a = (back - pose_a[:3, 3]) @ pose_a[:3, :3]
    p_again = (in_a @ k.T)[:, :2] / in_a[:, 2:]
    assert np.abs(p_again - p).max() < 0.5  # pixels

    # The texture moves with the surface: the colour at p in A matches the colour at q in B, and does not
    # match one a few pixels off.
    rgb_a = render_rgb(desk_scene, camera, pose_a)
    rgb_b = render_rgb(desk_scene, camera, pose_b)
    gray_a = cv2.cvtColor(rgb_a, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gray_b = cv2.cvtColor(rgb_b, cv2.COLOR_RGB2GRAY).astype(np.float32)

    def sample(image, points):
        return cv2.remap(image, points[:, :1].astype(np.float32), points[:, 1:].astype(np.float32), cv2.INTER_LINEAR)[
            :, 0
        ]

    colour_a = gray_a[p[:, 1].astype(int), p[:, 0].astype(int)]
    matched = np.median(np.abs(sample(gray_b, q) - colour_a))
    shifted = np.median(np.abs(sample(gray_b, q + [3.0, 2.0]) - colour_a))
    assert matched < 4.0 and shifted > 2 * matched


# --------------------------------------------------------------------------------------------------------
# Sensor model


def test_depth_noise_grows_with_depth_squared_and_discontinuities_leave_holes(config):
    sensor = dataclasses.replace(config.sensor, edge_dropout_prob=0.0)
    inv_depth = np.full((200, 200), 1.0, np.float32)  # 1 m on the left, 3 m on the right
    inv_depth[:, 100:] = 1 / 3.0
    inv_depth[:, :10] = 1 / 0.3  # too close for the Kinect
    inv_depth[:, 190:] = 1 / 6.0  # too far
    measured = sensor_depth(inv_depth, np.random.default_rng(0), sensor)
    assert np.all(measured[:, :10] == 0) and np.all(measured[:, 190:] == 0)
    assert np.all(measured[:, 99:101] == 0)  # the 1 m / 3 m discontinuity
    near, far = measured[:, 20:90], measured[:, 110:180]
    assert np.all(near > 0) and np.all(far > 0)
    ratio = (far - 3.0).std() / (near - 1.0).std()
    assert 5 < ratio < 15  # ~ (3 m / 1 m)^2
    assert abs(np.median(near) - 1.0) < 0.003 and abs(np.median(far) - 3.0) < 0.03


# --------------------------------------------------------------------------------------------------------
# Usable for odometry: OpenCV dense RGB-D odometry recovers the motion on synthetic and on real frames


def _odometry_errors(folder, camera):
    rgb_list = read_frame_list(folder / "rgb.txt")
    depth_list = read_frame_list(folder / "depth.txt")
    groundtruth = read_groundtruth(folder / "groundtruth.txt")
    pairs = associate(rgb_list.timestamps_s, depth_list.timestamps_s, max_difference_s=0.02)
    odometry = RGBDOdometry(camera)
    frames = [
        odometry.prepare(load_rgb(folder / rgb_list.files[i]), load_depth(folder / depth_list.files[j]))
        for i, j in pairs
    ]
    poses = interpolate_poses(rgb_list.timestamps_s[pairs[:, 0]], groundtruth.timestamps_s, groundtruth.poses)
    translation, rotation = [], []
    for k in range(len(frames) - 1):
        error = invert(invert(poses[k]) @ poses[k + 1])[0] @ odometry.relative_pose(frames[k], frames[k + 1])
        translation.append(np.linalg.norm(error[:3, 3]))
        rotation.append(np.degrees(rotation_angle_rad(error)[0]))
    return np.median(translation), np.median(rotation)


def test_opencv_odometry_recovers_the_motion_on_synthetic_frames(short_sequence):
    translation_m, rotation_deg = _odometry_errors(short_sequence, CAMERAS["fr1"])
    assert translation_m < 0.01 and rotation_deg < 0.5


def test_opencv_odometry_recovers_the_motion_on_real_fr1_desk_frames(tum):
    translation_m, rotation_deg = _odometry_errors(tum / "fr1_desk_first9", CAMERAS["fr1"])
    assert translation_m < 0.01 and rotation_deg < 0.5


def _motion_error(expected: np.ndarray, estimate: np.ndarray) -> tuple[float, float]:
    """(metres, degrees) between two relative poses."""
    error = invert(expected)[0] @ estimate
    return float(np.linalg.norm(error[:3, 3])), float(np.degrees(rotation_angle_rad(error)[0]))


@pytest.mark.parametrize("where", ["synthetic", "real"])
def test_odometry_wrapper_returns_the_kits_relative_pose_convention(short_sequence, tum, where):
    # One-sided: the estimate from frame a to frame b is the ground truth's T_a^-1 T_b, and not its inverse
    # (which the camera's 2-4 cm and 2-4 degrees between the frames put far away). Swapping the frames gives the
    # inverse motion, again against the ground truth.
    folder = short_sequence if where == "synthetic" else tum / "fr1_desk_first9"
    rgb_list = read_frame_list(folder / "rgb.txt")
    depth_list = read_frame_list(folder / "depth.txt")
    groundtruth = read_groundtruth(folder / "groundtruth.txt")
    pairs = associate(rgb_list.timestamps_s, depth_list.timestamps_s)
    for a, b in ((0, 2), (3, 6)):
        (ia, ja), (ib, jb) = pairs[a], pairs[b]
        frames = [
            (load_rgb(folder / rgb_list.files[i]), load_depth(folder / depth_list.files[j]))
            for i, j in ((ia, ja), (ib, jb))
        ]
        poses = interpolate_poses(rgb_list.timestamps_s[[ia, ib]], groundtruth.timestamps_s, groundtruth.poses)
        motion = (invert(poses[:1]) @ poses[1:])[0]
        assert np.linalg.norm(motion[:3, 3]) > 0.015 and np.degrees(rotation_angle_rad(motion)[0]) > 1.5
        forward = estimate_relative_pose(*frames[0], *frames[1], CAMERAS["fr1"])
        backward = estimate_relative_pose(*frames[1], *frames[0], CAMERAS["fr1"])
        for estimate, truth in ((forward, motion), (backward, invert(motion)[0])):
            translation_m, rotation_deg = _motion_error(truth, estimate)
            assert translation_m < 0.012 and rotation_deg < 1.0, (where, a, b, translation_m, rotation_deg)
            translation_m, rotation_deg = _motion_error(invert(truth)[0], estimate)
            assert translation_m > 0.03 and rotation_deg > 3.0, (where, a, b, translation_m, rotation_deg)


# --------------------------------------------------------------------------------------------------------
# Determinism and the room


def test_same_seed_same_bytes_whatever_the_workers(tmp_path, tum, config, photos):
    outputs = []
    for name, workers in (("a", 1), ("b", 2)):
        cfg = dataclasses.replace(config, workers=workers)
        synthesize_sequence(tum / FR1_DESK_GT, tmp_path / name, "fr1", cfg, photos, start_s=8.0, duration_s=0.1, seed=5)
        files = sorted(p.relative_to(tmp_path / name) for p in (tmp_path / name).rglob("*") if p.is_file())
        outputs.append({f: (tmp_path / name / f).read_bytes() for f in files})
    assert outputs[0].keys() == outputs[1].keys() and len(outputs[0]) == 3 + 3 + 4
    assert outputs[0] == outputs[1]


def test_a_different_seed_makes_a_different_room(desk_span, desk_scene, config, photos):
    other = scene_for(desk_span, "fr1", config, photos.images, seed=4)
    assert other.describe() != desk_scene.describe()
    camera = CAMERAS["fr1"]
    a = render_rgb(desk_scene, camera, desk_span.poses[0])
    b = render_rgb(other, camera, desk_span.poses[0])
    assert np.abs(a.astype(int) - b).mean() > 20


def test_furniture_stands_clear_of_the_camera_path_inside_the_room(tum, config, photos):
    trajectory = read_groundtruth(tum / "fr2_desk/groundtruth.txt")
    t = trajectory.timestamps_s - trajectory.timestamps_s[0]
    span = trajectory.slice((t >= 50.0) & (t <= 52.0))
    scene = scene_for(span, "fr2", config, photos.images, seed=1)
    positions = span.positions_xyz_m
    assert len(scene.pieces) >= 4
    for box in scene.boxes:
        assert point_box_distance(positions, box.min_xyz_m, box.max_xyz_m).min() >= config.scene.clearance_m
        assert np.all(box.min_xyz_m >= scene.room_min_xyz_m - 1e-9) and np.all(box.max_xyz_m <= scene.room_max_xyz_m)
    margin = config.scene.room_margin_m[0]
    assert np.all(positions[:, :2] - scene.room_min_xyz_m[:2] >= margin - 1e-9)
    assert np.all(scene.room_max_xyz_m[:2] - positions[:, :2] >= margin - 1e-9)


# --------------------------------------------------------------------------------------------------------
# Existing output, bad spans, the command line


def test_existing_output_is_reused_refused_or_replaced(short_sequence, tum, config, photos):
    cfg = dataclasses.replace(config, workers=1)
    before = (short_sequence / "rgb.txt").stat().st_mtime_ns
    again = synthesize_sequence(
        tum / FR1_DESK_GT, short_sequence, "fr1", cfg, photos, start_s=4.0, duration_s=0.3, seed=3
    )
    assert again.reused and again.n_frames == 9
    assert (short_sequence / "rgb.txt").stat().st_mtime_ns == before
    with pytest.raises(SynthError, match="already exists and was made with other parameters; pass --force"):
        synthesize_sequence(tum / FR1_DESK_GT, short_sequence, "fr1", cfg, photos, start_s=4.0, duration_s=0.3, seed=4)


def test_force_replaces_and_a_failed_run_leaves_nothing(tmp_path, tum, config, photos, monkeypatch):
    cfg = dataclasses.replace(config, workers=1)
    out = tmp_path / "seq"
    out.mkdir()
    (out / "notes.txt").write_text("not a sequence")
    for force in (False, True):  # not the kit's: refused, --force or not
        with pytest.raises(SynthError, match="is not a synthetic sequence"):
            synthesize_sequence(tum / FR1_DESK_GT, out, "fr1", cfg, photos, start_s=4.0, duration_s=0.1, force=force)
    assert (out / "notes.txt").read_text() == "not a sequence"
    (out / "notes.txt").unlink()
    synthesize_sequence(tum / FR1_DESK_GT, tmp_path / "made", "fr1", cfg, photos, start_s=4.0, duration_s=0.1)
    out.rmdir()
    (tmp_path / "made").rename(out)

    def broken(job, index):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(synth_frames, "render_frame_pngs", broken)
    with pytest.raises(RuntimeError, match="interrupted"):
        synthesize_sequence(tum / FR1_DESK_GT, tmp_path / "new", "fr1", cfg, photos, start_s=4.0, duration_s=0.1)
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]  # no half-written folder left behind
    monkeypatch.undo()

    result = synthesize_sequence(
        tum / FR1_DESK_GT, out, "fr1", cfg, photos, start_s=4.0, duration_s=0.1, seed=9, force=True
    )
    assert not result.reused and (out / "synth.json").is_file() and '"seed": 9' in (out / "synth.json").read_text()


@pytest.mark.parametrize(
    ("trajectory", "start_s", "duration_s", "message"),
    [
        ("fr1_xyz/groundtruth.txt", 9.0, 2.0, r"0\.110 s gap .* expected gaps of at most 0\.03 s"),
        ("fr1_xyz/groundtruth.txt", 29.0, 5.0, "does not fit the trajectory, which spans 30.09 s"),
        ("fr1_xyz/groundtruth.txt", 40.0, 1.0, "outside the trajectory"),
    ],
)
def test_bad_spans_are_clear_errors(tmp_path, tum, config, photos, trajectory, start_s, duration_s, message):
    with pytest.raises(SynthError, match=message) as info:
        synthesize_sequence(
            tum / trajectory, tmp_path / "x", "fr1", config, photos, start_s=start_s, duration_s=duration_s
        )
    assert "groundtruth.txt" in str(info.value)
    assert not (tmp_path / "x").exists()


def test_the_embedded_default_lists_gap_free_spans_of_real_trajectories(config):
    by_name = {s.name: s for s in config.sequences}
    assert {n for n, s in by_name.items() if s.role == "train"} == {"synth_fr1_xyz", "synth_fr1_floor", "synth_fr2_xyz"}
    assert {n for n, s in by_name.items() if s.role == "test"} == {"synth_fr2_desk", "synth_fr1_desk"}
    lookup = TrajectoryLookup([])  # the kit's own copies: no ../shared needed
    for entry in config.sequences:
        trajectory = read_groundtruth(lookup.resolve(entry.trajectory).path)
        plan = plan_frames(
            trajectory,
            start_s=entry.start_s,
            duration_s=entry.duration_s,
            rate_hz=config.rate_hz,
            sensor=config.sensor,
            max_gap_s=0.021,  # stricter than synth.max_gap_s: every frame has a ground-truth row within 0.01 s
            rng=np.random.default_rng(0),
            source=entry.trajectory,
        )
        assert len(plan) >= 14 * config.rate_hz
        assert entry.camera == ("fr1" if "fr1" in entry.name else "fr2")
        path = np.linalg.norm(np.diff(plan.rgb_poses[:, :3, 3], axis=0), axis=1).sum()
        assert path > 1.0  # metres: the camera moves


def test_cli_renders_one_sequence_and_an_experiment(tmp_path, tum, capsys):
    gt = tum / FR1_DESK_GT
    args = ["synth", "--trajectory", str(gt), "--out", str(tmp_path / "one"), "--camera", "fr1"]
    args += ["--start", "6", "--duration", "0.1", "--seed", "2", "--set", "synth.workers=1"]
    args += ["--set", f"synth.textures={tum.as_posix()}"]
    assert main(args) == 0
    assert "frames/s" in capsys.readouterr().out
    assert len(read_frame_list(tmp_path / "one" / "rgb.txt")) == 3
    assert main(args) == 0
    assert "up to date" in capsys.readouterr().out

    base = (REPO / "experiments" / "base.toml").as_posix()
    profile = tmp_path / "tiny.toml"
    profile.write_text(
        f'base = "{base}"\n[synth]\nroot = "{(tmp_path / "root").as_posix()}"\nworkers = 1\n'
        f'textures = "{tum.as_posix()}"\n'
        f'[[synth.sequences]]\nname = "tiny"\ntrajectory = "{gt.as_posix()}"\ncamera = "fr1"\n'
        'start_s = 7.0\nduration_s = 0.1\nrole = "test"\n'
    )
    assert main(["synth", "--experiment", str(profile)]) == 0
    assert "tiny: 3 frames" in capsys.readouterr().out
    assert (tmp_path / "root" / "tiny" / "synth.json").is_file()

    assert main(["synth", "--trajectory", str(gt), "--out", str(tmp_path / "two")]) == 2
    assert "needs --trajectory, --out and --camera" in capsys.readouterr().err


def test_bad_inputs_give_one_line_errors(tmp_path, tum, config, photos, capsys):
    bad = tmp_path / "groundtruth.txt"
    bad.write_text("# ground truth\n1.0 0 0 0 0 0 0 1\n1.1 0 0 zero 0 0 0 1\n")
    assert main(["synth", "--trajectory", str(bad), "--out", str(tmp_path / "out"), "--camera", "fr1"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:3: column 4 is 'zero', expected a number" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
    with pytest.raises(SynthError, match="unknown camera 'kinect2'; expected one of: fr1, fr2, fr3"):
        synthesize_sequence(tum / FR1_DESK_GT, tmp_path / "x", "kinect2", config, photos)
    no_photos = type(photos)((), ())
    with pytest.raises(SynthError, match=r"no texture photos: expected TUM colour frames at .*\*/rgb/\*\.png"):
        synthesize_sequence(tum / FR1_DESK_GT, tmp_path / "x", "fr1", config, no_photos)
