"""The Kinect-like sensor model: ideal renders (:mod:`paper_repro.synth.render`) to measured-looking images.

No depth under ``depth_min_m`` or beyond ``depth_max_m``, holes along depth discontinuities, noise and
quantisation in disparity (so depth errors grow with depth squared), and mild blur and noise in colour.
Random draws come from the caller's ``np.random.Generator``.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.special import ndtri

from paper_repro.config import SynthSensorConfig

# 256 equiprobable standard-normal values: random bytes index them, which is ~5x faster than drawing floats.
_GAUSS_LUT = ndtri((np.arange(256) + 0.5) / 256).astype(np.float32)


def _gaussian(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard-normal float32 noise, quantised to 256 equiprobable values (fast: one random byte each)."""
    return _GAUSS_LUT[np.frombuffer(rng.bytes(int(np.prod(shape))), np.uint8).reshape(shape)]


def sensor_depth(inv_depth: np.ndarray, rng: np.random.Generator, sensor: SynthSensorConfig) -> np.ndarray:
    """Kinect-like depth (H, W) float32 metres, 0 = no measurement, from ideal inverse depth (1/m)."""
    depth = 1.0 / inv_depth
    jump = sensor.edge_jump_rel
    edges = np.zeros(depth.shape, np.uint8)
    dx = np.abs(np.diff(depth, axis=1)) > jump * np.minimum(depth[:, 1:], depth[:, :-1])
    dy = np.abs(np.diff(depth, axis=0)) > jump * np.minimum(depth[1:], depth[:-1])
    edges[:, 1:] |= dx
    edges[:, :-1] |= dx
    edges[1:] |= dy
    edges[:-1] |= dy
    lost = np.zeros(depth.shape, bool)
    if sensor.edge_hole_px > 0:
        lost |= cv2.dilate(edges, np.ones((2 * sensor.edge_hole_px + 1,) * 2, np.uint8)) > 0
    if sensor.edge_dropout_px > 0 and sensor.edge_dropout_prob > 0:
        band = cv2.dilate(edges, np.ones((2 * sensor.edge_dropout_px + 1,) * 2, np.uint8)) > 0
        coin = np.frombuffer(rng.bytes(depth.size), np.uint8).reshape(depth.shape)
        lost |= band & (coin < sensor.edge_dropout_prob * 256)

    disparity = sensor.focal_baseline_px_m * inv_depth + sensor.disparity_sigma_px * _gaussian(rng, depth.shape)
    if sensor.disparity_step_px > 0:
        disparity = np.rint(disparity / sensor.disparity_step_px) * sensor.disparity_step_px
    with np.errstate(divide="ignore"):
        measured = (sensor.focal_baseline_px_m / disparity).astype(np.float32)
    lost |= ~((measured >= sensor.depth_min_m) & (measured <= sensor.depth_max_m))  # also catches inf and NaN
    measured[lost] = 0.0
    return measured


def sensor_rgb(rgb: np.ndarray, rng: np.random.Generator, sensor: SynthSensorConfig) -> np.ndarray:
    """Colour (H, W, 3) uint8 with optical blur and Gaussian noise (``rgb_noise_sigma`` 8-bit levels)."""
    out = cv2.GaussianBlur(rgb, (0, 0), sensor.rgb_blur_sigma_px) if sensor.rgb_blur_sigma_px > 0 else rgb.copy()
    if sensor.rgb_noise_sigma > 0:
        noise = sensor.rgb_noise_sigma * _GAUSS_LUT
        up = np.clip(np.rint(noise), 0, 255).astype(np.uint8)
        down = np.clip(np.rint(-noise), 0, 255).astype(np.uint8)
        index = np.frombuffer(rng.bytes(out.size), np.uint8).reshape(out.shape)
        out = cv2.subtract(cv2.add(out, cv2.LUT(index, up)), cv2.LUT(index, down))
    return out
