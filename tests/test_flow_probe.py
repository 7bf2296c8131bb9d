"""tools/flow_at_network_size.py: the least-squares motion from flow and depth recovers a known motion."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .conftest import load_tool


def _tool():
    return load_tool("flow_at_network_size")


def test_motion_from_the_exact_flow_of_a_known_motion(rng):
    tool = _tool()
    h, w, fx, fy, cx, cy = 64, 96, 79.0, 70.0, 47.5, 31.5
    depth = rng.uniform(1.0, 3.0, (h, w))
    depth[:5, :5] = 0.0  # a hole: left out
    motion = np.array([0.012, -0.006, 0.02, 0.004, -0.009, 0.003])  # T_1^-1 T_2: t (m), rotation vector (rad)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    p1 = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], axis=-1)
    rot = Rotation.from_rotvec(motion[3:]).as_matrix()
    p2 = (p1 - motion[:3]) @ rot  # R^T (P - t), row vectors
    flow = np.stack([fx * p2[..., 0] / p2[..., 2] + cx - u, fy * p2[..., 1] / p2[..., 2] + cy - v], axis=-1)
    got = tool.motion_from_flow(flow, depth, fx, fy, cx, cy)
    # First order in the motion: the second-order terms are ~1e-4 here.
    np.testing.assert_allclose(got[:3], motion[:3], atol=5e-4)
    np.testing.assert_allclose(got[3:], motion[3:], atol=3e-4)
    # The other direction's flow gives the opposite motion, to first order.
    back = tool.motion_from_flow(-flow, depth, fx, fy, cx, cy)
    np.testing.assert_allclose(back, -motion, atol=2e-3)
