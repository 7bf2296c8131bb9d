"""tools/gyro_rotation_probe.py: moving a trajectory's per-pair rotations toward the gyro's."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.geometry import random_poses

from .conftest import load_tool


def test_toward_gyro_moves_only_the_listed_rotations_along_the_geodesic(rng):
    tool = load_tool("gyro_rotation_probe")
    relative = random_poses(rng, 6, translation_scale_m=0.05)
    pairs = np.array([1, 3, 4])
    gyro = Rotation.from_rotvec(rng.normal(0, 0.05, (3, 3)))
    np.testing.assert_allclose(tool.toward_gyro(relative, gyro, pairs, 0.0), relative, atol=1e-12)
    full = tool.toward_gyro(relative, gyro, pairs, 1.0)
    np.testing.assert_allclose(full[pairs, :3, :3], gyro.as_matrix(), atol=1e-12)
    half = tool.toward_gyro(relative, gyro, pairs, 0.5)
    for out in (full, half):
        np.testing.assert_array_equal(out[:, :3, 3], relative[:, :3, 3])  # translations kept
        np.testing.assert_array_equal(out[[0, 2, 5]], relative[[0, 2, 5]])  # other pairs kept
    own = Rotation.from_matrix(relative[pairs, :3, :3])
    to_half, to_gyro = own.inv() * Rotation.from_matrix(half[pairs, :3, :3]), own.inv() * gyro
    np.testing.assert_allclose(2 * to_half.magnitude(), to_gyro.magnitude(), atol=1e-12)  # halfway
