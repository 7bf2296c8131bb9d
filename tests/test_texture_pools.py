"""Texture pools: resolution, disjointness (by id, scene and pixels), no test-sequence frame, rendering per pool.

The pools' own images come with scikit-image, so most tests need no ../shared; those reading TUM frames skip
without it. Rooms are drawn around a generated motion at a coarse texel, so each scene builds in well under a second.
"""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from paper_repro.cli import main
from paper_repro.config import MotionConfig, load_experiment
from paper_repro.config.dump import RESOLVED_MARK
from paper_repro.errors import ConfigError
from paper_repro.motion import motion_trajectory
from paper_repro.report.check import CheckFailed, check_pools
from paper_repro.synth import SynthError, scene_for, synthesize_sequence
from paper_repro.synth.render import render_rgb
from paper_repro.texture_pools import (
    POOL_ROLES,
    SKIMAGE_IMAGES,
    TexturePoolError,
    check_texture_pools,
    load_texture_pool,
    load_texture_pools,
    pixels_sha256,
    skimage_data_dir,
)
from paper_repro.tum.files import read_groundtruth, write_trajectory
from paper_repro.tum.sequences import CAMERAS

from .conftest import REPO

BASE = REPO / "experiments" / "base.toml"


def _profile(tmp_path, body: str, name: str = "pools.toml"):
    """A profile inheriting base.toml with ``body`` appended; returns its path."""
    path = tmp_path / name
    path.write_text(f'base = "{BASE.as_posix()}"\n{body}')
    return path


@pytest.fixture(scope="module")
def synth():
    return load_experiment(BASE).synth


@pytest.fixture(scope="module")
def pools(synth):
    return load_texture_pools(synth)


@pytest.fixture(scope="module")
def motion_gt(tmp_path_factory):
    """A 2 s generated hand-held trajectory (no ../shared needed)."""
    motion = MotionConfig("pool_test", "handheld", 2.0, 0.3, 20.0, 7)
    return write_trajectory(tmp_path_factory.mktemp("motion") / "groundtruth.txt", motion_trajectory(motion))


# --------------------------------------------------------------------------------------------------------
# Resolution


def test_every_catalogue_image_is_bundled_with_scikit_image():
    folder = skimage_data_dir()
    missing = [name for name, entry in SKIMAGE_IMAGES.items() if not (folder / entry.file).is_file()]
    assert not missing, f"not in {folder}: {missing}"


def test_the_default_pools_resolve_to_disjoint_colour_images_without_tum_frames(synth, pools):
    assert set(pools) == set(POOL_ROLES)
    for role, pool in pools.items():
        assert pool.pool == role and pool.names == getattr(synth.texture_pools, role)
        assert len(pool.images) == len(pool.names) == len(pool.pixels_sha256) >= 4
        assert all(n.startswith("skimage:") for n in pool.names)  # no TUM frame: nothing read from ../shared
        for image in pool.images:
            assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
            # grayscale sources are colourised: no image is grey
            assert (image.max(axis=2).astype(int) - image.min(axis=2)).mean() > 4
    ids = [n for p in pools.values() for n in p.names]
    hashes = [h for p in pools.values() for h in p.pixels_sha256]
    assert len(set(ids)) == len(ids) and len(set(hashes)) == len(hashes)


def test_resolution_is_deterministic(synth, pools):
    again = load_texture_pool(synth, "test")
    assert again.names == pools["test"].names and again.pixels_sha256 == pools["test"].pixels_sha256
    assert all(np.array_equal(a, b) for a, b in zip(again.images, pools["test"].images, strict=True))
    assert again.describe()["images"][0] == {"id": again.names[0], "pixels_sha256": again.pixels_sha256[0]}


def test_an_unknown_pool_name_is_refused(synth):
    with pytest.raises(TexturePoolError, match="unknown texture pool 'training'"):
        load_texture_pool(synth, "training")


