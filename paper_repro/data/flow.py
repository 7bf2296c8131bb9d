"""Optical flow as the RGB branch's input (``data.rgb_input = "flow"``): OpenCV's DIS flow (pure numpy + cv2).

The flow from a frame to the next is computed on the full 640x480 frames and resized to the network's size, its
components scaled with the image (pixels of the network's frame). At the study's 64x96 a 10 Hz step moves the
image about one pixel, so the resized frames lose most of the motion; the flow computed before resizing keeps it.
"""

from __future__ import annotations

import cv2
import numpy as np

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

    @property
    def dis(self):
        """The OpenCV DIS object itself (for tools that set parameters the config does not name)."""
        return self._dis

    def gray(self, rgb: np.ndarray) -> np.ndarray:
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)

    def from_gray(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        if gray0.shape != gray1.shape:
            raise ValueError(f"frames of different sizes: {gray0.shape} and {gray1.shape}")
        return resize_flow(self._dis.calc(gray0, gray1, None), self.height, self.width)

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


def flip_flow(flow: np.ndarray) -> np.ndarray:
    """Flow of the left-right mirrored frames: (..., H, W, 2) mirrored on W, the horizontal component negated."""
    out = flow[..., ::-1, :].copy()
    out[..., 0] *= -1.0
    return out
