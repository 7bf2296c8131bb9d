from __future__ import annotations

import pytest

from paper_repro.errors import PaperReproError
from paper_repro.tum.layout import SYNTH_METADATA, sequence_camera, sequence_dir
from paper_repro.tum.sequences import CAMERAS, get_sequence


def test_finds_plain_and_archive_names(tmp_path):
    for name in ("a", "rgbd_dataset_b"):
        folder = tmp_path / name
        folder.mkdir()
        for f in ("rgb.txt", "depth.txt", "groundtruth.txt"):
            (folder / f).write_text("")
    assert sequence_dir(tmp_path, "a") == tmp_path / "a"
    assert sequence_dir(tmp_path, "b") == tmp_path / "rgbd_dataset_b"


def test_missing_and_incomplete(tmp_path):
    with pytest.raises(PaperReproError, match="sequence 'x' not found"):
        sequence_dir(tmp_path, "x")
    (tmp_path / "y").mkdir()
    (tmp_path / "y" / "rgb.txt").write_text("")
    with pytest.raises(PaperReproError, match="missing depth.txt, groundtruth.txt"):
        sequence_dir(tmp_path, "y")


def test_registry_names():
    s = get_sequence("fr1/room")
    assert s.name == "freiburg1_room" and s.camera == "fr1" and s.role == "test"
    assert get_sequence("rgbd_dataset_freiburg2_desk").short_name == "fr2/desk"
    assert s.archive_url() == "https://vision.in.tum.de/rgbd/dataset/freiburg1/rgbd_dataset_freiburg1_room.tgz"
    assert get_sequence("freiburg3_long_office_household").intrinsics.fx == 535.4
    with pytest.raises(PaperReproError, match="unknown TUM sequence 'fr9/x'"):
        get_sequence("fr9/x")


def test_atomic_outputs_get_normal_permissions(tmp_path):
    import os

    from paper_repro.atomic import atomic_directory, atomic_output_path, atomic_write_text

    mask = os.umask(0o022)
    try:
        assert (atomic_write_text(tmp_path / "a.txt", "x").stat().st_mode & 0o777) == 0o644
        with atomic_output_path(tmp_path / "b.png") as tmp:
            tmp.write_bytes(b"y")
        assert ((tmp_path / "b.png").stat().st_mode & 0o777) == 0o644
        with atomic_directory(tmp_path / "c") as folder:
            (folder / "f").write_text("z")
        assert ((tmp_path / "c").stat().st_mode & 0o777) == 0o755
    finally:
        os.umask(mask)


def test_the_camera_of_a_folder(tmp_path):
    # registered names, then TUM's freiburg<N> / fr<N> convention for folders the registry does not list
    assert sequence_camera(tmp_path, "freiburg2_desk") == CAMERAS["fr2"]
    assert sequence_camera(tmp_path, "fr1_desk_first9") == CAMERAS["fr1"]
    assert sequence_camera(tmp_path, "rgbd_dataset_freiburg3_my_excerpt") == CAMERAS["fr3"]
    for name in ("my_room", "fr4_desk", "fr12_x", "afr1_desk"):
        with pytest.raises(PaperReproError, match=f"{tmp_path}: cannot tell which camera"):
            sequence_camera(tmp_path, name)
    # a synthetic folder's synth.json wins over its name
    (tmp_path / SYNTH_METADATA).write_text('{"camera": {"name": "fr3"}}')
    assert sequence_camera(tmp_path, "fr1_anything") == CAMERAS["fr3"]
    (tmp_path / SYNTH_METADATA).write_text('{"camera": "fr9"}')
    with pytest.raises(PaperReproError, match="camera 'fr9' is not one of"):
        sequence_camera(tmp_path, "fr1_anything")