# --------------------------------------------------------------------------------------------------------
# Malformed pools: clear errors at load, naming the key and the file:line


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('train = ["skimage:nosuch"]', r"texture_pools.train\[0\]: unknown image id 'skimage:nosuch'.*pools.toml:3"),
        ('train = ["astronaut"]', r"train\[0\]: 'astronaut' is not an image id; expected 'skimage:NAME'"),
        ('train = ["web:https://x/y.png"]', r"is not an image id"),
        ('train = ["tum:../../etc/*.png"]', r"may not leave it"),
        ('train = "skimage:astronaut"', r"synth.texture_pools.train must be an array"),
        ("train = [3]", r"synth.texture_pools.train\[0\] must be a string"),
        ('training = ["skimage:astronaut"]', r"unknown key synth.texture_pools.'training'"),
        ('train = ["skimage:brick", "skimage:brick"]', r"'skimage:brick' is listed twice in pool train"),
        (
            'validation = ["skimage:astronaut"]',
            r"validation\[0\]: image 'skimage:astronaut' is in two texture pools, train and validation "
            r"\(.*pools.toml:3\)",
        ),
        (
            'train = ["skimage:motorcycle_left"]\ntest = ["skimage:motorcycle_right"]',
            r"'skimage:motorcycle_right' \(pool test\) and 'skimage:motorcycle_left' \(pool train\) show one scene"
            r".*pools.toml:4",
        ),
    ],
)
def test_malformed_pools_are_clear_errors(tmp_path, body, message):
    path = _profile(tmp_path, f"[synth.texture_pools]\n{body}\n")
    with pytest.raises(ConfigError, match=message) as info:
        load_experiment(path)
    assert str(info.value).startswith(str(path))


def test_a_missing_pool_key_is_named(tmp_path):
    # A config without base: every key must be there. Written from base.toml with the test pool removed.
    text = BASE.read_text()
    start = text.index("\ntest = [", text.index("\n[synth.texture_pools]")) + 1
    path = tmp_path / "nobase.toml"
    path.write_text(text[:start] + text[text.index("\n", start) + 1 :])
    with pytest.raises(ConfigError, match=r"missing key 'synth.texture_pools.test'"):
        load_experiment(path)


def test_a_config_written_before_the_pools_loads_and_check_refuses_it(tmp_path):
    # results/*/config.toml of earlier runs have no [synth.texture_pools]: every room took every TUM frame. (A
    # profile without it is refused: only a resolved config, with the header the kit writes, loads so.)
    text = BASE.read_text()
    start = text.index("\n[synth.texture_pools]")
    path = tmp_path / "old.toml"
    path.write_text(f"{RESOLVED_MARK}'old'\n" + text[:start] + text[text.index("\n[synth.sensor]", start) :])
    cfg = load_experiment(path, ['data.source="synthetic"'])
    assert cfg.synth.texture_pools.train == ("tum:*/rgb/*.png",)
    with pytest.raises((CheckFailed, ConfigError), match="in two texture pools"):
        check_pools(cfg)


# --------------------------------------------------------------------------------------------------------
# The check: disjoint by id and by pixels, no frame of a test sequence


def test_the_default_pools_pass_the_check_in_every_profile():
    for name in ("base", "demo", "smoke", "study"):
        summary = check_texture_pools(load_experiment(REPO / "experiments" / f"{name}.toml"))
        assert "disjoint" in summary


def test_two_pools_holding_the_same_pixels_are_refused(tmp_path):
    copy = tmp_path / "my_photo.png"
    shutil.copyfile(skimage_data_dir() / SKIMAGE_IMAGES["astronaut"].file, copy)  # other name, same pixels
    path = _profile(tmp_path, f'[synth.texture_pools]\ntest = ["file:{copy.as_posix()}"]\n')
    cfg = load_experiment(path, ['data.source="synthetic"'])  # ids differ: the config loads
    message = r"texture pools train and test share an image: 'skimage:astronaut' and 'file:.*my_photo.png'"
    with pytest.raises(TexturePoolError, match=message):
        check_texture_pools(cfg)
    with pytest.raises(TexturePoolError, match=message):
        load_texture_pools(cfg.synth)  # rendering an experiment refuses it too
    with pytest.raises(CheckFailed, match=message):
        check_pools(cfg)


