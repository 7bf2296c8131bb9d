"""A coloured point cloud of the scene from depth maps and camera poses (the right column of Figure 5).

Each chosen frame's depth map is back-projected through the pinhole model of its camera, moved into the
world with the frame's camera-to-world pose, coloured from the registered RGB frame, and the union is
reduced to one point per voxel (the mean position and colour of the points inside it).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from paper_repro.atomic import atomic_output_path
from paper_repro.geometry import transform_points
from paper_repro.tum.sequences import Camera


def backproject(
    depth_m: np.ndarray,
    rgb: np.ndarray,
    camera: Camera,
    pose: np.ndarray,
    *,
    pixel_step: int = 1,
    max_depth_m: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) metres and colours (N, 3) uint8 of the valid depth pixels of one frame.

    depth_m: (H, W) metres (0 = none), registered to ``rgb`` (H, W, 3) uint8; pose: (4, 4) T_wc.
    Every ``pixel_step``-th pixel in each direction is used.
    """
    v, u = np.mgrid[0 : depth_m.shape[0] : pixel_step, 0 : depth_m.shape[1] : pixel_step]
    z = depth_m[v, u]
    valid = (z > 0) & (z <= max_depth_m)
    z, u, v = z[valid], u[valid], v[valid]
    points_c = np.stack([(u - camera.cx) * z / camera.fx, (v - camera.cy) * z / camera.fy, z], axis=1)
    return transform_points(pose, points_c.astype(np.float64)), rgb[v, u]


def voxel_downsample(points: np.ndarray, colours: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One point per occupied voxel of edge ``voxel_m``: the mean position and mean colour inside it."""
    if len(points) == 0:
        return points.reshape(0, 3), colours.reshape(0, 3)
    keys = np.floor(points / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    out_p = np.zeros((len(counts), 3))
    out_c = np.zeros((len(counts), 3))
    np.add.at(out_p, inverse, points)
    np.add.at(out_c, inverse, colours.astype(np.float64))
    return out_p / counts[:, None], np.rint(out_c / counts[:, None]).astype(np.uint8)


def write_ply(path: str | os.PathLike, points: np.ndarray, colours: np.ndarray) -> Path:
    """A coloured point cloud as a binary PLY (trimesh), written atomically."""
    cloud = trimesh.PointCloud(vertices=points, colors=np.hstack([colours, np.full((len(colours), 1), 255, np.uint8)]))
    with atomic_output_path(path) as tmp:
        cloud.export(str(tmp), file_type="ply")
    return Path(path)
