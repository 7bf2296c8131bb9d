"""Consumers of IMU samples: the samples of each frame interval (the networks' input) and strapdown integration."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.errors import ModelError, PaperReproError
from paper_repro.tum.files import IMUData


class IMUWindowError(PaperReproError):
    """A requested frame interval is not covered by IMU samples (a gap, or outside the IMU's span)."""


def imu_windows(
    imu: IMUData,
    start_s: Sequence[float] | np.ndarray,
    end_s: Sequence[float] | np.ndarray,
    n: int,
    source: str = "IMU",
) -> np.ndarray:
    """The IMU samples of frame intervals ``(start_s[i], end_s[i]]``: (M, n, 6) ``[ax ay az gx gy gz]``.

    For each interval the n stamps ``start + (k + 1) (end - start) / n`` (k = 0..n-1, the last one at the
    later frame) each take the **nearest actual sample** (never a blend of two: interpolating would shrink
    the noise below the configured sigma by up to 1/sqrt(2), depending on where frames fall on the grid).
    At 100 Hz and 10 Hz frames with n = 10 this is the 10 samples of the interval; a frame interval a few ms
    off 0.1 s repeats or skips one sample rather than changing the count. Raises :class:`IMUWindowError`
    naming ``source`` and the interval if any stamp has no sample within half a sample period plus 10 %
    (a gap in the IMU, where the ground truth has a gap, or outside the IMU's span).
    """
    starts = np.atleast_1d(np.asarray(start_s, dtype=np.float64))
    ends = np.atleast_1d(np.asarray(end_s, dtype=np.float64))
    if starts.shape != ends.shape or starts.ndim != 1:
        raise ValueError(f"start_s and end_s must be 1-D of equal length. Received: {starts.shape}, {ends.shape}")
    if n < 1:
        raise ValueError(f"n must be >= 1. Received: {n}")
    if np.any(ends <= starts):
        i = int(np.flatnonzero(ends <= starts)[0])
        raise ValueError(f"each window must end after it starts. Received: ({starts[i]:.6f}, {ends[i]:.6f}]")
    stamps = imu.timestamps_s
    if len(stamps) == 0:
        raise IMUWindowError(f"{source}: holds no IMU samples")
    query, nearest, error, period = _nearest_samples(stamps, starts, ends, n)
    bad = error > 0.55 * period
    if np.any(bad):
        i, k = (int(v) for v in np.argwhere(bad)[0])
        before = stamps[stamps <= query[i, k]]
        after = stamps[stamps > query[i, k]]
        around = (
            f"the nearest samples are at {before[-1]:.6f} and {after[0]:.6f}"
            if before.size and after.size
            else f"the IMU spans [{stamps[0]:.6f}, {stamps[-1]:.6f}]"
        )
        raise IMUWindowError(
            f"{source}: frame interval ({starts[i]:.6f}, {ends[i]:.6f}] is not covered by IMU samples: no sample "
            f"within {0.55 * period:.4f} s of {query[i, k]:.6f} ({around}); expected samples every "
            f"{period:.4f} s (the IMU is omitted where the ground truth has a gap over max_gap_s)"
        )
    samples = np.hstack([imu.accel_mps2, imu.gyro_radps])
    return samples[nearest]


def _nearest_samples(
    stamps: np.ndarray, starts: np.ndarray, ends: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(query stamps, index of the nearest sample, its distance, sample period) of the n stamps of each interval."""
    period = float(np.median(np.diff(stamps))) if len(stamps) > 1 else np.inf
    query = starts[:, None] + (ends - starts)[:, None] * (np.arange(1, n + 1) / n)
    right = np.clip(np.searchsorted(stamps, query), 1, len(stamps) - 1) if len(stamps) > 1 else np.zeros_like(query)
    right = right.astype(np.int64)
    left = np.maximum(right - 1, 0)
    nearest = np.where(np.abs(stamps[left] - query) <= np.abs(stamps[right] - query), left, right)
    return query, nearest, np.abs(stamps[nearest] - query), period


def imu_window_indices(imu: IMUData, start_s: np.ndarray, end_s: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """((M, n) indices of the samples :func:`imu_windows` takes, (M,) bool: which intervals it would accept)."""
    starts = np.atleast_1d(np.asarray(start_s, dtype=np.float64))
    ends = np.atleast_1d(np.asarray(end_s, dtype=np.float64))
    if len(imu) == 0 or len(starts) == 0:
        return np.zeros((len(starts), n), dtype=np.int64), np.zeros(len(starts), dtype=bool)
    _, nearest, error, period = _nearest_samples(imu.timestamps_s, starts, ends, n)
    return nearest, np.all(error <= 0.55 * period, axis=1)


def imu_covers(imu: IMUData, start_s: np.ndarray, end_s: np.ndarray, n: int) -> np.ndarray:
    """(M,) bool: which frame intervals :func:`imu_windows` would accept (every stamp has a sample near it)."""
    return imu_window_indices(imu, start_s, end_s, n)[1]


def imu_window(imu: IMUData, t0_s: float, t1_s: float, n: int, source: str = "IMU") -> np.ndarray:
    """The n IMU samples of one frame interval ``(t0_s, t1_s]``: (n, 6). See :func:`imu_windows`."""
    return imu_windows(imu, [t0_s], [t1_s], n, source)[0]


def integrate_imu(
    imu: IMUData,
    gravity_world: Sequence[float],
    rotation0: Rotation,
    velocity0_mps: np.ndarray,
    position0_m: np.ndarray,
) -> tuple[Rotation, np.ndarray, np.ndarray]:
    """Strapdown integration of consecutive samples: orientations, velocities (m/s), positions (m).

    The inverse of the synthesis, for checks: ``R_{k+1} = R_k exp(dt (w_k + w_{k+1}) / 2)``, world acceleration
    ``R_k f_k + g``, trapezoidal velocity and position. Starts from ``R_wc``, velocity and position at the first
    sample; returns (N,) rotations and (N, 3) arrays. The samples must be gap-free.
    """
    t = imu.timestamps_s
    dt = np.diff(t)
    gyro_mid = 0.5 * (imu.gyro_radps[1:] + imu.gyro_radps[:-1])
    steps = Rotation.from_rotvec(gyro_mid * dt[:, None])
    quats = np.empty((len(t), 4))
    r = rotation0
    quats[0] = r.as_quat()
    for k, step in enumerate(steps):
        r = r * step
        quats[k + 1] = r.as_quat()
    rotations = Rotation.from_quat(quats)
    accel_w = rotations.apply(imu.accel_mps2) + np.asarray(gravity_world, dtype=np.float64)
    velocity = np.asarray(velocity0_mps, dtype=np.float64) + np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (accel_w[1:] + accel_w[:-1]) * dt[:, None], axis=0)]
    )
    position = np.asarray(position0_m, dtype=np.float64) + np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * dt[:, None], axis=0)]
    )
    return rotations, velocity, position


def chained_gyro(gyro_radps: np.ndarray, sample_dt_s: np.ndarray) -> Rotation:
    """(P,) rotation over each of P windows of S gyro samples ((P, S, 3), rad/s), each sample held for its
    window's ``sample_dt_s`` ((P,) s) and the steps chained in time order (the rectangle rule): the rotation a
    network's S samples of a frame pair give."""
    gyro = np.asarray(gyro_radps, dtype=np.float64)
    dt = np.asarray(sample_dt_s, dtype=np.float64)[:, None]
    steps = Rotation.identity(len(gyro))
    for k in range(gyro.shape[1]):
        steps = steps * Rotation.from_rotvec(gyro[:, k] * dt)
    return steps


def imu_samples_per_step(imu_rate_hz: float, frame_rate_hz: float) -> int:
    """IMU samples per frame interval, ``round(imu_rate_hz / frame_rate_hz)`` (the paper: 100 / 10 = 10).

    Raises :class:`ModelError` unless the ratio is a positive whole number (within 1e-6).
    """
    ratio = imu_rate_hz / frame_rate_hz
    samples = round(ratio)
    if samples < 1 or abs(ratio - samples) > 1e-6:
        raise ModelError(
            "imu.rate_hz / data.frame_rate_hz must be a positive whole number of IMU samples per frame. "
            f"Received: imu.rate_hz={imu_rate_hz}, data.frame_rate_hz={frame_rate_hz}"
        )
    return samples