def test_a_frame_of_a_tum_test_sequence_is_refused(tmp_path, tum):
    # By its stamp: fr2/desk is a test sequence of the paper (and of the demo and the study).
    for profile in ("demo", "study", "smoke"):
        cfg = load_experiment(
            REPO / "experiments" / f"{profile}.toml",
            [f'synth.textures="{tum.as_posix()}"', 'synth.texture_pools.train=["tum:fr2_desk/rgb/*.png"]'],
        )
        with pytest.raises(CheckFailed, match=r"texture pool train holds 'tum:fr2_desk/rgb/1311868164.363181.png'"):
            check_pools(cfg)
    # The demo tests on fr1/desk too: its frames are refused there, not in the study (fr1/desk tests nothing there).
    opt_in = [f'synth.textures="{tum.as_posix()}"', 'synth.texture_pools.train=["tum:fr1_desk_first9/rgb/*.png"]']
    with pytest.raises(CheckFailed, match="a frame of test sequence synth_fr1_desk"):
        check_pools(load_experiment(REPO / "experiments" / "demo.toml", opt_in))
    assert "disjoint" in check_texture_pools(load_experiment(REPO / "experiments" / "study.toml", opt_in))


def test_a_renamed_copy_of_a_test_frame_is_refused_by_its_pixels(tmp_path, tum):
    copy = tmp_path / "office.png"
    shutil.copyfile(tum / "fr2_desk" / "rgb" / "1311868164.363181.png", copy)
    cfg = load_experiment(
        REPO / "experiments" / "demo.toml",
        [f'synth.textures="{tum.as_posix()}"', f'synth.texture_pools.validation=["file:{copy.as_posix()}"]'],
    )
    with pytest.raises(
        CheckFailed, match=r"texture pool validation holds 'file:.*office.png'.*pixels are those of test"
    ):
        check_pools(cfg)


def test_a_frame_stamped_inside_a_paper_test_recording_is_refused_without_its_ground_truth(tmp_path, synth):
    # fr3/long_office_household tests the paper: a frame of it is refused by its stamp alone, wherever it lies.
    root = tmp_path / "frames"
    (root / "seq" / "rgb").mkdir(parents=True)
    shutil.copyfile(skimage_data_dir() / "text.png", root / "seq" / "rgb" / "1341848000.000000.png")
    cfg = load_experiment(
        REPO / "experiments" / "smoke.toml",
        [f'synth.textures="{root.as_posix()}"', 'synth.texture_pools.test=["tum:seq/rgb/*.png"]'],
    )
    with pytest.raises(CheckFailed, match="a frame of test sequence fr3/long_office_household"):
        check_pools(cfg)


def _own_test_sequence(tmp_path, extra=()):
    """The smoke profile with its test sequence along a trajectory of its own: 20 s at 10 Hz from 1500000000.0,
    in ``tmp_path/seq/`` (no frames); ``synth.textures`` an empty folder and one small image in the training and
    the test pools (fast to decode), unless ``extra`` says otherwise."""
    folder = tmp_path / "seq"
    (folder / "rgb").mkdir(parents=True)
    stamps = 1500000000.0 + 0.1 * np.arange(201)
    rows = [f"{t:.4f} 0 0 0 0 0 0 1" for t in stamps]
    (folder / "groundtruth.txt").write_text("\n".join(rows) + "\n")
    (tmp_path / "empty").mkdir()
    small = [
        f'synth.textures="{tmp_path / "empty"}"',
        'synth.texture_pools.train=["skimage:coins"]',
        "synth.texture_pools.validation=[]",
        'synth.texture_pools.test=["skimage:page"]',
    ]
    cfg = load_experiment(REPO / "experiments" / "smoke.toml", [*small, *extra])
    sequences = tuple(
        dataclasses.replace(e, trajectory=str(folder / "groundtruth.txt")) if e.role == "test" else e
        for e in cfg.synth.sequences
    )
    return dataclasses.replace(cfg, synth=dataclasses.replace(cfg.synth, sequences=sequences))


