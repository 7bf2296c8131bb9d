from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro import geometry as g


@pytest.mark.parametrize("rotation", g.ROTATION_PARAMETERISATIONS)
def test_pose_vector_round_trip(rng, rotation):
    # Relative motions between frames are small, but the round trip must hold for any rotation whose
    # parameterisation is unique (rotation vectors: angle < pi; Euler: middle angle inside (-pi/2, pi/2)).
    poses = g.random_poses(rng, 500)
    if rotation == "euler":
        keep = np.abs(Rotation.from_matrix(poses[:, :3, :3]).as_euler("xyz")[:, 1]) < 1.4
        poses = poses[keep]
    vec = g.pose_to_vector(poses, rotation)
    assert vec.shape == (len(poses), 6)
    np.testing.assert_allclose(g.vector_to_pose(vec, rotation), poses, atol=1e-9)
    np.testing.assert_allclose(g.pose_to_vector(g.vector_to_pose(vec, rotation), rotation), vec, atol=1e-9)


def test_rotvec_target_is_translation_then_axis_angle():
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.1]).as_matrix()
    pose[:3, 3] = [0.01, -0.02, 0.03]
    np.testing.assert_allclose(g.pose_to_vector(pose), [[0.01, -0.02, 0.03, 0.0, 0.0, 0.1]], atol=1e-15)


def test_relative_then_integrate_recovers_trajectory(rng):
    poses = g.random_poses(rng, 200)
    rel = g.relative_poses(poses)
    assert rel.shape == (199, 4, 4)
    np.testing.assert_allclose(g.integrate_relative(rel, initial=poses[0]), poses, atol=1e-9)
    # through the 6-vector as well: the path the network's outputs take
    back = g.integrate_relative(g.vector_to_pose(g.pose_to_vector(rel)), initial=poses[0])
    np.testing.assert_allclose(back, poses, atol=1e-9)


def test_relative_pose_is_in_the_earlier_frame():
    a = np.eye(4)
    a[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    b = a.copy()
    b[:3, 3] = [0.0, 1.0, 0.0]  # world +y is the earlier camera's +x after a 90 degree yaw
    rel = g.relative_poses(np.stack([a, b]))[0]
    np.testing.assert_allclose(rel[:3, 3], [1.0, 0.0, 0.0], atol=1e-12)


def test_invert_and_positions_quats_round_trip(rng):
    poses = g.random_poses(rng, 50)
    np.testing.assert_allclose(g.invert(poses) @ poses, np.tile(np.eye(4), (50, 1, 1)), atol=1e-12)
    pos, quat = g.positions_quats_from_poses(poses)
    assert np.all(quat[:, 3] >= 0)
    np.testing.assert_allclose(g.poses_from_positions_quats(pos, quat), poses, atol=1e-12)


def test_interpolate_poses(rng):
    stamps = np.array([0.0, 1.0])
    poses = g.random_poses(rng, 2)
    mid = g.interpolate_poses(np.array([0.0, 0.5, 1.0]), stamps, poses)
    np.testing.assert_allclose(mid[0], poses[0], atol=1e-12)
    np.testing.assert_allclose(mid[2], poses[1], atol=1e-12)
    np.testing.assert_allclose(mid[1, :3, 3], poses[:, :3, 3].mean(axis=0), atol=1e-12)
    half = g.rotation_angle_rad(g.relative_poses(mid[:2]))[0]
    full = g.rotation_angle_rad(g.relative_poses(poses))[0]
    assert half == pytest.approx(full / 2, abs=1e-9)
    with pytest.raises(ValueError, match="leave the trajectory's span"):
        g.interpolate_poses(np.array([1.5]), stamps, poses)


def test_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"must have shape \(N, 4, 4\)"):
        g.relative_poses(np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="rotation must be one of"):
        g.pose_to_vector(np.eye(4), "quat")
