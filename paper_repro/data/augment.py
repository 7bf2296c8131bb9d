"""Augmentation of one training window: time reversal, left-right mirroring and photometric changes."""

from __future__ import annotations

import numpy as np

from paper_repro import geometry
from paper_repro.config import AugmentConfig

# --------------------------------------------------------------------------------------------------------
# Augmentation

# Mirroring the image left-right is conjugation by M = diag(-1, 1, 1) in the camera frame (x right, y down,
# z forward): translation and specific force change the sign of x; rotation vectors, angular rates and Euler
# angles (each elementary rotation conjugates to itself) change the sign of y and z.
_FLIP_POSE_SIGNS = np.array([-1, 1, 1, 1, -1, -1], np.float32)
_FLIP_IMU_SIGNS = np.array([-1, 1, 1, 1, -1, -1], np.float32)


def augment_window(
    arrays: dict[str, np.ndarray],
    rng: np.random.Generator,
    aug: AugmentConfig,
    rotation: str,
) -> dict[str, np.ndarray]:
    """One training window (:meth:`WindowSource.window_arrays`) augmented; ``aug`` is a ``train.augment`` config.

    - reverse (``aug.reverse_prob``): the window played backwards: pairs in reverse order, the two frames of
      each pair swapped, each motion inverted (``T^-1``), IMU samples in reverse order with the gyroscope negated
      (the specific force of a time-reversed motion is the same, its angular rate the opposite);
    - flip (``aug.flip_prob``): mirrored left-right, with the target and IMU mirrored to match (exact for a
      principal point at the image centre; TUM's are within 7 px of it at 640x480);
    - photometric (RGB only): per-window gain, per-channel gain and contrast, per-pixel noise; uint8 out.
    Depth keeps its values (a metric measurement). Returns new arrays; the input is not modified.
    """
    out = dict(arrays)
    if aug.reverse_prob > 0 and rng.random() < aug.reverse_prob:
        motion = geometry.invert(geometry.vector_to_pose(out["pose"][::-1].astype(np.float64), rotation))
        out["pose"] = geometry.pose_to_vector(motion, rotation).astype(np.float32)
        if "rgb" in out:
            rgb = out["rgb"][::-1]
            out["rgb"] = np.concatenate([rgb[..., 3:], rgb[..., :3]], axis=-1)
        if "depth" in out:
            out["depth"] = out["depth"][::-1, ..., ::-1]
        if "imu" in out:
            imu = out["imu"][::-1, ::-1].copy()
            imu[..., 3:] *= -1.0
            out["imu"] = imu
    if aug.flip_prob > 0 and rng.random() < aug.flip_prob:
        out["pose"] = out["pose"] * _FLIP_POSE_SIGNS
        for key in ("rgb", "depth"):
            if key in out:
                out[key] = out[key][:, :, ::-1]
        if "imu" in out:
            out["imu"] = out["imu"] * _FLIP_IMU_SIGNS
    if "rgb" in out and (aug.brightness or aug.contrast or aug.color or aug.noise_sigma):
        rgb = out["rgb"].astype(np.float32)
        mean = rgb.mean()
        contrast = 1.0 + rng.uniform(-aug.contrast, aug.contrast)
        gain = (1.0 + rng.uniform(-aug.brightness, aug.brightness)) * (1.0 + rng.uniform(-aug.color, aug.color, 3))
        rgb = (rgb - mean) * np.float32(contrast) + np.float32(mean)
        rgb *= np.tile(gain, 2).astype(np.float32)
        if aug.noise_sigma:
            rgb += rng.normal(0.0, aug.noise_sigma, rgb.shape).astype(np.float32)
        out["rgb"] = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
    for key in ("rgb", "depth", "imu", "pose"):
        if key in out:
            out[key] = np.ascontiguousarray(out[key])
    return out
