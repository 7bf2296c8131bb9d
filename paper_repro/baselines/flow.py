"""The classical flow-depth baselines' optical flow: OpenCV's DIS flow (pure numpy + cv2).

The flow from a frame to the next is computed on the full 640x480 frames and resized to the solve size, its
components scaled with the image (pixels of the resized frame). At the study's 64x96 a 10 Hz step moves the
image about one pixel, so the resized frames lose most of the motion; the flow computed before resizing keeps it.
(Until issue 41 the RGB network could read this flow in place of the frames, ``data.rgb_input = "flow"``: a removed
variant, in git history.)

DIS's flow falls a few per cent short of a pair's motion (validation, REPRODUCE.md section 11), a bias that adds up
along a trajectory. :func:`warp_refined_flow` is how the baselines (``baseline.prior_warps``) remove most of it:
the second frame is warped back by the rigid flow of the motion solved so far, DIS measures only what that motion
leaves, and the flow is the rigid flow plus that residual.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from paper_repro.geometry import rigid_flow

FLOW_PRESET_IDS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


class FlowComputer:
    """DIS optical flow between consecutive full-size RGB frames, resized to ``(height, width)``.

    ``__call__(rgb0, rgb1)`` takes two (H0, W0, 3) uint8 frames and returns (height, width, 2) float32: the flow
    ``(u, v)`` from ``rgb0`` to ``rgb1`` in pixels of the resized frame (a point at ``p`` in the first frame is
    at ``p + flow(p)`` in the second). ``finest_scale``: the finest pyramid level DIS refines the flow at (0 the
    full frame; None the preset's own: 1 for "medium", so the flow is computed at half resolution and upsampled).
    ``gradient_iterations`` and ``refinement_iterations``: DIS's gradient-descent iterations per patch (at least
    1) and variational-refinement iterations per level (0 turns the refinement off); None the preset's own.
    """

    def __init__(
        self,
        preset: str,
        height: int,
        width: int,
        *,
        finest_scale: int | None = None,
        gradient_iterations: int | None = None,
        refinement_iterations: int | None = None,
    ):
        if preset not in FLOW_PRESET_IDS:
            raise ValueError(f"flow preset must be one of {', '.join(FLOW_PRESET_IDS)}. Received: {preset!r}")
        if finest_scale is not None and finest_scale < 0:
            raise ValueError(f"flow finest_scale must be 0 or more (or None). Received: {finest_scale!r}")
        if gradient_iterations is not None and gradient_iterations < 1:
            raise ValueError(f"flow gradient_iterations must be 1 or more (or None). Received: {gradient_iterations!r}")
        if refinement_iterations is not None and refinement_iterations < 0:
            raise ValueError(
                f"flow refinement_iterations must be 0 or more (or None). Received: {refinement_iterations!r}"
            )
        self._dis = cv2.DISOpticalFlow_create(FLOW_PRESET_IDS[preset])  # type: ignore[attr-defined]
        if finest_scale is not None:
            self._dis.setFinestScale(finest_scale)
        if gradient_iterations is not None:
            self._dis.setGradientDescentIterations(gradient_iterations)
        if refinement_iterations is not None:
            self._dis.setVariationalRefinementIterations(refinement_iterations)
        self.height, self.width = height, width

    def gray(self, rgb: np.ndarray) -> np.ndarray:
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)

    def full(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        """The (H0, W0, 2) float32 flow of two grey frames at their own size (pixels of that frame)."""
        if gray0.shape != gray1.shape:
            raise ValueError(f"frames of different sizes: {gray0.shape} and {gray1.shape}")
        return self._dis.calc(gray0, gray1, None)

    def from_gray(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        return resize_flow(self.full(gray0, gray1), self.height, self.width)

    def __call__(self, rgb0: np.ndarray, rgb1: np.ndarray) -> np.ndarray:
        return self.from_gray(self.gray(rgb0), self.gray(rgb1))


def resize_flow(flow: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H0, W0, 2) flow in pixels of its frame -> (height, width, 2) float32 in pixels of the resized frame (area
    interpolation, each component scaled with its axis)."""
    if flow.shape[:2] == (height, width):
        return flow.astype(np.float32)
    scale = np.array([width / flow.shape[1], height / flow.shape[0]], np.float32)
    small = cv2.resize(flow, (width, height), interpolation=cv2.INTER_AREA)
    return (small * scale).astype(np.float32)


def warp_refined_flow(
    calc: Callable[[np.ndarray, np.ndarray], np.ndarray],
    gray0: np.ndarray,
    gray1: np.ndarray,
    flow: np.ndarray,
    depth_m: np.ndarray,
    camera,
    solve: Callable[[np.ndarray], np.ndarray],
    passes: int,
) -> np.ndarray:
    """The (H, W, 2) flow from ``gray0`` to ``gray1`` (both H x W) after ``passes`` warp passes from ``flow``.

    Each pass solves the motion of the flow so far (``solve``: flow -> 4 x 4 relative pose), warps ``gray1`` back by
    that motion's rigid flow on the first frame's depth ``depth_m`` (:func:`paper_repro.geometry.rigid_flow`; the
    flow so far where there is no depth), lets ``calc`` (DIS) measure the residual motion between ``gray0`` and the
    warped frame, and takes the rigid flow at where the residual leads plus the residual: a pixel at ``p`` is at
    ``p + r(p)`` in the warped frame, so at ``p + r(p) + rigid(p + r(p))`` in ``gray1``. A flow biased in proportion
    to the motion it measures keeps only the bias of the residual, which is small."""
    h, w = gray0.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    border = cv2.BORDER_REPLICATE
    for _ in range(passes):
        rigid = np.where((depth_m > 0)[..., None], rigid_flow(depth_m, solve(flow), camera), flow)
        warped = cv2.remap(gray1, u + rigid[..., 0], v + rigid[..., 1], cv2.INTER_LINEAR, borderMode=border)
        residual = calc(gray0, warped)
        at = (u + residual[..., 0], v + residual[..., 1])
        back = np.stack([cv2.remap(rigid[..., c], *at, cv2.INTER_LINEAR, borderMode=border) for c in (0, 1)], -1)
        flow = (residual + back).astype(np.float32)
    return flow