@pytest.mark.parametrize(
    ("offset_s", "refused"),
    [(0.0, True), (-0.99, True), (20.9, True), (-1.5, False), (21.5, False)],
    ids=["first-stamp", "0.99s-before", "0.9s-after-last", "1.5s-before", "1.5s-after-last"],
)
def test_a_frame_stamped_within_a_second_of_a_test_recording_is_refused(tmp_path, offset_s, refused):
    """A test recording is refused from its first stamp minus a second to its last plus a second, by the stamp in
    a frame's name alone (the pixels are nobody's)."""
    frames = tmp_path / "frames" / "x" / "rgb"
    frames.mkdir(parents=True)
    pixels = np.random.default_rng(1).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    Image.fromarray(pixels).save(frames / f"{1500000000.0 + offset_s:.6f}.png")
    textures = [f'synth.textures="{tmp_path / "frames"}"', 'synth.texture_pools.validation=["tum:x/rgb/*.png"]']
    cfg = _own_test_sequence(tmp_path, textures)
    if refused:
        with pytest.raises(CheckFailed, match=r"texture pool validation holds 'tum:x/rgb/1[45]\d+.*a frame of test"):
            check_pools(cfg)
    else:
        assert "disjoint" in check_texture_pools(cfg)


def test_a_copy_of_a_frame_beside_a_test_trajectory_is_refused_by_its_pixels(tmp_path):
    """The frames beside a test sequence's trajectory file are searched, not only those under synth.textures."""
    cfg = _own_test_sequence(tmp_path)
    frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    Image.fromarray(frame).save(tmp_path / "seq" / "rgb" / "frame.png")
    Image.fromarray(frame).save(tmp_path / "photo.png")
    assert "disjoint" in check_texture_pools(cfg)
    pooled = dataclasses.replace(cfg.synth.texture_pools, validation=(f"file:{(tmp_path / 'photo.png').as_posix()}",))
    cfg = dataclasses.replace(cfg, synth=dataclasses.replace(cfg.synth, texture_pools=pooled))
    with pytest.raises(
        CheckFailed, match=r"holds 'file:.*photo.png'.*whose pixels are those of test frame .*frame.png"
    ):
        check_pools(cfg)


def test_the_split_check_checks_the_pools_of_synthetic_data(tmp_path):
    from paper_repro.report.check import check_splits

    copy = tmp_path / "my_photo.png"
    shutil.copyfile(skimage_data_dir() / SKIMAGE_IMAGES["astronaut"].file, copy)  # in the train pool already
    cfg = load_experiment(REPO / "experiments" / "smoke.toml", [f'synth.texture_pools.test=["file:{copy.as_posix()}"]'])
    with pytest.raises(CheckFailed, match=r"texture pools train and test share an image"):
        check_splits(cfg)


# --------------------------------------------------------------------------------------------------------
# Rendering with each pool


def _coarse(synth):
    return dataclasses.replace(synth, workers=1, scene=dataclasses.replace(synth.scene, texel_m=0.02))


