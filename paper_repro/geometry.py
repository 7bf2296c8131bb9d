"""SE(3) geometry: poses, relative motion, the 6-vector pose target, integration, interpolation, and the pixel
motion a rigid motion gives a depth map (:func:`rigid_flow`).

Poses are (N, 4, 4) float64 homogeneous camera-to-world transforms ``T_wc`` (the TUM convention:
``p_world = T_wc @ p_camera``), translations in metres. Rotations go through
``scipy.spatial.transform.Rotation``, so quaternions here are always scalar-last (``quat_xyzw``).

The network's target for a frame pair (i, i+1) is the relative motion ``T_i^-1 T_{i+1}``: the later
camera's pose in the earlier camera's frame. As a 6-vector it is ``[tx, ty, tz, r1, r2, r3]``:
translation in metres in the earlier camera's frame, then the rotation either as a rotation vector
(axis times angle, radians; the default, smooth and free of the quaternion sign ambiguity) or as
``xyz`` Euler angles in radians (DeepVO's choice).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

ROTATION_PARAMETERISATIONS = ("rotvec", "euler")


def _as_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim == 2:
        poses = poses[None]
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (N, 4, 4). Received: {poses.shape}")
    return poses


def poses_from_positions_quats(positions_xyz_m: np.ndarray, quats_xyzw: np.ndarray) -> np.ndarray:
    """(N, 3) positions and (N, 4) scalar-last quaternions -> (N, 4, 4) poses."""
    positions = np.asarray(positions_xyz_m, dtype=np.float64).reshape(-1, 3)
    poses = np.tile(np.eye(4), (len(positions), 1, 1))
    if len(positions):
        poses[:, :3, :3] = Rotation.from_quat(np.asarray(quats_xyzw, dtype=np.float64).reshape(-1, 4)).as_matrix()
    poses[:, :3, 3] = positions
    return poses


def positions_quats_from_poses(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 4) poses -> ((N, 3) positions, (N, 4) scalar-last unit quaternions with qw >= 0)."""
    poses = _as_poses(poses)
    if len(poses) == 0:
        return np.zeros((0, 3)), np.zeros((0, 4))
    quats = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    quats = np.where(quats[:, 3:4] < 0, -quats, quats)  # one canonical sign for files and comparisons
    return poses[:, :3, 3].copy(), quats


