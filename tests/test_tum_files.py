from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from paper_repro.errors import TUMFormatError
from paper_repro.tum import files as tf
from paper_repro.tum import images


def test_reads_real_groundtruth(tum):
    traj = tf.read_groundtruth(tum / "fr2_desk" / "groundtruth.txt")
    assert len(traj) == 20956  # 20957 rows, one stamp printed twice (see below)
    assert traj.timestamps_s[0] == pytest.approx(1311868164.3996)
    np.testing.assert_allclose(np.linalg.norm(traj.quats_xyzw, axis=1), 1.0, atol=1e-12)
    assert np.all(np.diff(traj.timestamps_s) > 0)
    poses = traj.poses
    assert poses.shape == (20956, 4, 4)
    np.testing.assert_allclose(poses[:, :3, 3], traj.positions_xyz_m)


def test_groundtruth_with_a_repeated_stamp_keeps_the_later_row(tum, tmp_path):
    path = tum / "fr2_desk" / "groundtruth.txt"
    with pytest.raises(TUMFormatError, match=r"groundtruth.txt:10863: duplicated timestamp 1311868229.576000"):
        tf.read_trajectory(path)  # an estimate may never repeat a stamp
    traj = tf.read_groundtruth(path)
    k = int(np.flatnonzero(np.abs(traj.timestamps_s - 1311868229.5760) < 1e-6)[0])
    np.testing.assert_allclose(traj.positions_xyz_m[k], [1.4044, 0.9614, 1.3683])
    with pytest.raises(TUMFormatError, match="is earlier than"):
        tf.read_groundtruth(_swap_two_rows(tum / "fr1_xyz" / "groundtruth.txt", tmp_path / "gt.txt"))


def _swap_two_rows(source, target):
    lines = source.read_text().splitlines()
    lines[5], lines[6] = lines[6], lines[5]
    target.write_text("\n".join(lines))
    return target


def test_trajectory_round_trip(tmp_path, tum):
    traj = tf.read_trajectory(tum / "fr1_xyz" / "groundtruth.txt")
    out = tf.write_trajectory(tmp_path / "t.txt", traj, header=["round trip"])
    again = tf.read_trajectory(out)
    np.testing.assert_allclose(again.timestamps_s, traj.timestamps_s, atol=5e-7)
    np.testing.assert_allclose(again.positions_xyz_m, traj.positions_xyz_m, atol=1e-8)
    # Written quaternions may be sign-flipped copies of the same rotation; compare rotations.
    dots = np.abs(np.sum(again.quats_xyzw * traj.quats_xyzw, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-8)
    assert not list(tmp_path.glob("*.part"))


def test_frame_list_real_and_round_trip(tmp_path, tum):
    rgb = tf.read_frame_list(tum / "fr1_xyz" / "rgb.txt")
    assert len(rgb) == 798
    assert rgb.files[0] == "rgb/1305031102.175304.png"
    out = tf.write_frame_list(tmp_path / "rgb.txt", rgb, header=["color images"])
    again = tf.read_frame_list(out)
    assert again.files == rgb.files
    np.testing.assert_allclose(again.timestamps_s, rgb.timestamps_s, atol=5e-7)


def test_accelerometer_real(tum):
    stamps, acc = tf.read_accelerometer(tum / "fr1_xyz" / "accelerometer.txt")
    assert acc.shape == (len(stamps), 3) and len(stamps) > 10000
    # A Kinect at rest-ish measures about 1 g of specific force.
    assert np.median(np.linalg.norm(acc, axis=1)) == pytest.approx(9.81, abs=0.5)


def test_imu_round_trip(tmp_path, rng):
    n = 50
    imu = tf.IMUData(1000.0 + np.arange(n) * 0.01, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))
    again = tf.read_imu(tf.write_imu(tmp_path / "imu.txt", imu))
    np.testing.assert_allclose(again.timestamps_s, imu.timestamps_s, atol=5e-7)
    np.testing.assert_allclose(again.accel_mps2, imu.accel_mps2, rtol=1e-8)
    np.testing.assert_allclose(again.gyro_radps, imu.gyro_radps, rtol=1e-8)


def test_load_real_images(tum):
    folder = tum / "fr1_desk_first9"
    rgb_list = tf.read_frame_list(folder / "rgb.txt")
    depth_list = tf.read_frame_list(folder / "depth.txt")
    rgb = images.load_rgb(folder / rgb_list.files[0])
    depth = images.load_depth(folder / depth_list.files[0])
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    raw = cv2.imread(str(folder / depth_list.files[0]), cv2.IMREAD_UNCHANGED)
    np.testing.assert_allclose(depth, raw / 5000.0, rtol=1e-6)
    assert 0.3 < np.median(depth[depth > 0]) < 5.0
    # BGR -> RGB happens once, in load_rgb.
    bgr = cv2.imread(str(folder / rgb_list.files[0]))
    np.testing.assert_array_equal(rgb[..., 0], bgr[..., 2])


