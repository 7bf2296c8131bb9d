"""DIS optical flow (paper_repro.baselines.flow.FlowComputer, the flow-depth baselines' flow), on real TUM frames
(fr1/desk's first nine).

Expected values come from OpenCV directly (a known shift of a real frame, DIS on the raw PNGs), not from the kit.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from paper_repro.baselines.flow import FlowComputer

H, W = 64, 96  # the flow-depth baselines' solve size in the profiles


def _rgb(path: Path) -> np.ndarray:
    return np.ascontiguousarray(cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1])


def test_flow_of_a_shifted_frame_is_the_shift_in_network_pixels(desk):
    frame = _rgb(sorted((desk / "rgb").iterdir())[0])
    dx, dy = 6.0, -4.0  # pixels of the 640x480 frame
    shifted = cv2.warpAffine(frame, np.float32([[1, 0, dx], [0, 1, dy]]), (640, 480), borderMode=cv2.BORDER_REFLECT)
    flow = FlowComputer("medium", H, W)(frame, shifted)
    assert flow.shape == (H, W, 2) and flow.dtype == np.float32
    inner = flow[8:-8, 8:-8].reshape(-1, 2)
    np.testing.assert_allclose(np.median(inner, axis=0), [dx * W / 640, dy * H / 480], atol=0.02)
    # A frame to itself: no flow.
    assert np.abs(FlowComputer("medium", H, W)(frame, frame)).max() < 0.05


def test_unknown_preset_is_refused():
    with pytest.raises(ValueError, match="flow preset must be one of ultrafast, fast, medium"):
        FlowComputer("slow", H, W)
    with pytest.raises(ValueError, match="finest_scale must be 0 or more"):
        FlowComputer("medium", H, W, finest_scale=-1)
    with pytest.raises(ValueError, match="gradient_iterations must be 1 or more"):
        FlowComputer("medium", H, W, gradient_iterations=0)
    with pytest.raises(ValueError, match="refinement_iterations must be 0 or more"):
        FlowComputer("medium", H, W, refinement_iterations=-1)


def test_dis_iterations_are_opencvs(desk):
    """The gradient-descent and refinement iterations (baseline.flow_*): OpenCV's setters, bit-equal to DIS called
    directly."""
    files = sorted((desk / "rgb").iterdir())
    a, b = _rgb(files[0]), _rgb(files[3])
    gray_a, gray_b = (cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (a, b))
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    dis.setFinestScale(0)
    dis.setGradientDescentIterations(50)
    dis.setVariationalRefinementIterations(0)
    expected = dis.calc(gray_a, gray_b, None)
    computer = FlowComputer("medium", 480, 640, finest_scale=0, gradient_iterations=50, refinement_iterations=0)
    np.testing.assert_array_equal(computer(a, b), expected)
    own = FlowComputer("medium", 480, 640, finest_scale=0)(a, b)
    assert np.abs(own - expected).mean() > 0.01  # the settings change the flow


def test_finest_scale_is_opencvs_and_zero_refines_on_the_full_frame(desk):
    files = sorted((desk / "rgb").iterdir())
    a, b = _rgb(files[0]), _rgb(files[3])
    gray_a, gray_b = (cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (a, b))
    for scale in (None, 0):
        dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        if scale is not None:
            dis.setFinestScale(scale)
        expected = dis.calc(gray_a, gray_b, None)  # OpenCV directly, on the full frames
        np.testing.assert_array_equal(FlowComputer("medium", 480, 640, finest_scale=scale)(a, b), expected)
    # The preset's own level (1) and the full frame (0) give different flows: the setting reaches DIS.
    coarse, fine = (FlowComputer("medium", 480, 640, finest_scale=s)(a, b) for s in (1, 0))
    np.testing.assert_array_equal(coarse, FlowComputer("medium", 480, 640)(a, b))
    assert np.abs(fine - coarse).mean() > 0.01
