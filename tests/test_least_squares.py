"""The least-squares motion of a frame pair from its flow and depth (paper_repro.baselines.least_squares), the
solver of the classical flow-depth baselines, and the warp passes that refine its flow (paper_repro.baselines.flow).

The solver is checked against the exact flow of known motions (computed here with scipy, not the kit); the
baselines that chain it are in tests/test_baselines.py and tests/test_honest_columns.py.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro.baselines.least_squares import motion_from_flow, motions_from_flow

SOLVER = {"min_depth_m": 0.1, "border_px": 3, "reweights": 3, "residual_floor_px": 0.3}
(H, W), (FX, FY, CX, CY) = (64, 96), (79.0, 70.0, 46.0, 33.5)
CAMERA = np.array([FX, FY, CX, CY])


def _exact_flow(motion: np.ndarray, depth: np.ndarray, camera=CAMERA) -> np.ndarray:
    """The flow ``(H, W, 2)`` of frame 1's points seen from the second camera ``T_1^-1 T_2 = motion``."""
    fx, fy, cx, cy = camera
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    p1 = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], axis=-1)
    rot = Rotation.from_rotvec(motion[3:]).as_matrix()
    p2 = (p1 - motion[:3]) @ rot  # R^T (P - t), row vectors
    return np.stack([fx * p2[..., 0] / p2[..., 2] + cx - u, fy * p2[..., 1] / p2[..., 2] + cy - v], axis=-1)


def _scene(rng) -> np.ndarray:
    depth = rng.uniform(1.0, 3.0, (H, W))
    depth[:5, :5] = 0.0  # a hole: left out
    return depth


MOTION = np.array([0.012, -0.006, 0.02, 0.004, -0.009, 0.003])  # t (m), rotation vector (rad)


def test_motion_from_the_exact_flow_of_a_known_motion(rng):
    depth = _scene(rng)
    flow = _exact_flow(MOTION, depth)
    got = motion_from_flow(flow, depth, CAMERA, **SOLVER)
    # First order in the motion: the second-order terms are ~1e-4 here.
    np.testing.assert_allclose(got[:3], MOTION[:3], atol=5e-4)
    np.testing.assert_allclose(got[3:], MOTION[3:], atol=3e-4)
    # The other direction's flow gives the opposite motion, to first order.
    np.testing.assert_allclose(motion_from_flow(-flow, depth, CAMERA, **SOLVER), -MOTION, atol=2e-3)


def test_outliers_are_reweighted_away_and_pairs_are_solved_alike_in_a_batch(rng):
    depth = _scene(rng)
    flow = _exact_flow(MOTION, depth)
    spoilt = flow.copy()
    spoilt[20:40, 30:60] += 4.0  # a tenth of the pixels, 4 px off (an occlusion, a flow error)
    plain = motion_from_flow(spoilt, depth, CAMERA, **{**SOLVER, "reweights": 0})
    robust = motion_from_flow(spoilt, depth, CAMERA, **SOLVER)
    clean = motion_from_flow(flow, depth, CAMERA, **SOLVER)
    assert np.abs(plain - MOTION).max() > 10 * np.abs(robust - clean).max()
    np.testing.assert_allclose(robust, clean, atol=2e-4)
    # A batch (more pairs than one block of the solver) gives each pair's own solution; a pair without depth: zero.
    motions = [MOTION * s for s in np.linspace(-1.0, 1.0, 70)]
    flows = np.stack([_exact_flow(m, depth) for m in motions])
    depths = np.repeat(depth[None], len(motions), axis=0)
    depths[5] = 0.0
    batch = motions_from_flow(flows, depths, CAMERA, **SOLVER)
    assert batch.shape == (70, 6) and not batch[5].any()
    for k in (0, 37, 69):
        np.testing.assert_allclose(batch[k], motion_from_flow(flows[k], depth, CAMERA, **SOLVER), atol=1e-12)
    with pytest.raises(ValueError, match=r"expected flow \(N, H, W, 2\) and depth \(N, H, W\)"):
        motions_from_flow(flows[:, :, :, :1], depths, CAMERA, **SOLVER)