def test_image_round_trip(tmp_path, rng):
    rgb = rng.integers(0, 256, size=(12, 16, 3), dtype=np.uint8)
    np.testing.assert_array_equal(images.load_rgb(images.write_rgb(tmp_path / "a.png", rgb)), rgb)
    depth = rng.uniform(0.5, 5.0, size=(12, 16)).astype(np.float32)
    depth[0, 0] = 0.0
    again = images.load_depth(images.write_depth(tmp_path / "d.png", depth))
    np.testing.assert_allclose(again, depth, atol=0.5 / 5000 + 1e-7)
    assert again[0, 0] == 0.0


# ---------------------------------------------------------------------------------------------- malformed

GOOD = "# timestamp tx ty tz qx qy qz qw\n1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n"


def _write(tmp_path, text, name="groundtruth.txt"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "line", "expected"),
    [
        (GOOD + "3.0 0 0 0 0 0 1\n", 4, "expected 8 per row"),
        (GOOD + "3.0 0 0 abc 0 0 0 1\n", 4, "column 4 is 'abc', expected a number"),
        (GOOD + "1.5 0 0 0 0 0 0 1\n", 4, "expected strictly increasing timestamps"),
        (GOOD + "2.0 0 0 0 0 0 0 1\n", 4, "duplicated timestamp 2.000000 (also on line 3)"),
        (GOOD + "3.0 0 0 0 0 0 0 2\n", 4, "expected unit length"),
        (GOOD + "3.0 0 0 nan 0 0 0 1\n", 4, "expected a finite number"),
    ],
)
def test_malformed_trajectory_rows(tmp_path, text, line, expected):
    path = _write(tmp_path, text)
    with pytest.raises(TUMFormatError) as info:
        tf.read_trajectory(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: ")
    assert expected in message
    assert info.value.line == line


def test_empty_and_missing_files(tmp_path):
    empty = _write(tmp_path, "# only a comment\n\n")
    with pytest.raises(TUMFormatError, match="holds no data rows"):
        tf.read_trajectory(empty)
    with pytest.raises(TUMFormatError, match="file not found") as info:
        tf.read_trajectory(tmp_path / "nope.txt")
    assert str(tmp_path / "nope.txt") in str(info.value)
    with pytest.raises(TUMFormatError, match="file not found"):
        tf.read_frame_list(tmp_path / "rgb.txt")


def test_malformed_frame_list_and_imu(tmp_path):
    p = _write(tmp_path, "1.0 rgb/1.png extra\n", "rgb.txt")
    with pytest.raises(TUMFormatError, match=r"rgb.txt:1: found 3 entries, expected 2 per row"):
        tf.read_frame_list(p)
    p = _write(tmp_path, "1.0 1 2 3 4 5\n", "imu.txt")
    with pytest.raises(TUMFormatError, match=r"imu.txt:1: found 6 entries, expected 7 per row"):
        tf.read_imu(p)


def test_depth_png_must_be_16_bit(tmp_path, tum):
    eight_bit = tmp_path / "depth8.png"
    cv2.imwrite(str(eight_bit), np.zeros((4, 4), np.uint8))
    with pytest.raises(
        TUMFormatError,
        match=r"expected a 16-bit single-channel depth PNG \(5000 per metre\), found uint8 with 1 channel",
    ):
        images.load_depth(eight_bit)
    # A colour frame handed in as depth is refused too.
    rgb_file = next((tum / "fr1_desk_first9" / "rgb").glob("*.png"))
    copy = tmp_path / "rgb_as_depth.png"
    shutil.copy(rgb_file, copy)
    with pytest.raises(TUMFormatError, match="found uint8 with 3 channels"):
        images.load_depth(copy)
    not_png = _write(tmp_path, "hello", "broken.png")
    with pytest.raises(TUMFormatError, match="could not be decoded"):
        images.load_depth(not_png)
    with pytest.raises(TUMFormatError, match="expected an 8-bit 3-channel colour PNG"):
        images.load_rgb(tmp_path / "depth8.png")


def test_a_corrupt_png_is_one_error_naming_libpngs_reason(tum, tmp_path, capfd):
    """libpng writes 'IDAT: CRC error' to descriptor 2 itself: it becomes part of the error, not a stray line."""
    data = bytearray(next((tum / "fr1_desk_first9" / "rgb").glob("*.png")).read_bytes())
    data[data.find(b"IDAT") + 100] ^= 0xFF  # one flipped byte inside the first image chunk
    broken = tmp_path / "crc.png"
    broken.write_bytes(bytes(data))
    with pytest.raises(TUMFormatError) as info:
        images.load_rgb(broken)
    assert (
        str(info.value) == f"{broken}: could not be decoded as an image (expected a PNG): libpng error: IDAT: CRC error"
    )
    assert capfd.readouterr().err == ""
