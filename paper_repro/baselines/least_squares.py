"""The motion a frame pair's optical flow and depth hold, solved by least squares: the classical flow-depth
baselines' solver (``paper-repro baseline flow_depth``, :mod:`paper_repro.baselines.flow_depth`; no learning). Until
issue 41 it was also the motion prior the rgbd and fused networks corrected (a removed variant, in git history).
Pure numpy.

The model (first order in the motion, the small motion of a 10 Hz step): a point ``P = (X, Y, Z)`` of the first
frame, seen at normalised coordinates ``x = X / Z``, ``y = Y / Z``, is at ``R^T (P - t) ~ P - t + P x w`` in the
second camera (``T = [R | t]`` the second camera in the first's frame, ``w`` its rotation vector), so its pixel
moves by ::

    du = fx * (-tx / Z + x tz / Z + x y w1 - (1 + x^2) w2 + y w3)
    dv = fy * (-ty / Z + y tz / Z + (1 + y^2) w1 - x y w2 - x w3)

linear in ``(t, w)``. Every pixel with depth (``min_depth_m``; ``border_px`` from the edge, where the flow is
extrapolated) gives two rows; the least-squares solution is reweighted ``reweights`` times by
``1 / max(|residual|, residual_floor_px)`` per row against outliers (occlusions, flow errors). The result is the
6-vector ``[t (m), rotation vector (rad)]`` of :func:`paper_repro.geometry.pose_to_vector`, the networks' target.
Solved in float64 through the 6 x 6 normal equations (those of translation and rotation are nearly collinear for
a distant scene).

The first-order model shrinks or overshoots a step that turns by degrees (fr1's hand-held motion: 4-7 degrees per
10 Hz step). ``iterations`` Gauss-Newton steps then refine the solution on the exact model: ``P`` is at
``R^T (P - t)`` in the second camera and projects there, the residual is that pixel motion minus the flow, each
step reweighted like the first-order solve and taken in the second camera (:func:`_refined_solution`). On a pair
whose flow is exactly that of a rigid motion it recovers the motion to the solver's precision
(``tests/test_least_squares.py``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.baselines.flow import resize_flow
from paper_repro.geometry import vector_to_pose

POSE_SIZE = 6
BATCH_PAIRS = 64  # pairs solved together (memory: about 20 MB of rows at 64x96)
MIN_DEPTH_IN_VIEW_M = 1e-6  # a point the motion would put behind the second camera is clamped here


def _rows(x, y, inv_z, fx: float, fy: float):
    """The (..., 6) rows of ``du`` and ``dv`` (module doc) for pixels at normalised ``x, y`` with ``1 / Z``."""
    zero = np.zeros_like(x)
    rows_u = fx * np.stack([-inv_z, zero, x * inv_z, x * y, -(1.0 + x * x), y], axis=-1)
    rows_v = fy * np.stack([zero, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x], axis=-1)
    return rows_u, rows_v


def _solve(rows_u, rows_v, du, dv, weight_u, weight_v, enough):
    """The weighted least-squares solution ``(B, 6)`` through the normal equations; zero where not ``enough``."""
    wu, wv = rows_u * weight_u[..., None], rows_v * weight_v[..., None]
    normal = np.matmul(wu.transpose(0, 2, 1), rows_u) + np.matmul(wv.transpose(0, 2, 1), rows_v)
    rhs = np.einsum("npi,np->ni", wu, du) + np.einsum("npi,np->ni", wv, dv)
    normal[~enough] = np.eye(POSE_SIZE)  # zero motion rather than a singular system
    rhs[~enough] = 0.0
    return np.linalg.solve(normal, rhs[..., None])[..., 0]


def _reweighted_solution(rows_u, rows_v, du, dv, mask, enough, reweights: int, floor: float):
    """The solution reweighted ``reweights`` times by ``1 / max(|residual|, floor)`` per row (module doc)."""
    theta = _solve(rows_u, rows_v, du, dv, mask, mask, enough)
    for _ in range(reweights):
        res_u = np.einsum("npi,ni->np", rows_u, theta) - du
        res_v = np.einsum("npi,ni->np", rows_v, theta) - dv
        weight_u = mask / np.square(np.maximum(np.abs(res_u), floor))
        weight_v = mask / np.square(np.maximum(np.abs(res_v), floor))
        theta = _solve(rows_u, rows_v, du, dv, weight_u, weight_v, enough)
    return theta


def _moved_points(theta, points):
    """``R^T (P - t)`` (B, P, 3): ``points`` (B, P, 3) of the first camera in the second, for the motions ``theta``
    (B, 6) (module doc)."""
    rotations = Rotation.from_rotvec(theta[:, 3:]).as_matrix()  # (B, 3, 3)
    return np.einsum("bpi,bij->bpj", points - theta[:, None, :3], rotations)  # row-wise R^T (P - t)


def _compose(theta, step):
    """The motions whose second-camera points are ``exp(w) Q + t`` for ``step = [t, w]`` (B, 6) and ``Q`` those
    of ``theta``: ``R' = R exp(-w)``, ``t' = t_theta - R' t``."""
    rotations = Rotation.from_rotvec(theta[:, 3:]) * Rotation.from_rotvec(step[:, 3:]).inv()
    out = np.empty_like(theta)
    out[:, :3] = theta[:, :3] - rotations.apply(step[:, :3])
    out[:, 3:] = rotations.as_rotvec()
    return out