def test_the_exact_model_recovers_a_fast_step_that_the_first_order_one_misses(rng):
    """baseline.prior_iterations: Gauss-Newton on the exact model from the first-order solution. A step of fr1's
    fastest hand-held motion (6 cm, 6 degrees) is off by centimetres to first order; refined, it is exact (the flow
    is exactly a rigid motion's), with a hole and outliers reweighted away as before."""
    fast = np.array([0.04, -0.02, 0.05, 0.03, -0.09, 0.02])
    depth = _scene(rng)
    flow = _exact_flow(fast, depth)
    first = motion_from_flow(flow, depth, CAMERA, **SOLVER)
    refined = motion_from_flow(flow, depth, CAMERA, **SOLVER, iterations=4)
    assert np.abs(first - fast).max() > 5e-3
    np.testing.assert_allclose(refined, fast, atol=1e-6)
    spoilt = flow.copy()
    spoilt[20:30, 30:50] += 4.0  # outliers: down-weighted, not ignored (the residual floor)
    np.testing.assert_allclose(motion_from_flow(spoilt, depth, CAMERA, **SOLVER, iterations=4), fast, atol=2e-4)
    # In a batch, each pair refined on its own; a pair without depth stays zero.
    flows = np.stack([flow, _exact_flow(MOTION, depth), flow])
    depths = np.stack([depth, depth, np.zeros_like(depth)])
    batch = motions_from_flow(flows, depths, CAMERA, **SOLVER, iterations=4)
    np.testing.assert_allclose(batch[0], refined, atol=1e-12)
    np.testing.assert_allclose(batch[1], MOTION, atol=1e-6)
    assert not batch[2].any()


def test_warp_passes_remove_the_flows_shortfall_on_a_known_motion(rng):
    """A textured plane 2 m away, the camera moved 1.6 cm sideways: every pixel moves by the same known amount. A
    flow that falls 10 % short of it (the bias DIS has, exaggerated) is refined by one warp pass to the true motion
    to a fraction of that shortfall: the residual it measures is small, so the same shortfall of it is small."""
    from paper_repro.baselines.flow import warp_refined_flow
    from paper_repro.geometry import rigid_flow
    from paper_repro.tum.sequences import CAMERAS

    camera = CAMERAS["fr1"]
    depth = np.full((480, 640), 2.0)
    pose = np.eye(4)
    pose[0, 3] = 0.016
    true = rigid_flow(depth, pose, camera)
    assert np.allclose(true[..., 0], -camera.fx * 0.016 / 2.0, atol=1e-3) and np.abs(true[..., 1]).max() < 1e-3
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (480, 640)).astype(np.float32), (0, 0), 2.0)
    v, u = np.mgrid[0:480, 0:640].astype(np.float32)
    gray0 = np.clip(texture, 0, 255).astype(np.uint8)
    gray1 = cv2.remap(texture, u - true[..., 0], v - true[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    gray1 = np.clip(gray1, 0, 255).astype(np.uint8)

    def short_calc(a, b):  # a flow measuring 90 % of the motion between its frames
        return 0.9 * cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)

    def solve(flow):  # the plane's motion from the flow's median (the exact model of this scene)
        out = np.eye(4)
        out[0, 3] = -np.median(flow[..., 0]) * 2.0 / camera.fx
        return out

    inner = (slice(40, -40), slice(40, -40))
    first = short_calc(gray0, gray1)
    refined = warp_refined_flow(short_calc, gray0, gray1, first, depth, camera, solve, 1)
    twice = warp_refined_flow(short_calc, gray0, gray1, first, depth, camera, solve, 2)
    error = [abs(np.median(f[inner][..., 0]) - true[0, 0, 0]) for f in (first, refined, twice)]
    assert error[0] > 0.05 * abs(true[0, 0, 0])  # the shortfall is there to remove
    assert error[1] < 0.25 * error[0] and error[2] < error[1]
    assert np.abs(np.median(refined[inner][..., 1])) < 0.05
    # No depth anywhere: the flow so far is the warp, so a pass still measures only what it leaves.
    blind = warp_refined_flow(short_calc, gray0, gray1, first, np.zeros_like(depth), camera, solve, 1)
    assert abs(np.median(blind[inner][..., 0]) - true[0, 0, 0]) < 0.25 * error[0]