def test_rendering_a_scene_is_deterministic_per_pool_and_pools_give_different_textures(motion_gt, synth, pools):
    trajectory = read_groundtruth(motion_gt)
    config = _coarse(synth)
    pose = trajectory.poses[len(trajectory) // 2]
    images = {}
    for role, pool in pools.items():
        first = scene_for(trajectory, "fr1", config, pool.images, seed=11)
        again = scene_for(trajectory, "fr1", config, pool.images, seed=11)
        assert all(np.array_equal(a[0], b[0]) for a, b in zip(first.textures, again.textures, strict=True))
        images[role] = render_rgb(first, CAMERAS["fr1"], pose)
        assert np.array_equal(images[role], render_rgb(again, CAMERAS["fr1"], pose))
    # The same seed draws the same room: only the pool's pictures differ between the renders.
    for a, b in (("train", "validation"), ("train", "test"), ("validation", "test")):
        assert np.abs(images[a].astype(int) - images[b]).mean() > 5, (a, b)


def test_the_sequence_names_its_pool_and_a_new_pool_renders_anew(tmp_path, motion_gt, synth, pools):
    config = _coarse(synth)
    out = tmp_path / "seq"
    kwargs = dict(start_s=0.5, duration_s=0.2, rate_hz=10.0, seed=4)
    synthesize_sequence(motion_gt, out, "fr1", config, pools["train"], **kwargs)
    meta = json.loads((out / "synth.json").read_text())
    assert meta["texture_pool"] == {"name": "train", "images": list(pools["train"].names)}
    recorded = meta["parameters"]["texture_pool"]
    assert recorded["pool"] == "train"
    assert [i["id"] for i in recorded["images"]] == list(pools["train"].names)
    assert [i["pixels_sha256"] for i in recorded["images"]] == list(pools["train"].pixels_sha256)
    assert synthesize_sequence(motion_gt, out, "fr1", config, pools["train"], **kwargs).reused
    with pytest.raises(SynthError, match="made with other parameters"):  # the cache key holds the pool
        synthesize_sequence(motion_gt, out, "fr1", config, pools["test"], **kwargs)
    result = synthesize_sequence(motion_gt, out, "fr1", config, pools["test"], force=True, **kwargs)
    assert not result.reused
    assert json.loads((out / "synth.json").read_text())["texture_pool"]["name"] == "test"


def test_an_empty_pool_is_a_clear_error_unless_every_face_is_procedural(tmp_path, motion_gt, synth):
    config = dataclasses.replace(_coarse(synth), texture_pools=dataclasses.replace(synth.texture_pools, test=()))
    empty = load_texture_pool(config, "test")
    kwargs = dict(start_s=0.5, duration_s=0.2, rate_hz=10.0, seed=4)
    with pytest.raises(SynthError, match="synth.texture_pools.test is empty"):
        synthesize_sequence(motion_gt, tmp_path / "a", "fr1", config, empty, **kwargs)
    procedural = dataclasses.replace(config, scene=dataclasses.replace(config.scene, photo_fraction=0.0))
    assert synthesize_sequence(motion_gt, tmp_path / "b", "fr1", procedural, empty, **kwargs).n_frames == 2


def test_cli_one_sequence_takes_the_test_pool_or_the_one_named(tmp_path, motion_gt, capsys):
    common = ["synth", "--trajectory", str(motion_gt), "--camera", "fr1", "--start", "0.5", "--duration", "0.2"]
    common += ["--rate", "10", "--set", "synth.scene.texel_m=0.02", "--set", "synth.workers=1"]
    assert main([*common, "--out", str(tmp_path / "unseen")]) == 0
    assert main([*common, "--out", str(tmp_path / "val"), "--texture-pool", "validation"]) == 0
    capsys.readouterr()
    for folder, role in (("unseen", "test"), ("val", "validation")):
        meta = json.loads((tmp_path / folder / "synth.json").read_text())
        assert meta["texture_pool"]["name"] == role


def test_pixel_hashes_see_pixels_not_names(tmp_path):
    image = np.zeros((4, 5, 3), np.uint8)
    other = image.copy()
    other[1, 2, 0] = 1
    assert pixels_sha256(image) == pixels_sha256(image.copy()) != pixels_sha256(other)
    assert pixels_sha256(np.zeros((5, 4, 3), np.uint8)) != pixels_sha256(image)  # the shape counts