def invert(poses: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms, (N, 4, 4) -> (N, 4, 4), using R^T rather than a general inverse."""
    poses = _as_poses(poses)
    out = np.tile(np.eye(4), (len(poses), 1, 1))
    rt = np.transpose(poses[:, :3, :3], (0, 2, 1))
    out[:, :3, :3] = rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", rt, poses[:, :3, 3])
    return out


def relative_poses(poses: np.ndarray, step: int = 1) -> np.ndarray:
    """Motion between frames ``i`` and ``i + step``: ``T_i^-1 T_{i+step}``, shape (N - step, 4, 4)."""
    poses = _as_poses(poses)
    if step < 1:
        raise ValueError(f"step must be >= 1. Received: {step}")
    return invert(poses[:-step]) @ poses[step:]


def integrate_relative(relative: np.ndarray, initial: np.ndarray | None = None) -> np.ndarray:
    """Chain relative motions into a trajectory: ``T_0 = initial``, ``T_{i+1} = T_i @ rel_i``.

    relative: (N, 4, 4). initial: (4, 4), identity by default. Returns (N + 1, 4, 4).
    """
    relative = _as_poses(relative) if len(np.asarray(relative)) else np.zeros((0, 4, 4))
    out = np.empty((len(relative) + 1, 4, 4))
    out[0] = np.eye(4) if initial is None else np.asarray(initial, dtype=np.float64)
    for i, rel in enumerate(relative):
        out[i + 1] = out[i] @ rel
    return out


def _check_param(rotation: str) -> None:
    if rotation not in ROTATION_PARAMETERISATIONS:
        raise ValueError(f"rotation must be one of {ROTATION_PARAMETERISATIONS}. Received: {rotation!r}")


def pose_to_vector(poses: np.ndarray, rotation: str = "rotvec") -> np.ndarray:
    """(N, 4, 4) relative poses -> (N, 6) ``[t (m), rotation (rad)]`` targets."""
    _check_param(rotation)
    poses = _as_poses(poses)
    rot = Rotation.from_matrix(poses[:, :3, :3])
    r = rot.as_rotvec() if rotation == "rotvec" else rot.as_euler("xyz")
    return np.hstack([poses[:, :3, 3], r])


def vector_to_pose(vectors: np.ndarray, rotation: str = "rotvec") -> np.ndarray:
    """(N, 6) ``[t (m), rotation (rad)]`` -> (N, 4, 4) relative poses. Inverse of :func:`pose_to_vector`."""
    _check_param(rotation)
    vectors = np.asarray(vectors, dtype=np.float64).reshape(-1, 6)
    rot = Rotation.from_rotvec(vectors[:, 3:]) if rotation == "rotvec" else Rotation.from_euler("xyz", vectors[:, 3:])
    out = np.tile(np.eye(4), (len(vectors), 1, 1))
    out[:, :3, :3] = rot.as_matrix()
    out[:, :3, 3] = vectors[:, :3]
    return out


def rotation_angle_rad(poses_or_rotations: np.ndarray) -> np.ndarray:
    """Rotation angle of (N, 4, 4) poses or (N, 3, 3) rotations, in radians, numerically safe near 0 and pi."""
    m = np.asarray(poses_or_rotations, dtype=np.float64)
    if m.ndim == 2:
        m = m[None]
    return np.linalg.norm(Rotation.from_matrix(m[:, :3, :3]).as_rotvec(), axis=1)


def interpolate_poses(query_s: np.ndarray, timestamps_s: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Poses at ``query_s``: positions linearly, rotations by slerp, between the bracketing samples.

    Every query must lie within ``[timestamps_s[0], timestamps_s[-1]]``.
    """
    query = np.asarray(query_s, dtype=np.float64)
    stamps = np.asarray(timestamps_s, dtype=np.float64)
    poses = _as_poses(poses)
    if len(stamps) < 2:
        raise ValueError("interpolate_poses needs at least two poses")
    if query.size and (query.min() < stamps[0] or query.max() > stamps[-1]):
        raise ValueError(
            f"query times [{query.min():.6f}, {query.max():.6f}] leave the trajectory's span "
            f"[{stamps[0]:.6f}, {stamps[-1]:.6f}]"
        )
    slerp = Slerp(stamps, Rotation.from_matrix(poses[:, :3, :3]))
    out = np.tile(np.eye(4), (query.size, 1, 1))
    out[:, :3, :3] = slerp(query).as_matrix()
    for axis in range(3):
        out[:, axis, 3] = np.interp(query, stamps, poses[:, axis, 3])
    return out


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply one (4, 4) transform to (N, 3) points."""
    pose = np.asarray(pose, dtype=np.float64)
    return points @ pose[:3, :3].T + pose[:3, 3]


def random_poses(rng: np.random.Generator, n: int, translation_scale_m: float = 1.0) -> np.ndarray:
    """(n, 4, 4) poses with uniformly random rotations and Gaussian translations (for tests and checks)."""
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = Rotation.random(n, rng=rng).as_matrix() if n else np.zeros((0, 3, 3))
    out[:, :3, 3] = rng.normal(scale=translation_scale_m, size=(n, 3))
    return out


def rigid_flow(depth_m: np.ndarray, relative: np.ndarray, camera) -> np.ndarray:
    """(H, W, 2) float32: the pixel motion of each point with depth under the relative pose ``relative`` (4 x 4,
    the second camera in the first's frame: the point ``P`` is at ``R^T (P - t)`` there), for a pinhole ``camera``
    with ``fx, fy, cx, cy`` in pixels of ``depth_m``'s size; zero where there is no depth. In float32, component by
    component (a few ms for 640x480)."""
    h, w = depth_m.shape
    z = np.asarray(depth_m, np.float32)
    u = np.arange(w, dtype=np.float32)[None, :]
    v = np.arange(h, dtype=np.float32)[:, None]
    x, y = (u - np.float32(camera.cx)) / np.float32(camera.fx), (v - np.float32(camera.cy)) / np.float32(camera.fy)
    r, t = np.asarray(relative[:3, :3], np.float32), np.asarray(relative[:3, 3], np.float32)
    px, py, pz = x * z - t[0], y * z - t[1], z - t[2]
    mx = r[0, 0] * px + r[1, 0] * py + r[2, 0] * pz  # R^T (P - t)
    my = r[0, 1] * px + r[1, 1] * py + r[2, 1] * pz
    mz = np.maximum(r[0, 2] * px + r[1, 2] * py + r[2, 2] * pz, np.float32(1e-6))
    du = np.float32(camera.fx) * mx / mz + np.float32(camera.cx) - u
    dv = np.float32(camera.fy) * my / mz + np.float32(camera.cy) - v
    flow = np.stack([du, dv], axis=-1)
    flow[z <= 0] = 0.0
    return flow