def _refined_solution(theta, x, y, z, du, dv, mask, enough, iterations: int, floor: float, fx: float, fy: float):
    """``iterations`` reweighted Gauss-Newton steps on the exact model from ``theta`` (module doc). Each step
    perturbs the points in the second camera, ``Q -> exp(w) Q + t``: the pixel motion's Jacobian there is minus
    the first-order rows at ``Q``'s own normalised coordinates and inverse depth."""
    points = np.stack([x * z, y * z, z], axis=-1)
    for _ in range(iterations):
        moved = _moved_points(theta, points)
        inv_z = mask / np.maximum(moved[..., 2], MIN_DEPTH_IN_VIEW_M)
        mx, my = moved[..., 0] * inv_z, moved[..., 1] * inv_z
        res_u, res_v = fx * (mx - x) - du, fy * (my - y) - dv
        rows_u, rows_v = _rows(mx, my, inv_z, fx, fy)
        weight_u = mask / np.square(np.maximum(np.abs(res_u), floor))
        weight_v = mask / np.square(np.maximum(np.abs(res_v), floor))
        theta = _compose(theta, _solve(rows_u, rows_v, res_u, res_v, weight_u, weight_v, enough))
    return theta


def motions_from_flow(
    flow: np.ndarray,
    depth_m: np.ndarray,
    camera: np.ndarray,
    *,
    min_depth_m: float,
    border_px: int,
    reweights: int,
    residual_floor_px: float,
    iterations: int = 0,
) -> np.ndarray:
    """Each pair's motion ``(N, 6)`` float64 from its flow ``(N, H, W, 2)`` (pixels, first frame to second), its
    first frame's depth ``(N, H, W)`` (metres) and the camera ``[fx, fy, cx, cy]`` (pixels of that size). A pair
    with fewer than six pixels with depth gets zero motion. ``iterations`` > 0 refines each solution on the exact
    model (module doc)."""
    flow = np.asarray(flow)
    depth_m = np.asarray(depth_m)
    if flow.ndim != 4 or flow.shape[-1] != 2 or depth_m.shape != flow.shape[:3]:
        raise ValueError(f"expected flow (N, H, W, 2) and depth (N, H, W). Received: {flow.shape} and {depth_m.shape}")
    n, h, w = depth_m.shape
    fx, fy, cx, cy = (float(c) for c in camera)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    inside = ((u >= border_px) & (u < w - border_px) & (v >= border_px) & (v < h - border_px)).reshape(-1)
    x, y = ((u - cx) / fx).reshape(-1), ((v - cy) / fy).reshape(-1)
    out = np.zeros((n, POSE_SIZE))
    floor = float(residual_floor_px)
    for start in range(0, n, BATCH_PAIRS):
        z = depth_m[start : start + BATCH_PAIRS].reshape(-1, h * w).astype(np.float64)
        f = flow[start : start + BATCH_PAIRS].reshape(-1, h * w, 2).astype(np.float64)
        du, dv = f[..., 0], f[..., 1]
        valid = (z > min_depth_m) & inside & np.isfinite(du) & np.isfinite(dv)
        inv_z = np.where(valid, 1.0 / np.where(valid, z, 1.0), 0.0)
        du, dv = np.where(valid, du, 0.0), np.where(valid, dv, 0.0)
        xb, yb = np.broadcast_to(x, z.shape), np.broadcast_to(y, z.shape)
        rows_u, rows_v = _rows(xb, yb, inv_z, fx, fy)  # (B, HW, 6)
        enough = valid.sum(axis=1) >= POSE_SIZE
        mask = valid.astype(np.float64)
        theta = _reweighted_solution(rows_u, rows_v, du, dv, mask, enough, reweights, floor)
        if iterations:
            zb = np.where(valid, z, 0.0)
            theta = _refined_solution(theta, xb, yb, zb, du, dv, mask, enough, iterations, floor, fx, fy)
        out[start : start + BATCH_PAIRS] = theta
    return out


def pose_from_full_flow(flow: np.ndarray, depth_m: np.ndarray, camera: np.ndarray, **settings) -> np.ndarray:
    """The relative pose (4 x 4) of one pair from its full-frame flow ``(H0, W0, 2)``: the flow resized to
    ``depth_m``'s ``(H, W)`` (:func:`paper_repro.baselines.flow.resize_flow`) and solved there with ``camera``
    (pixels of that size), as the baseline solves each pair (the ``solve`` of
    :func:`paper_repro.baselines.flow.warp_refined_flow`)."""
    small = resize_flow(flow, *depth_m.shape)
    return vector_to_pose(motion_from_flow(small, depth_m, camera, **settings)[None], "rotvec")[0]


def motion_from_flow(flow: np.ndarray, depth_m: np.ndarray, camera: np.ndarray, **settings) -> np.ndarray:
    """One pair's motion ``(6,)``: :func:`motions_from_flow` of ``flow (H, W, 2)`` and ``depth_m (H, W)``."""
    return motions_from_flow(np.asarray(flow)[None], np.asarray(depth_m)[None], camera, **settings)[0]
